"""Figures 05_tables.py draws from the result frames (common/evaluate/results.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common import paper
from common.evaluate import metrics
from common.io import pyplot, save_figure


def response_figure(pts, task: str, model: str, refs: dict, path: Path) -> Path | None:
    """Feature against z for each axis of the grid and each directive: every set's points (failed
    rollouts hollow), the pooled raw fit, and the reference line and levels mapped to x."""
    if pts is None:
        return None
    plt = pyplot()
    axes_ = sorted(pts["axis"].unique())
    ds = paper.DIRECTIVES[task]
    fig, grid = plt.subplots(len(ds), len(axes_), figsize=(3.4 * len(axes_), 2.9 * len(ds)), squeeze=False)
    cmap = plt.get_cmap("tab10")
    zs = np.array(paper.Z_LEVELS)
    for j, a in enumerate(axes_):
        on = pts[pts["axis"] == a]
        for i, d in enumerate(ds):
            ax = grid[i, j]
            for k, g in on.groupby("init_set"):
                jit = 0.06 * (int(k) - 3.5) / 4
                ok = g["success"].to_numpy(bool)
                y = g[f"feature_{d}"].to_numpy(float)
                ax.plot(g["z"][ok] + jit, y[ok], "o", ms=3.5, color=cmap(int(k) % 10), alpha=0.8)
                ax.plot(g["z"][~ok] + jit, y[~ok], "o", ms=3.5, mfc="none", color=cmap(int(k) % 10))
            good = on[on["success"] & np.isfinite(on[f"feature_{d}"])]
            if refs[d] is not None:
                a_, b_ = refs[d][:2]
                ax.plot(zs, a_ * metrics.z_to_x(zs) + b_, "k--", lw=1, label="reference line")
                levels = np.array(sorted(refs[d][3]))  # x = level, drawn at z = x * 4 - 2
                ax.plot(zs[0] + levels * (zs[-1] - zs[0]), [refs[d][3][lv] for lv in levels], "ks",
                        ms=5, mfc="none", label="reference levels (mean)")
            if good["z"].nunique() > 1:
                c, dd = metrics.fit_line(metrics.z_to_x(good["z"]), good[f"feature_{d}"])
                ax.plot(zs, c * metrics.z_to_x(zs) + dd, "r-", lw=1.2, label="fit, all sets (raw)")
            ax.set_title(f"z{a} -> {d}", fontsize=9)
            ax.set_xticks(zs)
            if i == len(ds) - 1:
                ax.set_xlabel(f"z{a} (x = (z + 2) / 4; reference levels at z = -2, 0, 2)", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"feature: {d}")
    grid[0, 0].legend(fontsize=7)
    fig.suptitle(f"{paper.MODEL_LABELS[model]}, {task}: response to z (colour = matched set, "
                 "hollow = failed)", fontsize=10)
    return save_figure(path, fig)
