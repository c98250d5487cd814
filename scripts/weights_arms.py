"""The evaluated-weights study (paper.CHOICES "evaluated_weights"; experiments/weights_arms.toml):
roll each arm of each training out on the 50 development starts, then tabulate the arms, apply the
selection rule, and draw the checkpoint spread.

The arms (common/learn/averaging.py ARMS): `last` (the last iterate), `mean` (of the last four
10% snapshots), `ema` (time constant budget/10) and `decay` (the lr linearly to zero over the last
20%, its last iterate). With --spread, every snapshot of the training is rolled out too: the last
iterate, the EMA and the mean of the four snapshots up to it, at 10, 20, ..., 100% of the budget,
and the decayed run's snapshots (90, 100%). Nothing here reads the evaluation starts that the
committed tables use (rollout.START_SPLITS).

Inputs:  JOB/checkpoints/<task>/<model>/{model.pt, snapshots/step_*.pt}, JOB/decay/... (the sweep's)
Outputs: JOB/dev_starts/<arm>_<step>.csv   one row per development start (eval; kept, and reused
                                           while the weights' digest is unchanged)
         DIR/tables/weights_arms.{md,csv}  every arm of every training, pooled over seeds, the rule
         DIR/tables/weights_arms_pooled.csv  each arm over the seeds, and the rule's pool
         DIR/tables/checkpoint_spread.{md,csv,png}  TSR against step (the --spread trainings)
Usage:   .venv/bin/python scripts/sweep.py weights_arms
         .venv/bin/python scripts/weights_arms.py eval --job-dir JOB --task T --model M [--spread]
             [--spread-seeds 0]
         .venv/bin/python scripts/weights_arms.py table [--run-dir results/cpu]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import metrics, results, tables  # noqa: E402
from common.io import StageError, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402
from common.learn import averaging, models  # noqa: E402

PILOTS = "pilots/weights"  # under the run dir: one folder per (task, model, seed) job
# The rule (paper.CHOICES "evaluated_weights"): these models, this task, these seeds.
RULE_TASK, RULE_MODELS, RULE_SEEDS = "pick_and_place", ("act", "cvae_lstm"), (0, 1, 2)
RULE_MARGIN = 9  # successes out of 300: a simpler arm this close to the best is chosen instead


def _load(path: Path) -> dict:
    return torch.load(path, weights_only=True)


def load_snapshot(run: Path, task: str, model: str, step: int) -> dict:
    """The checkpoint a training saved at `step` (03_train.py --snapshots), or a StageError."""
    path = averaging.snapshot_path(run / "checkpoints" / task / model, step)
    if not path.exists():
        raise StageError(f"{path} missing (train with 03_train.py --snapshots {averaging.SNAPSHOTS})")
    return _load(path)


def arm_weights(job: Path, task: str, model: str, spread: bool) -> list[tuple[str, int, dict]]:
    """(arm, step, state dict) to roll out: the four arms at the budget, and with spread every
    snapshot's last iterate, EMA and four-snapshot mean, and the decayed run's snapshots."""
    ckpt = _load(job / "checkpoints" / task / model / "model.pt")
    decayed = _load(job / "decay" / "checkpoints" / task / model / "model.pt")
    budget = int(ckpt["budget"])
    for c, where in ((ckpt, job), (decayed, job / "decay")):
        if int(c["step"]) != budget:
            raise StageError(f"{where}: training at step {c['step']} of {budget}: finish it first")
    steps = averaging.snapshot_steps(averaging.SNAPSHOTS, budget)
    snaps = {s: load_snapshot(job, task, model, s) for s in steps}
    out = []
    for i, s in enumerate(steps):
        if not spread and s != budget:
            continue
        out += [("last", s, snaps[s]["state_dict"]), ("ema", s, snaps[s]["ema_state_dict"])]
        if i + 1 >= averaging.MEAN_LAST:
            out.append(("mean", s, averaging.mean_state(
                [snaps[t]["state_dict"] for t in steps[i + 1 - averaging.MEAN_LAST:i + 1]])))
    for s in steps:
        if s == budget or (spread and s > averaging.decay_start(budget)):
            out.append(("decay", s, load_snapshot(job / "decay", task, model, s)["state_dict"]))
    return out


def roll_dev_starts(job: Path, ckpt: dict, net, arm: str, step: int, state: dict) -> pd.DataFrame:
    """Roll `state` (one arm of job's training at `step`) out on the 50 development starts into
    JOB/dev_starts/<arm>_<step>.csv, one row per start; a file of the same weights' digest, rolled
    out under the same evaluation numerics (rollout.eval_numerics), is kept."""
    task, model = ckpt["task"], ckpt["model_name"]

    def policy():
        net.load_state_dict(state)
        return models.Policy(ckpt, net)

    rows, secs = results.roll_dev_starts(
        job / "dev_starts" / f"{arm}_{step:05d}.csv", task, policy,
        dict(task=task, model=model, seed=int(ckpt["seed"]), arm=arm, step=step, budget=int(ckpt["budget"])),
        models.weights_digest(state))
    if secs is not None:
        print(f"{job.name} {arm}@{step}: {int(rows['success'].sum())}/{len(rows)} development starts ({secs:.0f} s)")
    return rows


def evaluate(args) -> None:
    torch.set_num_threads(1)
    job, task, model = Path(args.job_dir), args.task, args.model
    ckpt, net = models.load_checkpoint(job / "checkpoints" / task / model / "model.pt", model, task)
    spread = args.spread or int(ckpt["seed"]) in args.spread_seeds
    for arm, step, state in arm_weights(job, task, model, spread):
        roll_dev_starts(job, ckpt, net, arm, step, state)


def collect(run_dir: Path, pilots: str = PILOTS) -> pd.DataFrame:
    files = sorted((run_dir / pilots).glob("*/dev_starts/*.csv"))
    if not files:
        raise StageError(f"no development-start rollouts under {run_dir / pilots} (run "
                         f"scripts/sweep.py weights_arms first)")
    return pd.concat([pd.read_csv(f, keep_default_na=False) for f in files], ignore_index=True)


def per_training(frame: pd.DataFrame) -> pd.DataFrame:
    g = frame.groupby(["task", "model", "seed", "arm", "step", "budget"])
    out = g.agg(n=("success", "size"), successes=("success", "sum")).reset_index()
    out["tsr"] = 100.0 * out["successes"] / out["n"]
    reasons = frame[~frame["success"].astype(bool)].groupby(["task", "model", "seed", "arm", "step"])[
        "failure_reason"].agg(lambda s: "; ".join(f"{k} {v}" for k, v in s.value_counts().items()))
    out = out.merge(reasons.rename("failures").reset_index(), how="left")
    out["failures"] = out["failures"].fillna("")
    order = {a: i for i, a in enumerate(averaging.ARMS)}
    return out.sort_values(["task", "model", "arm", "step", "seed"],
                           key=lambda c: c.map(order) if c.name == "arm" else c).reset_index(drop=True)


def rule_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """The trainings the rule reads: its task, models and seeds."""
    return frame[(frame["task"] == RULE_TASK) & frame["model"].isin(RULE_MODELS) & frame["seed"].isin(RULE_SEEDS)]


def choose(successes: dict) -> tuple[str, str]:
    """The rule on each arm's pooled successes: (the chosen arm, the arm with the most). The most
    successes wins (ties to the simpler arm), unless a simpler arm is within RULE_MARGIN of it."""
    best = max(averaging.ARMS, key=lambda a: (successes[a], -averaging.ARMS.index(a)))
    return next(a for a in averaging.ARMS if successes[a] >= successes[best] - RULE_MARGIN), best


def rule_choice(final: pd.DataFrame) -> tuple[str | None, str]:
    """The arm the rule chooses and the line that says why (None while pilots are missing)."""
    sel = rule_rows(final)
    need = len(RULE_MODELS) * len(RULE_SEEDS)
    have = {a: len(sel[sel["arm"] == a]) for a in averaging.ARMS}
    if any(v < need for v in have.values()):
        return None, ("**Rule: not applied yet** (trainings rolled out per arm: "
                      + ", ".join(f"{a} {have[a]}/{need}" for a in averaging.ARMS) + ").")
    pooled = {a: int(sel[sel["arm"] == a]["successes"].sum()) for a in averaging.ARMS}
    n = int(sel[sel["arm"] == "last"]["n"].sum())
    chosen, best = choose(pooled)
    counts = ", ".join(f"{a} {pooled[a]}/{n}" for a in averaging.ARMS)
    why = ("the most successes" if chosen == best else
           f"within {RULE_MARGIN} successes of {best}'s {pooled[best]}, and simpler")
    return chosen, (f"**Rule (paper.CHOICES \"evaluated_weights\"): chosen `{chosen}` "
                    f"({averaging.ARM_LABELS[chosen]}), {why}.** Development-start successes of "
                    f"{', '.join(paper.MODEL_LABELS[m] for m in RULE_MODELS)} on {RULE_TASK}, seeds "
                    f"{', '.join(map(str, RULE_SEEDS))} pooled: {counts}.")


def pooled(final: pd.DataFrame) -> pd.DataFrame:
    """Each (task, model, arm) over its seeds, and the rule's pool (model 'rule': its models and
    seeds together): successes, n, TSR and the seed-cluster interval."""
    rows = []
    rule = rule_rows(final)
    groups = [((t, m, a), g) for (t, m, a), g in final.groupby(["task", "model", "arm"], sort=False)]
    groups += [((RULE_TASK, "rule", a), g) for a, g in rule.groupby("arm", sort=False)]
    for (task, model, arm), g in groups:
        lo, hi = (metrics.seed_interval(g["tsr"]) if model != "rule" else
                  metrics.seed_interval(g.groupby("seed")["successes"].sum()
                                        / g.groupby("seed")["n"].sum() * 100))
        rows.append(dict(task=task, model=model, arm=arm, seeds=g["seed"].nunique(),
                         successes=int(g["successes"].sum()), n=int(g["n"].sum()),
                         tsr=100.0 * g["successes"].sum() / g["n"].sum(), ci_lo=lo, ci_hi=hi))
    return pd.DataFrame(rows)


def failure_counts(rows: pd.DataFrame) -> str:
    """'reason count; ...' over the given per-start rows, most frequent first."""
    return "; ".join(f"{why} {c}" for why, c in
                     rows.loc[~rows["success"].astype(bool), "failure_reason"].value_counts().items())


def arms_markdown(final: pd.DataFrame, starts: pd.DataFrame, experiment: str = "weights_arms") -> str:
    frames_of = {k: g for k, g in starts.groupby(["task", "model", "arm"])}
    _, rule = rule_choice(final)
    seeds = sorted(final["seed"].unique())
    head = (["task", "model", "arm"] + [f"seed {s}" for s in seeds]
            + ["pooled TSR (%) [95% t over seeds]", "failures (all seeds)"])
    rows = []
    for (task, model), g in final.groupby(["task", "model"], sort=False):
        for arm in averaging.ARMS:
            a = g[g["arm"] == arm]
            if a.empty:
                continue
            by_seed = {int(r.seed): r for r in a.itertuples()}
            cells = [f"{by_seed[s].successes}/{by_seed[s].n}" if s in by_seed else "--" for s in seeds]
            lo, hi = metrics.seed_interval(a["tsr"])
            pooled = 100.0 * a["successes"].sum() / a["n"].sum()
            fails = failure_counts(frames_of[(task, model, arm)])
            rows.append([task, paper.MODEL_LABELS[model], f"{arm} ({averaging.ARM_LABELS[arm]})"] + cells
                        + [f"{pooled:.1f}{tables.interval_text(lo, hi, 1)}", fails])
    return "\n".join([rule, "", tables.markdown(
        "The evaluated-weights arms: successes on the 50 development starts per training seed",
        head, rows, f"Generated by scripts/weights_arms.py from the rollouts of experiments/"
        f"{experiment}.toml (development starts, rollout.DEV_SEED0; never the evaluation starts).")])


def spread_markdown(spread: pd.DataFrame) -> str:
    steps = sorted(spread["step"].unique())
    rows = []
    for (task, model, seed), g in spread.groupby(["task", "model", "seed"], sort=False):
        for arm in averaging.ARMS:
            a = g[g["arm"] == arm].set_index("step")
            if not a.empty:
                rows.append([task, paper.MODEL_LABELS[model], str(seed), arm]
                            + [f"{a.loc[s, 'tsr']:.0f}" if s in a.index else "" for s in steps])
    budget = max(steps)
    head = ["task", "model", "seed", "weights"] + [f"{100 * s / budget:.0f}%" for s in steps]
    return tables.markdown(
        "TSR (%) on the 50 development starts against the training step (% of the budget)", head,
        rows, "Generated by scripts/weights_arms.py: the last iterate, the EMA and the mean of the "
        "four snapshots up to each step; decay = the decayed run's snapshots.")


def spread_figure(spread: pd.DataFrame, path: Path) -> None:
    plt = pyplot()
    keys = list(spread.groupby(["task", "model", "seed"], sort=False).groups)
    ncols = min(3, len(keys))
    nrows = -(-len(keys) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), squeeze=False)
    for ax in axes.flat[len(keys):]:
        ax.set_visible(False)
    for ax, (task, model, seed) in zip(axes.flat, keys):
        g = spread[(spread["task"] == task) & (spread["model"] == model) & (spread["seed"] == seed)]
        for arm, style in (("last", "o-"), ("ema", "s--"), ("mean", "^-."), ("decay", "D:")):
            a = g[g["arm"] == arm].sort_values("step")
            if not a.empty:
                ax.plot(a["step"], a["tsr"], style, label=averaging.ARM_LABELS[arm], ms=4)
        ax.set_title(f"{paper.MODEL_LABELS[model]}, {task}, seed {seed}", fontsize=9)
        ax.set_xlabel("training step")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("TSR (%), 50 development starts")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    save_figure(path, fig)


def combined_rule(final: pd.DataFrame, out: Path, other: str, name: str) -> str:
    """The rule over two sets of the same jobs (this one and tables/<other>.csv, e.g. machine twins
    of the pilots): each arm's successes summed over both; writes tables/<name>_combined.csv."""
    path = out / f"{other}.csv"
    if not path.exists():
        raise StageError(f"--pool-with {other}: {path} missing (run its table first)")
    both = pd.concat([pd.read_csv(path).assign(set=other), final.assign(set=name)], ignore_index=True)
    sel = rule_rows(both)
    per_set = sel.groupby(["set", "arm"])["successes"].sum().unstack("set")
    if per_set.isna().any().any() or len(sel) != 2 * len(averaging.ARMS) * len(RULE_MODELS) * len(RULE_SEEDS):
        return f"**The rule over both sets: not applied** ({other} and {name} do not hold every arm of every job)."
    rows = [dict(arm=a, **{s: int(per_set.loc[a, s]) for s in (other, name)}, both=int(per_set.loc[a].sum()),
                 n=int(sel[sel["arm"] == a]["n"].sum())) for a in averaging.ARMS]
    write_csv(out / f"{name}_combined.csv", pd.DataFrame(rows))
    chosen, _ = choose({r["arm"]: r["both"] for r in rows})
    counts = ", ".join(f"{r['arm']} {r['both']}/{r['n']} ({r[other]} + {r[name]})" for r in rows)
    return (f"**The rule over both sets ({other} + {name}, {2 * len(RULE_MODELS) * len(RULE_SEEDS)} trainings): "
            f"chosen `{chosen}` ({averaging.ARM_LABELS[chosen]}).** Successes: {counts}.")


