"""The step-budget pilot (paper.CHOICES["step_budget"]; experiments/budget.toml): does twice the cpu
budget, on the EMA weights, raise the development-start TSR or narrow its spread over training seeds?

Each job continues one finished training of the evaluated-weights study (results/cpu/pilots/weights,
3200 steps, constant lr) to 6400 steps with the EMA's time constant kept at 320 steps
(scripts/fork_run.py --budget; 03_train.py --steps --ema-tau), so that the 1x arm (B1) is the 2x
arm's (B2) state at step 3200. `eval` rolls the EMA of every snapshot from step 3200 on, the last
iterate at the end, and S (the second pilot: the plain mean of the last iterates at those
snapshots) out on the 50 development starts; `table` pools them over the seeds and applies each
pilot's rule, fixed before it ran. Nothing here reads the evaluation starts.

Inputs:  JOB/checkpoints/<task>/<model>/{model.pt, snapshots/step_*.pt} (the sweep's jobs)
Outputs: JOB/dev_starts/{ema,last,swa}_<step>.csv    one row per development start
         DIR/tables/budget_arms.{md,csv,png}          TSR against step per seed, B1 vs B2, the rule
         DIR/tables/budget_arms_val.csv               the last iterate's validation L_rec per step
Usage:   .venv/bin/python scripts/sweep.py budget
         .venv/bin/python scripts/budget_arms.py eval --job-dir JOB --task T --model M
         .venv/bin/python scripts/budget_arms.py table [--run-dir results/cpu]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import metrics, tables  # noqa: E402
from common.io import StageError, load_script, pyplot, read_jsonl, run_stage, save_figure, write_csv, write_text  # noqa: E402
from common.learn import averaging, models  # noqa: E402


def _weights_arms():
    return load_script(ROOT / "scripts" / "weights_arms.py", "weights_arms")


PILOTS = "pilots/budget"  # under the run dir: one folder per (task, model, seed) job
# The rule (paper.CHOICES "step_budget"): these models, task and seeds; B1's and B2's steps.
RULE_TASK, RULE_MODELS, RULE_SEEDS = "pick_and_place", ("act", "cvae_lstm"), (0, 1, 2)
B1, B2 = 3200, 6400


def evaluate(args) -> None:
    torch.set_num_threads(1)
    wa = _weights_arms()
    job, task, model = Path(args.job_dir), args.task, args.model
    ckpt, net = models.load_checkpoint(job / "checkpoints" / task / model / "model.pt", model, task)
    budget = int(ckpt["budget"])
    if int(ckpt["step"]) != budget:
        raise StageError(f"{job}: training at step {ckpt['step']} of {budget}: finish it first")
    lasts = []
    for step in averaging.snapshot_steps(averaging.SNAPSHOTS, budget):
        if step >= B1:
            snap = wa.load_snapshot(job, task, model, step)
            wa.roll_dev_starts(job, ckpt, net, "ema", step, snap["ema_state_dict"])
            lasts.append(snap["state_dict"])
    wa.roll_dev_starts(job, ckpt, net, "last", budget, ckpt["state_dict"])
    # arm S of the second pilot: the plain mean of the last iterates at the snapshots from B1 on
    wa.roll_dev_starts(job, ckpt, net, "swa", budget, averaging.mean_state(lasts))


def collect(run_dir: Path) -> pd.DataFrame:
    files = sorted((run_dir / PILOTS).glob("*/dev_starts/*.csv"))
    if not files:
        raise StageError(f"no development-start rollouts under {run_dir / PILOTS} (run "
                         f"scripts/sweep.py budget first)")
    frame = pd.concat([pd.read_csv(f, keep_default_na=False) for f in files], ignore_index=True)
    g = frame.groupby(["task", "model", "seed", "arm", "step"])
    return g.agg(n=("success", "size"), successes=("success", "sum")).reset_index()


def val_losses(run_dir: Path) -> pd.DataFrame:
    """Each job's validation reconstruction loss of the last iterate at every validation pass (its
    log.jsonl, from step 0 on: the fork keeps the 1x training's rows)."""
    rows = []
    for log in sorted((run_dir / PILOTS).glob("*/checkpoints/*/*/log.jsonl")):
        task, model = log.parent.parent.name, log.parent.name
        seed = sweep.job_seed(log.parents[3])
        for r in read_jsonl(log):
            if r["split"] == "val":
                rows.append(dict(task=task, model=model, seed=seed, step=int(r["step"]), val_rec=r["rec"]))
    return pd.DataFrame(rows, columns=["task", "model", "seed", "step", "val_rec"])


