"""The tuned rows (issue 24): train and roll out the weights the grid selected for one (task, model).

The paper tuned its loss weights per task ("empirically tuned individually for each task",
Limitations); scripts/weights_grid.py applies a selection rule, fixed before the grid ran, to the
validation windows of experiments/weights_grid.toml. This script takes the setting it selected for
--task/--model and trains it at the profile's full budget in DIR/tuned (the main run's demos and
datasets, hard-linked by the sweep), then rolls it out as the main run rolls out its models (the
z_cmd grid over the matched sets, the independent starts, the zero-offset repeat and, for the
proposed models on wiping, the chunking trials). It writes
DIR/tuned/checkpoints/<task>/<model>/tuned.json, which 05_tables.py reads to label the row (for
example "ACT (Proposed), tuned β = 0.3, γ = 2.5"). Where the grid selected nothing ("none
qualifies") or the paper's own weights, it says so and trains nothing: the paper-weights row
stays the only row.

Inputs:  DIR/tables/weights_grid.csv, DIR/data, DIR/datasets (via DIR/tuned)
Outputs: DIR/tuned/{checkpoints,rollouts}/<task>/<model>/..., .../tuned.json
Usage:   .venv/bin/python scripts/sweep.py tuned --set run_dir=results/cpu
         .venv/bin/python scripts/tuned.py --run-dir results/cpu --task wiping --model act_proposed
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate.results import TUNED_DIR, TUNED_RECORD, tuned_label  # noqa: E402
from common.io import PROFILES, StageError, run_stage, write_json  # noqa: E402



def selected(run_dir: Path, task: str, model: str) -> dict | None:
    """The grid's selected setting of (task, model) as {beta, gamma (None for a baseline), and the
    grid row's validation numbers}, or None where none qualifies. Refuses without the grid table."""
    path = run_dir / "tables" / "weights_grid.csv"
    if not path.exists():
        raise StageError(f"{path} missing: run scripts/sweep.py weights_grid and "
                         f"scripts/weights_grid.py first")
    grid = pd.read_csv(path)
    rows = grid[(grid["task"] == task) & (grid["model"] == model) & grid["selected"].astype(bool)]
    if len(rows) > 1:
        raise StageError(f"{path}: {len(rows)} settings selected for {task}/{model}")
    if not len(rows):
        return None
    r = rows.iloc[0]
    gamma = float(r["gamma"])
    return {"beta": float(r["beta"]), "gamma": None if math.isnan(gamma) else gamma,
            "grid_steps": int(r["steps"]), "grid_val_rec": float(r["val_rec"])}


def main(args) -> None:
    run_dir = Path(args.run_dir)
    rec = selected(run_dir, args.task, args.model)
    if rec is None:
        print(f"tuned: {args.task}/{args.model}: the grid selected no setting (none qualifies, "
              f"{run_dir}/tables/weights_grid.md says why); the paper's weights stay, nothing to train")
        return
    _, beta, gamma = paper.LOSS_WEIGHTS[args.task][args.model]
    if (rec["beta"], rec["gamma"]) == (beta, gamma):
        print(f"tuned: {args.task}/{args.model}: the grid selected the paper's own weights (beta = "
              f"{beta:g}{'' if gamma is None else f', gamma = {gamma:g}'}): its row is the "
              f"paper-weights row, nothing to train")
        return
    tuned = run_dir / TUNED_DIR
    py = [sys.executable]
    common = ["--profile", args.profile, "--run-dir", str(tuned), "--task", args.task, "--model", args.model]
    train = py + ["03_train.py", *common, "--beta", f"{rec['beta']:g}", "--threads", "1",
                  args.train_mode]
    if rec["gamma"] is not None:
        train += ["--gamma", f"{rec['gamma']:g}"]
    for cmd in (train, py + ["04_rollout.py", *common, "--no-videos", "--jobs", "1"]):
        print("+ " + " ".join(cmd[1:]), flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True)
    rec = {**rec, "task": args.task, "model": args.model, "label": tuned_label(args.model, rec),
           "paper_weights": list(paper.LOSS_WEIGHTS[args.task][args.model]),
           "selected_by": "scripts/weights_grid.py (tables/weights_grid.csv)"}
    write_json(tuned / "checkpoints" / args.task / args.model / TUNED_RECORD, rec)
    print(f"tuned: {rec['label']}: trained and rolled out in {tuned}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--profile", default="cpu", choices=PROFILES)
    ap.add_argument("--task", required=True, choices=paper.TASKS)
    ap.add_argument("--model", required=True, choices=paper.MODELS)
    ap.add_argument("--train-mode", default="--resume", choices=["--resume", "--check-latents"],
                    help="--check-latents: use the committed weights (--from-checkpoints)")
    args = ap.parse_args()

    def _main():
        try:
            main(args)
        except subprocess.CalledProcessError as err:
            raise StageError(f"tuned: {' '.join(err.cmd[1:3])} failed (exit {err.returncode})") from None
    run_stage(_main)