def table(args) -> None:
    run_dir, name = Path(args.run_dir), args.name
    starts = collect(run_dir, args.pilots)
    frame = per_training(starts)
    final = frame[frame["step"] == frame["budget"]]
    out = run_dir / "tables"
    write_csv(out / f"{name}.csv", final)
    write_csv(out / f"{name}_pooled.csv", pooled(final))
    md = arms_markdown(final, starts[starts["step"] == starts["budget"]], name)
    if args.pool_with:
        md = combined_rule(final, out, args.pool_with, name) + "\n\n" + md
    write_text(out / f"{name}.md", md)
    counts = frame.groupby(["task", "model", "seed"])["step"].nunique()
    spread_keys = counts[counts > 1].index
    spread = frame.set_index(["task", "model", "seed"]).loc[spread_keys].reset_index() if len(
        spread_keys) else frame.iloc[:0]
    if not spread.empty:
        stem = "checkpoint_spread" if name == "weights_arms" else f"{name}_checkpoint_spread"
        write_csv(out / f"{stem}.csv", spread)
        write_text(out / f"{stem}.md", spread_markdown(spread))
        spread_figure(spread, out / f"{stem}.png")
    print((out / f"{name}.md").read_text())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    ev = sub.add_parser("eval", help="roll a job's arms out on the development starts")
    ev.add_argument("--job-dir", required=True)
    ev.add_argument("--task", required=True, choices=paper.TASKS)
    ev.add_argument("--model", required=True, choices=paper.MODELS)
    ev.add_argument("--spread", action="store_true", help="every snapshot too (checkpoint_spread)")
    ev.add_argument("--spread-seeds", type=int, nargs="*", default=[],
                    help="--spread for a training of one of these seeds (the sweep's way)")
    tb = sub.add_parser("table", help="tabulate every job's arms and apply the rule")
    tb.add_argument("--run-dir", default="results/cpu")
    tb.add_argument("--pilots", default=PILOTS, help="the jobs' folder under the run dir")
    tb.add_argument("--name", default="weights_arms",
                    help="the experiment: its tables are tables/<name>{.md,.csv,_pooled.csv}")
    tb.add_argument("--pool-with", default="",
                    help="another set of the same jobs (tables/<this>.csv): the rule over both too")
    args = ap.parse_args(argv)
    (evaluate if args.cmd == "eval" else table)(args)


if __name__ == "__main__":
    run_stage(main)