# The candidates against B1 (the EMA at step 3200), each its own pilot under the same test:
# name -> (arm, step, label)
CANDIDATES = {"B2": ("ema", B2, f"B2, the EMA at {B2} steps"),
              "S": ("swa", B2, f"S, the mean of the last iterates at the snapshots {B1}-{B2}")}


def rule(per: pd.DataFrame, candidate: str = "B2") -> tuple[str | None, str]:
    """(the chosen one of B1 and `candidate`, or None while pilots are missing; the line that
    says why)."""
    arm, step, label = CANDIDATES[candidate]
    sel = per[(per["task"] == RULE_TASK) & per["model"].isin(RULE_MODELS) & per["seed"].isin(RULE_SEEDS)]
    base = sel[(sel["arm"] == "ema") & (sel["step"] == B1)]
    cand = sel[(sel["arm"] == arm) & (sel["step"] == step)]
    need = len(RULE_MODELS) * len(RULE_SEEDS)
    if len(base) < need or len(cand) < need:
        return None, (f"**Rule for {candidate}: not applied yet** (trainings rolled out: B1 "
                      f"{len(base)}/{need}, {candidate} {len(cand)}/{need}).")
    per_model = lambda g: {m: list(s) for m, s in g.groupby("model")["successes"]}  # noqa: E731
    t = metrics.lever_test(per_model(base), per_model(cand))
    chosen = candidate if t.adopt else "B1"
    why = t.why(int(base["n"].sum()))
    verdict = f"{label} adopted" if chosen == candidate else f"B1 ({B1} steps, the EMA) stays against {label}"
    return chosen, (f"**Rule (paper.CHOICES \"step_budget\"), {candidate}: {verdict}.** "
                    f"{', '.join(paper.MODEL_LABELS[m] for m in RULE_MODELS)} on {RULE_TASK}, seeds "
                    f"{', '.join(map(str, RULE_SEEDS))}, 50 development starts each: {why}.")


def markdown(per: pd.DataFrame, lines: list[str]) -> str:
    steps = sorted(per.loc[per["arm"] == "ema", "step"].unique())
    head = (["task", "model", "seed"] + [f"EMA @{s}" for s in steps] + [f"last iterate @{B2}",
                                                                         f"S: mean of last iterates {B1}-{B2}"])
    rows = []
    for (task, model), g in per.groupby(["task", "model"], sort=False):
        for seed in sorted(g["seed"].unique()):
            e = g[(g["seed"] == seed) & (g["arm"] == "ema")].set_index("step")
            at = lambda arm: g[(g["seed"] == seed) & (g["arm"] == arm) & (g["step"] == B2)]  # noqa: E731
            rows.append([task, paper.MODEL_LABELS[model], str(seed)]
                        + [f"{int(e.loc[s, 'successes'])}/{int(e.loc[s, 'n'])}" if s in e.index else ""
                           for s in steps]
                        + [f"{int(a['successes'].iloc[0])}/{int(a['n'].iloc[0])}" if len(a) else ""
                           for a in (at("last"), at("swa"))])

        def pooled_cell(e: pd.DataFrame) -> str:
            if e.empty:
                return ""
            lo, hi = metrics.seed_interval(100.0 * e["successes"] / e["n"])
            return f"{100.0 * e['successes'].sum() / e['n'].sum():.1f}%{tables.interval_text(lo, hi, 1)}"
        rows.append([task, paper.MODEL_LABELS[model], "pooled"]
                    + [pooled_cell(g[(g["arm"] == "ema") & (g["step"] == s)]) for s in steps]
                    + [pooled_cell(g[(g["arm"] == a) & (g["step"] == B2)]) for a in ("last", "swa")])
    return "\n\n".join(lines + [tables.markdown(
        "The step-budget pilots: successes on the 50 development starts of the EMA weights against "
        "the training step (B1 = step 3200, the cpu budget; B2 = step 6400), and at step 6400 of the "
        "last iterate and of S (the mean of the last iterates at the six snapshots 3200-6400)", head, rows,
        "Generated by scripts/budget_arms.py from the rollouts of experiments/budget.toml (the "
        "evaluated-weights study's trainings continued at constant lr, EMA time constant 320 steps; "
        "development starts, rollout.DEV_SEED0; never the evaluation starts). Pooled: the TSR over "
        "the seeds with the 95% t interval that treats the seed as a cluster.")])


