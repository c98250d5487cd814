"""The paper's weight-tuning procedure on our data: the summary of experiments/weights_grid.toml
and the selection rule, applied to validation windows only (never to rollouts).

SELECTION RULE (fixed before the grid ran; printed above the table):
  proposed model, per task: among the (beta, gamma) settings whose constrained latents are both
    open and tied to their own directive -- KL(z_k) > 0.1 nats and |Spearman(mu_k, y_k)| >= 0.8 on
    the validation windows for k = 1, 2 (z1 <-> the task's first directive, z2 <-> its second) --
    the one with the lowest validation L_rec. None qualifies: no selection (the paper's weights
    stay, and the table shows why).
  baseline, per task: among the beta settings whose latent is open (total KL > 0.1 nats), the one
    with the lowest validation L_rec; none: the paper's beta stays.

Inputs:  DIR/weights_grid/<task>_b<beta>_g<gamma>/checkpoints/<task>/<model>/{latents.json,log.jsonl}
Outputs: DIR/tables/weights_grid.{md,csv}
Usage:   .venv/bin/python scripts/sweep.py weights_grid --set run_dir=results/cpu
         .venv/bin/python scripts/weights_grid.py --run-dir results/cpu
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.paper import KL_OPEN  # noqa: E402
from common.evaluate import tables  # noqa: E402
from common.io import StageError, last_validation, run_stage, write_csv, write_text  # noqa: E402

EXPERIMENT = "weights_grid"
RHO_TIED = 0.8  # |Spearman| of a constrained latent's mean with its own directive's labels
RULE = __doc__[__doc__.index("SELECTION RULE"):__doc__.index("Inputs:")].strip()


def summarise(run_dir: str) -> pd.DataFrame:
    _, jobs = sweep.load_experiment(EXPERIMENT, {"run_dir": run_dir})
    rows = []
    for j in jobs:
        p = j.params
        out = Path(j.job_dir) / "checkpoints" / p["task"] / p["model"]
        if not (out / "latents.json").exists():
            continue
        lat = json.loads((out / "latents.json").read_text())
        val = last_validation(out / "log.jsonl")
        ds = paper.DIRECTIVES[p["task"]]
        row = {"task": p["task"], "model": p["model"], "beta": float(p["beta"]),
               "gamma": float(p["gamma"]) if float(p["gamma"]) >= 0 else np.nan,
               "steps": int(val["step"]), "val_rec": float(val["rec"]),
               "val_kl": float(val["kl"]), "val_modi": float(val.get("modi", np.nan))}
        for k in (1, 2, 3):
            d = lat["per_dim"][f"z{k}"]
            row[f"kl_z{k}"] = d["kl"]
            for name in ds:
                row[f"rho_z{k}_{name}"] = d["spearman"][name]
        if p["model"] in paper.PROPOSED_MODELS:
            row["qualifies"] = all(row[f"kl_z{k}"] > KL_OPEN and abs(row[f"rho_z{k}_{ds[k - 1]}"]) >= RHO_TIED
                                   for k in (1, 2))
        else:
            row["qualifies"] = sum(row[f"kl_z{k}"] for k in (1, 2, 3)) > KL_OPEN
        rows.append(row)
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    frame["selected"] = False
    for (task, model), g in frame.groupby(["task", "model"]):
        ok = g[g["qualifies"]]
        if len(ok):
            frame.loc[ok["val_rec"].idxmin(), "selected"] = True
    return frame


def verdicts(frame: pd.DataFrame) -> list[str]:
    """One line per (task, model): the selected setting, or "none qualifies" and why (how many of
    its settings fail each condition of the rule)."""
    lines = []
    for task in paper.TASKS:
        for model in paper.MODELS:
            g = frame[(frame["task"] == task) & (frame["model"] == model)]
            if not len(g):
                continue
            head = f"{task}/{paper.MODEL_LABELS[model]}"
            sel = g[g["selected"]]
            if len(sel):
                r = sel.iloc[0]
                gam = "" if not np.isfinite(r["gamma"]) else f", gamma = {r['gamma']:g}"
                lines.append(f"- {head}: **selected beta = {r['beta']:g}{gam}** (val L_rec "
                             f"{r['val_rec']:.4f}; {int(g['qualifies'].sum())} of {len(g)} settings qualify)")
                continue
            if model in paper.PROPOSED_MODELS:
                ds = paper.DIRECTIVES[task]
                fails = []
                for k in (1, 2):
                    n_kl = int((g[f"kl_z{k}"] <= KL_OPEN).sum())
                    n_rho = int((g[f"rho_z{k}_{ds[k - 1]}"].abs() < RHO_TIED).sum())
                    fails += [f"{n_kl} leave z{k} closed (KL <= {KL_OPEN:g} nats, max "
                              f"{g[f'kl_z{k}'].max():.2g})",
                              f"{n_rho} leave |rho(z{k}, {ds[k - 1]})| < {RHO_TIED:g} (max "
                              f"{g[f'rho_z{k}_{ds[k - 1]}'].abs().max():.2f})"]
                why = "; ".join(fails)
            else:
                tot = g[["kl_z1", "kl_z2", "kl_z3"]].sum(axis=1)
                why = f"every setting's total KL <= {KL_OPEN:g} nats (max {tot.max():.2g})"
            lines.append(f"- {head}: none qualifies, so the paper's weights stay. Of {len(g)} "
                         f"settings: {why}")
    return lines


def markdown(frame: pd.DataFrame, run_dir: str) -> str:
    def f(v, d=2):
        return "--" if not np.isfinite(v) else f"{v:.{d}f}"
    head = ["task", "model", "beta", "gamma", "steps", "val L_rec", "val L_modi", "KL z1/z2/z3",
            "rho z1, z2 with own directive", "qualifies", "selected"]
    rows = []
    for r in frame.itertuples():
        ds = paper.DIRECTIVES[r.task]
        rows.append([r.task, paper.MODEL_LABELS[r.model], f"{r.beta:g}", f(r.gamma, 1), str(r.steps),
                     f(r.val_rec, 4), f(r.val_modi), "/".join(f(getattr(r, f"kl_z{k}")) for k in (1, 2, 3)),
                     f"{f(getattr(r, f'rho_z1_{ds[0]}'))}, {f(getattr(r, f'rho_z2_{ds[1]}'))}",
                     "yes" if r.qualifies else "no", "**selected**" if r.selected else ""])
    paper_rows = [f"{t}/{paper.MODEL_LABELS[m]}: paper (alpha, beta, gamma) = {paper.LOSS_WEIGHTS[t][m]}"
                  for t in paper.TASKS for m in paper.MODELS]
    _, jobs = sweep.load_experiment(EXPERIMENT, {"run_dir": run_dir})
    done = (f"{len(frame)} of the {len(jobs)} settings of experiments/weights_grid.toml have "
            f"finished" + ("." if len(frame) == len(jobs) else
                           "; the others have no row yet, and a (task, model) with missing settings "
                           "may change its selection when they finish."))
    return "\n".join(["# The paper's weight-tuning procedure on our data", "", "```", RULE, "```", "",
                      done, ""] + verdicts(frame) + [""]
                     + tables.markdown_rows(head, rows)
                     + ["", "; ".join(paper_rows) + ".", "",
                        f"Generated by scripts/weights_grid.py from {run_dir}/weights_grid "
                        "(experiments/weights_grid.toml): validation windows only.", ""])


def main(args) -> None:
    frame = summarise(args.run_dir)
    if frame.empty:
        raise StageError(f"no finished grid trainings under {args.run_dir}/weights_grid (run "
                         f"scripts/sweep.py {EXPERIMENT} --set run_dir={args.run_dir} first)")
    root = Path(args.run_dir)
    write_csv(root / "tables" / "weights_grid.csv", frame)
    write_text(root / "tables" / "weights_grid.md", markdown(frame, args.run_dir))
    print(markdown(frame, args.run_dir))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    run_stage(lambda: main(ap.parse_args()))
