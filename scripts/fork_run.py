"""Branch a training: copy one (task, model)'s unfinished checkpoint at a given step into another run
dir, so that the copy resumes under other settings that agree on every update before that step
(03_train.py checks it: a learning-rate schedule that decays only after the step).

The evaluated-weights study (experiments/weights_arms.toml) trains each seed once at the paper's
constant lr to 80% of the budget, forks here, and finishes both: the constant run (arms last,
mean, ema) and the decayed one (arm decay), which is bit for bit the run that had decayed from the
start (tests/learn/test_averaging.py), at 20% of its cost.

The step-budget pilot (experiments/budget.toml, paper.CHOICES["step_budget"]) forks a finished
constant-lr training with --budget: the copy's budget becomes the new one and its EMA keeps the
time constant it was trained with, so that 03_train.py --steps <budget> --ema-tau <that> continues
it exactly as a run of the longer budget with that time constant would have gone (constant lr:
the trajectory does not depend on the budget; tests/learn/test_averaging.py).

Usage:   .venv/bin/python scripts/fork_run.py SRC_RUN DST_RUN --task T --model M --step N [--budget B]
Copies:  SRC_RUN/checkpoints/T/M/{model.pt, log.jsonl, snapshots/step_<=N>.pt} -> DST_RUN/...,
         and hard-links SRC_RUN/datasets/T.npz (the same windows). A fork that exists is kept.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from common.io import StageError, run_stage  # noqa: E402
from common.learn import averaging, models  # noqa: E402


def extend_budget(ckpt: dict, budget: int) -> dict:
    """The checkpoint as one of a run with `budget` steps: its budget and steps set, and its EMA's
    time constant written into its config (it was a tenth of the old budget where not given)."""
    old = int(ckpt["budget"])
    if budget <= old:
        raise StageError(f"--budget {budget} must exceed the checkpoint's budget {old}")
    if ckpt["config"].get("lr_schedule", "constant") != "constant":
        raise StageError(f"the checkpoint was trained under lr schedule "
                         f"{ckpt['config']['lr_schedule']!r}, which depends on the budget: only a "
                         f"constant-lr training can be continued to a longer one")
    out = dict(ckpt, budget=budget, config=dict(ckpt["config"], steps=budget))
    if ckpt.get("ema") is not None:
        tau = float(ckpt["config"].get("ema_tau", 0) or 0) or averaging.ema_tau(old)
        out["config"]["ema_tau"] = tau
    return out


def fork(src: Path, dst: Path, task: str, model: str, step: int, budget: int = 0) -> str:
    s_dir, d_dir = src / "checkpoints" / task / model, dst / "checkpoints" / task / model
    if (d_dir / "model.pt").exists():
        return f"{d_dir}: fork exists (step {models.load_checkpoint(d_dir / 'model.pt')[0]['step']}), kept"
    ckpt, _ = models.load_checkpoint(s_dir / "model.pt", model, task)
    if int(ckpt["step"]) != step:
        raise StageError(f"{s_dir / 'model.pt'} is at step {ckpt['step']}, not {step}: train it "
                         f"with --stop-at {step} first")
    tmp = d_dir.with_name(d_dir.name + ".fork.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "snapshots").mkdir(parents=True)
    if budget:
        models.save_checkpoint(tmp / "model.pt", extend_budget(ckpt, budget))
    else:
        shutil.copy2(s_dir / "model.pt", tmp / "model.pt")
    if (s_dir / "log.jsonl").exists():
        rows = [json.loads(r) for r in (s_dir / "log.jsonl").read_text().splitlines() if r.strip()]
        (tmp / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows if r["step"] <= step))
    for snap in sorted((s_dir / "snapshots").glob("step_*.pt")):
        if int(snap.stem.split("_")[1]) <= step:
            shutil.copy2(snap, tmp / "snapshots" / snap.name)
    (dst / "datasets").mkdir(parents=True, exist_ok=True)
    ds_src, ds_dst = src / "datasets" / f"{task}.npz", dst / "datasets" / f"{task}.npz"
    if not ds_dst.exists():
        os.link(ds_src, ds_dst)
    os.replace(tmp, d_dir)
    return f"forked {s_dir} at step {step} -> {d_dir}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("--task", required=True)
    ap.add_argument("--model", required=True)
    ap.add_argument("--step", type=int, required=True)
    ap.add_argument("--budget", type=int, default=0,
                    help="continue a constant-lr training to this longer budget (0 = keep its own)")
    a = ap.parse_args(argv)
    print(fork(a.src, a.dst, a.task, a.model, a.step, a.budget))


if __name__ == "__main__":
    run_stage(main)