def figure(per: pd.DataFrame, val: pd.DataFrame, path: Path) -> None:
    """Top: the EMA's development-start TSR against the step per seed; bottom: the last iterate's
    validation reconstruction loss over the whole training."""
    plt = pyplot()
    models_ = list(dict.fromkeys(per["model"]))
    fig, axes = plt.subplots(2, len(models_), figsize=(4.4 * len(models_), 6.4), squeeze=False,
                             sharex="col")
    for j, model in enumerate(models_):
        top, bottom = axes[0][j], axes[1][j]
        g = per[(per["model"] == model) & (per["arm"] == "ema")]
        for i, (seed, s) in enumerate(g.groupby("seed")):
            s = s.sort_values("step")
            top.plot(s["step"], 100.0 * s["successes"] / s["n"], "o-", ms=4, color=f"C{i}",
                     label=f"seed {seed}")
            v = val[(val["model"] == model) & (val["seed"] == seed)].sort_values("step")
            bottom.plot(v["step"], v["val_rec"], ".-", ms=4, color=f"C{i}", label=f"seed {seed}")
        for ax in (top, bottom):
            ax.axvline(B1, color="0.6", lw=0.8, ls=":")
            ax.grid(alpha=0.3)
        top.set_title(f"{paper.MODEL_LABELS[model]}, {g['task'].iloc[0]}", fontsize=9)
        top.set_ylim(-3, 103)
        bottom.set_xlabel("training step")
    axes[0][0].set_ylabel("EMA weights: TSR (%),\n50 development starts")
    axes[1][0].set_ylabel("last iterate: validation L_rec")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(path, fig)


def table(args) -> None:
    run_dir = Path(args.run_dir)
    per = collect(run_dir)
    lines = [rule(per, c)[1] for c in CANDIDATES]
    out = run_dir / "tables"
    val = val_losses(run_dir)
    write_csv(out / "budget_arms.csv", per)
    write_csv(out / "budget_arms_val.csv", val)
    write_text(out / "budget_arms.md", markdown(per, lines))
    figure(per, val, out / "budget_arms.png")
    print((out / "budget_arms.md").read_text())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    ev = sub.add_parser("eval", help="roll a job's EMA snapshots from step 3200 on out on the development starts")
    ev.add_argument("--job-dir", required=True)
    ev.add_argument("--task", required=True, choices=paper.TASKS)
    ev.add_argument("--model", required=True, choices=paper.MODELS)
    tb = sub.add_parser("table", help="tabulate the jobs and apply the rule")
    tb.add_argument("--run-dir", default="results/cpu")
    args = ap.parse_args(argv)
    (evaluate if args.cmd == "eval" else table)(args)


if __name__ == "__main__":
    run_stage(main)
