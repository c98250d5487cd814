"""The stated objective, measured (issue 24): alpha L_rec + beta KL + gamma L_modi on the
validation windows, for a collapsed and an opened solution, at the paper's weights and the tuned.

CHOICES "act_proposed_collapse" argues that at the paper's wiping weights of ACT (Proposed),
(alpha, beta, gamma) = (1, 1, 0.5), a collapsed posterior is the optimum of the stated objective
on our data: opening a latent costs beta KL and the weak labels can repay at most gamma KL
(Delta L_modi <= I(y; z) <= KL, nats), so only L_rec could pay, and it pays hundredths. This
script puts numbers on it. Every solution found for (--task, --model) is a row:

  paper weights   the main run's checkpoint (DIR/checkpoints), trained at the paper's weights
  tuned           the tuned row's checkpoint (DIR/tuned, scripts/tuned.py), where there is one
  grid            each setting of the weight grid (DIR/weights_grid, 800 steps: a shorter budget)

Each row gives the validation L_rec, KL (total and per dim) and L_modi its training logged at its
last validation pass (03_train.py's log.jsonl; the same validation windows for every run of one
task, since they share the demos and the split), whether it is open (KL > 0.1 nats on both
constrained dims, scripts/weights_grid.py's test), and the objective evaluated at the paper's
weights and at the tuned weights. The objective is linear in the three terms, so evaluating a
solution at other weights needs no new pass over the data.

Inputs:  DIR/{checkpoints,tuned/checkpoints,weights_grid/*/checkpoints}/<task>/<model>/{log.jsonl,latents.json}
Outputs: DIR/tables/objective_<task>_<model>.{md,csv}
Usage:   .venv/bin/python scripts/objective.py --run-dir results/cpu --task wiping --model act_proposed
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.paper import KL_OPEN  # noqa: E402  (per constrained dim, as weights_grid.py)
from common.evaluate import tables  # noqa: E402
from common.evaluate.results import TUNED_DIR, TUNED_RECORD  # noqa: E402
from common.io import StageError, last_validation, read_json, run_stage, write_csv, write_text  # noqa: E402



def solution(ckpt_dir: Path, kind: str, weights: tuple, model: str) -> dict | None:
    if not (ckpt_dir / "log.jsonl").exists() or not (ckpt_dir / "latents.json").exists():
        return None
    v = last_validation(ckpt_dir / "log.jsonl")
    per_dim = read_json(ckpt_dir / "latents.json")["per_dim"]
    n_constrained = 2 if model in paper.PROPOSED_MODELS else 0
    kl = {f"kl_z{k}": float(per_dim[f"z{k}"]["kl"]) for k in (1, 2, 3)}
    dims = range(1, n_constrained + 1) if n_constrained else (1, 2, 3)
    is_open = (all(kl[f"kl_z{k}"] > KL_OPEN for k in dims) if n_constrained
               else sum(kl.values()) > KL_OPEN)
    return {"solution": kind, "trained_beta": float(weights[1]),
            "trained_gamma": np.nan if weights[2] is None else float(weights[2]),
            "steps": int(v["step"]), "val_rec": float(v["rec"]), "val_kl": float(v["kl"]),
            "val_modi": float(v.get("modi", 0.0)), **kl, "open": bool(is_open)}


def objective(row: dict, weights: tuple) -> float:
    alpha, beta, gamma = weights
    return alpha * row["val_rec"] + beta * row["val_kl"] + (gamma or 0.0) * row["val_modi"]


def solutions(run_dir: Path, task: str, model: str) -> tuple[pd.DataFrame, tuple | None]:
    """Every solution of (task, model) and the tuned weights (None without a tuned row)."""
    pw = paper.LOSS_WEIGHTS[task][model]
    rows, tuned_w = [], None
    main = solution(run_dir / "checkpoints" / task / model, "paper weights", pw, model)
    if main is None:
        raise StageError(f"{run_dir}/checkpoints/{task}/{model} has no log.jsonl/latents.json")
    rows.append(main)
    tdir = run_dir / TUNED_DIR / "checkpoints" / task / model
    if (tdir / TUNED_RECORD).exists():
        rec = read_json(tdir / TUNED_RECORD)
        tuned_w = (pw[0], rec["beta"], rec["gamma"])
        row = solution(tdir, "tuned", tuned_w, model)
        rows += [row] if row else []
    _, jobs = sweep.load_experiment("weights_grid", {"run_dir": str(run_dir)})
    for j in jobs:  # the grid's settings of (task, model), in the experiment's order
        p = j.params
        if (p["task"], p["model"]) != (task, model):
            continue
        w = (pw[0], float(p["beta"]), None if float(p["gamma"]) < 0 else float(p["gamma"]))
        row = solution(Path(j.job_dir) / "checkpoints" / task / model, "grid", w, model)
        rows += [row] if row else []
    frame = pd.DataFrame(rows)
    frame["objective_paper"] = [objective(r, pw) for r in rows]
    frame["objective_tuned"] = [objective(r, tuned_w) if tuned_w else np.nan for r in rows]
    return frame, tuned_w


def markdown(frame: pd.DataFrame, task: str, model: str, tuned_w, run_dir: Path) -> str:
    pw = paper.LOSS_WEIGHTS[task][model]

    def w_text(w):
        return f"β = {w[1]:g}" + ("" if w[2] is None else f", γ = {w[2]:g}")
    head = ["solution", "trained with", "steps", "val L_rec", "val KL (z1/z2/z3)", "val L_modi",
            "open", f"objective at the paper's {w_text(pw)}"]
    head += [f"objective at the tuned {w_text(tuned_w)}"] if tuned_w else []
    rows = []
    for r in frame.to_dict("records"):
        w = (1.0, r["trained_beta"], None if np.isnan(r["trained_gamma"]) else r["trained_gamma"])
        cells = [r["solution"], w_text(w), str(r["steps"]), f"{r['val_rec']:.4f}",
                 f"{r['val_kl']:.3g} ({'/'.join(f'{r[k]:.2g}' for k in ('kl_z1', 'kl_z2', 'kl_z3'))})",
                 f"{r['val_modi']:.4f}", "open" if r["open"] else "collapsed",
                 f"{r['objective_paper']:.4f}"]
        cells += [f"{r['objective_tuned']:.4f}"] if tuned_w else []
        rows.append(cells)
    full = frame[frame["solution"] != "grid"]
    best = full.loc[full["objective_paper"].idxmin(), "solution"] if len(full) else "--"
    footer = (f"Generated by scripts/objective.py from {run_dir}: each solution's last validation "
              f"pass (log.jsonl; the same validation windows for every run of {task}). objective = "
              "alpha L_rec + beta KL + gamma L_modi (eq. loss, alpha = 1), evaluated at the weights "
              "of its column whatever the solution was trained with. open: KL > "
              f"{KL_OPEN:g} nats on both constrained dims (all dims summed for a baseline). Grid rows "
              "trained 800 steps, the others the full cpu budget, so compare the grid rows among "
              f"themselves. At the paper's weights, the full-budget solution with the lower "
              f"objective: {best}.")
    caption = f"The stated objective on the validation windows: {paper.MODEL_LABELS[model]}, {task}"
    return tables.markdown(caption, head, rows, footer)


def main(args) -> None:
    run_dir = Path(args.run_dir)
    frame, tuned_w = solutions(run_dir, args.task, args.model)
    name = f"objective_{args.task}_{args.model}"
    write_csv(run_dir / "tables" / f"{name}.csv", frame)
    md = markdown(frame, args.task, args.model, tuned_w, run_dir)
    write_text(run_dir / "tables" / f"{name}.md", md)
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--task", default="wiping", choices=paper.TASKS)
    ap.add_argument("--model", default="act_proposed", choices=paper.MODELS)
    run_stage(lambda: main(ap.parse_args()))
