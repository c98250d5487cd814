"""Figures of the closed loop against the demos: the finger and the grasp (issue: grasping).

  DIR/tables/finger_<task>.png          per model: measured (solid) and commanded (dashed) finger
                                        angle q8 and torque tau8 of the grid rollouts (matched set
                                        0), the demos' q8 / tau8 in grey behind them
  DIR/tables/grasp_offsets_<task>.png   the object's grasp point relative to the hand at the moment
                                        the fingers first close (jaw axis vs across, and along the
                                        hand), rollouts of every model (o taken, x not) and the demos

Inputs: DIR/rollouts/<task>/<model>/{rollouts.csv,traces/*.npz}, DIR/data/<task>/demos/*.npz
Usage:  .venv/bin/python scripts/closed_loop_figures.py --run-dir results/cpu
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from common import paper  # noqa: E402
from common.sim import robot, tasks  # noqa: E402
from common.sim.demos import episode_paths  # noqa: E402
from common.io import pyplot, run_stage, save_figure  # noqa: E402

ORDER = ("cvae_lstm", "cvae_lstm_proposed", "act", "act_proposed")


def load_demos(run_dir: Path, task: str) -> list[dict]:
    out = []
    for path in episode_paths(run_dir / "data" / task):
        with np.load(path) as d:
            out.append({k: d[k] for k in ("time_s", "state", "held", "grasp_gap") if k in d.files})
    return out


def load_rollouts(run_dir: Path, task: str, model: str) -> list[tuple[pd.Series, dict]]:
    folder = run_dir / "rollouts" / task / model
    if not (folder / "rollouts.csv").exists():
        return []
    df = pd.read_csv(folder / "rollouts.csv")
    df = df[df["kind"] == "grid"]
    if "init_set" in df.columns:
        df = df[df["init_set"] == 0]
    out = []
    for _, row in df.iterrows():
        if (folder / row["trace"]).exists():
            with np.load(folder / row["trace"]) as d:
                out.append((row, {k: d[k] for k in d.files}))
    return out


def finger_figure(run_dir: Path, task: str, demos: list[dict]) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(2, len(ORDER), figsize=(4.2 * len(ORDER), 6), sharex=True,
                             sharey="row", squeeze=False)
    for j, model in enumerate(ORDER):
        for d in demos:
            axes[0, j].plot(d["time_s"], d["state"][:, tasks.Q8], color="0.8", lw=0.6)
            axes[1, j].plot(d["time_s"], d["state"][:, tasks.TAU8], color="0.8", lw=0.6)
        for row, ep in load_rollouts(run_dir, task, model):
            color = "tab:blue" if row["success"] else "tab:red"
            t, n = ep["time_s"], len(ep["command"])
            axes[0, j].plot(t, ep["state"][:, tasks.Q8], color=color, lw=0.8)
            axes[0, j].plot(t[:n], ep["command"][:, tasks.Q8], "--", color=color, lw=0.6)
            axes[1, j].plot(t, ep["state"][:, tasks.TAU8], color=color, lw=0.8)
            axes[1, j].plot(t[:n], ep["command"][:, tasks.TAU8], "--", color=color, lw=0.6)
        axes[0, j].axhline(robot.GRASP_ATTEMPT_BELOW, color="k", lw=0.5, ls=":")
        axes[0, j].set_title(paper.MODEL_LABELS[model])
        axes[1, j].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("q8 finger (rad): measured -, commanded --")
    axes[1, 0].set_ylabel("tau8 (N m)")
    fig.suptitle(f"{task}: finger in closed loop (blue success, red failure; grey: the demos; "
                 f"dotted: a grasp attempt's threshold)", fontsize=10)
    save_figure(run_dir / "tables" / f"finger_{task}.png", fig)


def capture_region(task: str, yk: str) -> np.ndarray:
    """Outline (mm, relative to the grasp site) of where the object's grasp point must lie for the
    open jaws (finger at GRIPPER_OPEN) to take an object aligned with them (robot.Grasp)."""
    half = (robot.ERASER_HALF if task == "wiping" else robot.BLOCK_HALF)[0]
    site_h = robot.GRASP_SITE_Z - robot.FINGER_PIVOT[1]
    if yk == "across_mm":  # at the grasp site's height
        x = robot.jaw_half_gap(robot.GRIPPER_OPEN, site_h) - half
        y = robot.FINGER_WIDTH / 2
        pts = [(-x, -y), (x, -y), (x, y), (-x, y)]
    else:  # along the hand: from the pivots (h = 0) to the fingertips
        hs = (0.0, robot.FINGER_LENGTH)
        xs = [max(robot.jaw_half_gap(robot.GRIPPER_OPEN, h) - half, 0.0) for h in hs]
        pts = [(-xs[0], -site_h), (xs[0], -site_h), (xs[1], hs[1] - site_h), (-xs[1], hs[1] - site_h)]
    return 1000 * np.asarray(pts)


def grasp_figure(run_dir: Path, task: str, demos: list[dict]) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    markers = dict(zip(ORDER, ("o", "s", "^", "D")))
    demo_att = [a for d in demos for a in tasks.grasp_attempts(d)[:1]]
    for ax, (xk, yk) in zip(axes, (("jaw_mm", "across_mm"), ("jaw_mm", "along_hand_mm"))):
        ax.plot([a[xk] for a in demo_att], [a[yk] for a in demo_att], "k+", ms=7, label="demos")
        for model in ORDER:
            att = [(a, row["success"]) for row, ep in load_rollouts(run_dir, task, model)
                   for a in tasks.grasp_attempts(ep)[:1]]
            for ok in (True, False):
                pts = [a for a, s in att if s == ok]
                if pts:
                    ax.scatter([a[xk] for a in pts], [a[yk] for a in pts], marker=markers[model],
                               facecolors="none" if ok else "tab:red",
                               edgecolors="tab:blue" if ok else "tab:red", s=28,
                               label=f"{paper.MODEL_LABELS[model]} ({'success' if ok else 'failure'})")
        ax.add_patch(plt.Polygon(capture_region(task, yk), fill=False, ls=":", color="k"))
        ax.set_xlabel(f"{xk.replace('_mm', '')} offset (mm)")
        ax.set_ylabel(f"{yk.replace('_mm', '')} offset (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(f"{task}: object grasp point relative to the hand when the fingers first close "
                 f"(dotted: the region the open jaws sweep, robot.Grasp)", fontsize=10)
    save_figure(run_dir / "tables" / f"grasp_offsets_{task}.png", fig)


def main(args) -> None:
    run_dir = Path(args.run_dir)
    for task in paper.TASKS:
        demos = load_demos(run_dir, task)
        finger_figure(run_dir, task, demos)
        grasp_figure(run_dir, task, demos)
        print(f"closed_loop_figures: {task} -> {run_dir / 'tables'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    run_stage(lambda: main(ap.parse_args()))
