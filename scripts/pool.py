"""Criterion 3 read as "N trainings per model": each model's TSR pooled over enough trainings, per task.

Instead of asking three seeds to agree, pool the trainings of the committed setting until the pooled
TSR is known to +-10 points. Per task, each model's float64 trainings on the 50 development starts:
the committed seeds 0-2 (tables/seed_spread.csv), the same setting retrained here at seeds 3-5
(tables/noise_confirm.csv, case b1_here) and the seeds the pool experiment trains here
(experiments/wiping_pool.toml: the two CVAE-LSTMs at seeds 6-9; experiments/pick_pool.toml: every
model at seeds 6-9, ACT at 6-24). It applies the reading those experiments fixed before their jobs
ran, per model over all its trainings, with metrics.seed_interval (95% Student t over the trainings):

- "known to +-10 points" if the interval's half-width (before clipping) is at most
  metrics.HALF_WIDTH_PTS, otherwise "not yet" (metrics.trainings_for_halfwidth at their sd beside it);
- criterion 2's target under the same reading: "reaches T%" if the lower bound is at least
  metrics.TSR_TARGETS[task], "falls short" if the upper bound is below it, else "not settled";
- a model whose experiment jobs have not all finished is marked as waiting, its readings not read.

Beside it, not read: the mean of the new seeds against the committed seeds 0-2 and the seeds 3-5
here, and the share of three trainings drawn at random within 20 points (metrics.chance_within).

An evaluation-start pool (experiments/wiping_pool_eval.toml, pick_pool_eval.toml) reads the same
trainings on the 50 evaluation starts, where criterion 2 is stated: the committed seeds' successes
there (tables/seed_spread.csv) and each job's <job>/eval/ rollouts, with the same readings, and beside
them each training's development-start successes and the mean difference.

pick_pool_eval's seeds 3-5 are experiments/pick_b1_retrain.toml's, noise_confirm's b1_here retrained job for
job; its footer says how many repeat their first training's development-start outcomes start by start.

Usage:   .venv/bin/python scripts/pool.py {wiping_pool,pick_pool,wiping_pool_eval,pick_pool_eval} [--run-dir results/cpu]
Writes:  TABLES/<experiment>.{md,csv,png}
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import metrics, results  # noqa: E402
from common.evaluate.rollout import START_SPLIT_WORDS  # noqa: E402
from common.io import StageError, load_script, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402

# Each pool experiment and the starts its rollouts are on; an evaluation-start pool re-rolls out the
# trainings of its development-start pool and noise_confirm's b1_here (wiping: its kept weights;
# pick-and-place: experiments/pick_b1_retrain.toml's, the same jobs retrained).
EXPERIMENTS = {"wiping_pool": "dev", "pick_pool": "dev", "wiping_pool_eval": "eval", "pick_pool_eval": "eval"}
DEV_POOL = {"wiping_pool_eval": "wiping_pool", "pick_pool_eval": "pick_pool"}
EVAL_SUBDIR = "eval"  # <job>/eval/rollouts: an evaluation-start pool job's rollouts
# An evaluation pool whose trainings were retrained job for job: (the retraining experiment, the one it repeats).
RETRAINED = {"pick_pool_eval": ("pick_b1_retrain", "noise_confirm")}
TASK_LABELS = {"wiping": "Wiping", "pick_and_place": "Pick-and-place"}
# Where each training was made; the third group is the experiment's own seeds.
FIXED_GROUPS = (("committed seeds 0-2 (other host)", (0, 1, 2)), ("seeds 3-5 here", (3, 4, 5)))
COLUMNS = ["task", "model", "trainings", "successes", "n", "pooled_tsr", "lo", "hi", "half_width",
           "sd_pts", "trainings_for_half", "known", "target", "share_within", "mean_0_2", "mean_3_5",
           "mean_new", "complete"]
EVAL_COLUMNS = COLUMNS + ["dev_successes", "eval_minus_dev"]  # beside it: the same trainings' dev starts


def known_reading(half_width: float, half: float = metrics.HALF_WIDTH_PTS) -> str:
    return "known to +-10 points" if half_width <= half else "not yet"


def target_reading(lo: float, hi: float, target: float) -> str:
    if lo >= target:
        return f"reaches {target:g}%"
    if hi < target:
        return "falls short"
    return "not settled"


def jobs_of(experiment: str, run_dir: Path) -> list:
    """The experiment's jobs under run_dir (a development pool's jobs live in pilots/<experiment>/,
    an evaluation pool's in the jobs it re-rolls out, under pilots/)."""
    pilots = run_dir / "pilots"
    where = pilots / experiment if EXPERIMENTS[experiment] == "dev" else pilots
    return sweep.load_experiment(experiment, {"run_dir": str(where)})[1]


def planned(experiment: str, run_dir: Path) -> tuple[str, dict]:
    """The experiment's task and, per model, the seeds its jobs train (from its experiment file)."""
    jobs = jobs_of(experiment, run_dir)
    tasks = {j.params["task"] for j in jobs}
    if len(tasks) != 1:
        raise StageError(f"experiments/{experiment}.toml: jobs of {len(tasks)} tasks, a pool is of one")
    seeds: dict[str, list[int]] = {}
    for j in jobs:
        seeds.setdefault(j.params["model"], []).append(int(j.params["seed"]))
    return tasks.pop(), {m: sorted(s) for m, s in seeds.items()}


def seed_span(seeds) -> str:
    seeds = sorted(seeds)
    if not seeds:
        return "--"
    return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])


def committed_eval(tables: Path, task: str) -> pd.DataFrame:
    """The committed seeds' evaluation-start successes (seed_spread.csv's, the committed tables')."""
    path = tables / "seed_spread.csv"
    if not path.is_file():
        raise StageError(f"missing {path} (run scripts/seed_spread.py first)")
    rows = [dict(model=r.model, seed=int(s), successes=int(v), n=int(r.n_starts))
            for r in pd.read_csv(path).itertuples() if r.task == task
            for s, v in zip(str(r.seeds).split(), str(r.successes).split())]
    return pd.DataFrame(rows, columns=["model", "seed", "successes", "n"])


def trainings(run_dir: Path, experiment: str) -> tuple[str, pd.DataFrame, dict, dict]:
    """The task; every float64 training of its committed setting on the experiment's starts (model,
    seed, successes, n); per model the seeds the experiment's jobs train or roll out; per model how
    many of its jobs are still missing."""
    task, plan = planned(experiment, run_dir)
    tables = run_dir / "tables"
    demos_seeds = load_script(ROOT / "scripts" / "demos_seeds.py", "demos_seeds")
    if EXPERIMENTS[experiment] == "dev":
        twins = load_script(ROOT / "scripts" / "host_twins.py", "host_twins")
        committed = twins.committed_dev(tables)
        committed = committed[committed["task"] == task][["model", "seed", "successes", "n"]]
        fresh = twins.fresh_here(tables, task)
        if fresh.empty:
            raise StageError(f"no b1_here trainings of {task} in {tables / 'noise_confirm.csv'} "
                             f"(run scripts/demos_seeds.py after scripts/sweep.py noise_confirm)")
        new = demos_seeds.job_successes(run_dir / "pilots" / experiment, experiment)
        new = new[new["task"] == task][["model", "seed", "successes", "n"]]
        parts = [committed, fresh, new]
    else:
        new = demos_seeds.job_successes(run_dir / "pilots", experiment, split="eval", subdir=EVAL_SUBDIR)
        new = new[["model", "seed", "successes", "n"]]
        parts = [committed_eval(tables, task), new]
    allt = pd.concat(parts, ignore_index=True)
    if allt.duplicated(["model", "seed"]).any():
        raise StageError(f"two trainings of one model at one seed (the committed seeds and {experiment}'s overlap)")
    if allt["n"].nunique() > 1:
        raise StageError(f"trainings rolled out on different numbers of starts: {sorted(allt['n'].unique())}")
    missing = {m: len(plan.get(m, ())) - int((new["model"] == m).sum()) for m in paper.MODELS}
    return task, allt, plan, missing


def repeats(run_dir: Path, retrain: str, original: str) -> pd.DataFrame:
    """Per finished job of the retraining experiment: its development-start successes, the first
    training's (the original experiment's job of the same name), and whether the two agree start by
    start in outcome (success and failure reason) and in episode length."""
    pilots = run_dir / "pilots"
    first = {j.name: j for j in sweep.load_experiment(original, {"run_dir": str(pilots / original)})[1]}
    rows = []
    for job in sweep.load_experiment(retrain, {"run_dir": str(pilots / retrain)})[1]:
        p = job.params
        again = results.read_rollouts(job.job_dir, p["task"], p["model"])
        if again is None:
            continue
        before = results.read_rollouts(first[job.name].job_dir, p["task"], p["model"])
        if before is None:
            raise StageError(f"{first[job.name].job_dir}: no rollouts of the training {job.name} repeats")
        a, b = ((d[d["kind"] == "starts"].set_index("seed").sort_index()
                 .assign(failure_reason=lambda x: x["failure_reason"].fillna(""))) for d in (again, before))
        same_starts = list(a.index) == list(b.index)
        rows.append(dict(model=p["model"], seed=int(p["seed"]), successes=int(a["success"].sum()),
                         successes_first=int(b["success"].sum()),
                         same_outcomes=same_starts and a[["success", "failure_reason"]].equals(b[["success", "failure_reason"]]),
                         same_lengths=same_starts and a["duration_s"].equals(b["duration_s"])))
    return pd.DataFrame(rows, columns=["model", "seed", "successes", "successes_first", "same_outcomes", "same_lengths"])


def repeats_text(experiment: str, rep: pd.DataFrame) -> str:
    """A sentence on how the retrained jobs repeat their first trainings (empty if none has finished)."""
    if rep.empty:
        return ""
    retrain, original = RETRAINED[experiment]
    differ = [f"{paper.MODEL_LABELS[r.model]} seed {r.seed} ({r.successes_first} -> {r.successes})"
              for r in rep.itertuples() if not r.same_outcomes]
    return (f" Retrained job for job (experiments/{retrain}.toml): {int(rep['same_outcomes'].sum())} of its "
            f"{len(rep)} finished jobs repeat their first training's ({original}'s) development-start outcomes "
            f"start by start, {int(rep['same_lengths'].sum())} also every episode's length"
            + (f"; differ: {', '.join(differ)}." if differ else "."))


def new_seeds(plan: dict, model: str) -> list[int]:
    """The model's seeds the experiment adds beyond the fixed groups' 0-5."""
    fixed = {s for _, seeds in FIXED_GROUPS for s in seeds}
    return [s for s in plan.get(model, ()) if s not in fixed]


def summary(task: str, allt: pd.DataFrame, plan: dict, missing_jobs: dict,
            dev: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per model with two trainings or more. With dev (the same trainings' development-start
    successes), an evaluation pool's two columns beside it: the dev successes of each training, and
    the mean of evaluation minus development over the trainings that have both, in points."""
    rows = []
    for model in paper.MODELS:
        g = allt[allt["model"] == model].sort_values("seed")
        if len(g) < 2:
            continue
        n = int(g["n"].iloc[0])
        tsrs = 100.0 * g["successes"].to_numpy(float) / n
        lo_raw, hi_raw = metrics.t_interval(tsrs)
        lo, hi = metrics.seed_interval(tsrs)
        sd = float(np.std(tsrs, ddof=1))
        half = (hi_raw - lo_raw) / 2

        def mean_of(seeds):
            v = g[g["seed"].isin(seeds)]["successes"]
            return float(v.mean()) if len(v) else float("nan")
        row = dict(task=task, model=model, trainings=" ".join(str(int(s)) for s in g["seed"]),
                   successes=" ".join(str(int(v)) for v in g["successes"]), n=n,
                   pooled_tsr=float(tsrs.mean()), lo=lo, hi=hi, half_width=half, sd_pts=sd,
                   trainings_for_half=metrics.trainings_for_halfwidth(sd, metrics.HALF_WIDTH_PTS),
                   known=known_reading(half), target=target_reading(lo_raw, hi_raw, metrics.TSR_TARGETS[task]),
                   share_within=metrics.chance_within(tsrs, metrics.SEEDS_WITHIN_PTS),
                   mean_0_2=mean_of(FIXED_GROUPS[0][1]), mean_3_5=mean_of(FIXED_GROUPS[1][1]),
                   mean_new=mean_of(new_seeds(plan, model)), complete=missing_jobs[model] == 0)
        if dev is not None:
            both = g.merge(dev[dev["model"] == model], on="seed", suffixes=("", "_dev"))
            row["dev_successes"] = " ".join(str(int(v)) for v in both["successes_dev"])
            row["eval_minus_dev"] = (float((100.0 * (both["successes"] / both["n"] - both["successes_dev"] / both["n_dev"])).mean())
                                     if len(both) else float("nan"))
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS if dev is None else EVAL_COLUMNS)


def plan_text(plan: dict) -> str:
    """'CVAE-LSTM, CVAE-LSTM (Proposed) at seeds 6-9'-like words for the experiment's jobs, by model."""
    by_span: dict[str, list[str]] = {}
    for model in paper.MODELS:
        if model in plan:
            by_span.setdefault(seed_span(plan[model]), []).append(paper.MODEL_LABELS[model])
    return "; ".join(f"{', '.join(models)} at seed{'s' if '-' in span else ''} {span}"
                     for span, models in by_span.items())


def render(experiment: str, task: str, table: pd.DataFrame, plan: dict, missing_jobs: dict,
           repeated: str = "") -> str:
    lab, target = paper.MODEL_LABELS, metrics.TSR_TARGETS[task]
    starts = START_SPLIT_WORDS[EXPERIMENTS[experiment]]
    evaluation = EXPERIMENTS[experiment] == "eval"
    n_jobs = sum(len(s) for s in plan.values())
    new_span = seed_span([s for m in plan for s in new_seeds(plan, m)])
    lines = [f"**{TASK_LABELS[task]}, each model's float64 trainings of the committed setting pooled: is its TSR "
             f"known to +-{metrics.HALF_WIDTH_PTS:g} points, and does it reach {target:g}%? (50 {starts} starts each)**", ""]
    if sum(missing_jobs.values()):
        lines += [f"{sum(missing_jobs.values())} of the {n_jobs} jobs of experiments/{experiment}.toml have not "
                  "finished; the readings marked (waits) wait for them.", ""]
    extra_head = " dev-start successes, same trainings | eval - dev (points) |" if evaluation else ""
    lines += ["| model | trainings | successes per training (of 50) | pooled TSR (%) [95% t over trainings] "
              f"| half-width (points) | known to +-10? | trainings for +-10 (sd) | {target:g}% target | "
              f"share of 3 within 20 | mean: seeds 0-2 / 3-5 / {new_span} |{extra_head}",
              "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if evaluation else "")]
    for r in table.itertuples():
        means = " / ".join("--" if math.isnan(v) else f"{v:.1f}" for v in (r.mean_0_2, r.mean_3_5, r.mean_new))
        wait = "" if r.complete else " (waits)"
        extra = (f" {r.dev_successes.replace(' ', ' / ') or '--'} | "
                 f"{'--' if math.isnan(r.eval_minus_dev) else f'{r.eval_minus_dev:+.1f}'} |") if evaluation else ""
        lines.append(f"| {lab[r.model]} | {len(r.trainings.split())} | {r.successes.replace(' ', ' / ')} | "
                     f"{r.pooled_tsr:.1f} [{r.lo:.1f}, {r.hi:.1f}] | {r.half_width:.1f} | {r.known}{wait} | "
                     f"{r.trainings_for_half} ({r.sd_pts:.1f}) | {r.target}{wait} | {r.share_within:.2f} | {means} |{extra}")
    if evaluation:
        sources = ("tables/seed_spread.csv (the committed seeds 0-2, trained on another host; their evaluation-start "
                   f"successes are the committed tables') and the jobs of experiments/{experiment}.toml ({plan_text(plan)}, "
                   f"trained here, the weights of experiments/{DEV_POOL[experiment]}.toml's jobs and of noise_confirm's "
                   "b1_here, kept or retrained job for job, each rolled out again here)")
        aside = ("; the last four columns are descriptive (dev: the same trainings on the development starts, "
                 f"scripts/pool.py {DEV_POOL[experiment]}'s)")
    else:
        sources = ("tables/seed_spread.csv (the committed seeds 0-2, trained on another host), tables/noise_confirm.csv "
                   f"(case b1_here: seeds 3-5, trained here) and the jobs of experiments/{experiment}.toml "
                   f"({plan_text(plan)}, trained here)")
        aside = "; the last two columns are descriptive"
    lines += ["", f"Generated by scripts/pool.py {experiment} from {sources}, all evaluated in "
              f"float64 on the same 50 {starts} starts. The interval treats the training as the cluster "
              "(metrics.seed_interval, clipped to [0, 100]; the half-width before clipping). Known to +-10: half-width "
              f"at most {metrics.HALF_WIDTH_PTS:g}. Target: the unclipped interval's lower bound at least {target:g} "
              "(reaches), its upper bound below it (falls short), otherwise not settled. The readings were fixed in "
              f"the experiment file before its jobs ran{aside}.{repeated}"]
    return "\n".join(lines) + "\n"


def figure(experiment: str, task: str, allt: pd.DataFrame, table: pd.DataFrame, plan: dict, path: Path) -> None:
    """Each training's TSR by model, coloured by where it was trained, the pooled TSR with its
    interval, and the target."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    new_span = seed_span([s for m in plan for s in new_seeds(plan, m)])
    colors = ("tab:blue", "tab:orange", "tab:green")
    models = list(table["model"])
    for i, model in enumerate(models):
        g = allt[allt["model"] == model]
        groups = FIXED_GROUPS + ((f"seeds {new_span} here", tuple(new_seeds(plan, model))),)
        for k, ((label, seeds), color) in enumerate(zip(groups, colors)):
            sel = g[g["seed"].isin(seeds)]
            ax.scatter(100.0 * sel["successes"] / sel["n"], np.full(len(sel), i) + 0.12 * (k - 1),
                       color=color, s=22, zorder=3, label=label if i == 0 else None)
        r = table[table["model"] == model].iloc[0]
        ax.errorbar([r.pooled_tsr], [i - 0.3], xerr=[[r.pooled_tsr - r.lo], [r.hi - r.pooled_tsr]], fmt="D",
                    color="k", ms=5, capsize=3, label="pooled [95% t over trainings]" if i == 0 else None)
    target = metrics.TSR_TARGETS[task]
    ax.axvline(target, color="tab:red", ls="--", lw=1, label=f"target {target:g}%")
    ax.set_yticks(range(len(models)), [paper.MODEL_LABELS[r.model] + ("" if r.complete else "\n(jobs wait)")
                                       for r in table.itertuples()], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(-2, 102)
    ax.set_xlabel(f"{TASK_LABELS[task].lower()} TSR on the 50 {START_SPLIT_WORDS[EXPERIMENTS[experiment]]} starts (%), "
                  "one dot per training", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3, frameon=False)
    fig.tight_layout()
    save_figure(path, fig)


def build(run_dir: Path, experiment: str) -> tuple[pd.DataFrame, str, pd.DataFrame, str, dict]:
    """The experiment's csv rows and md text, with the trainings, task and plan they came from."""
    task, allt, plan, missing_jobs = trainings(run_dir, experiment)
    dev = trainings(run_dir, DEV_POOL[experiment])[1] if experiment in DEV_POOL else None
    table = summary(task, allt, plan, missing_jobs, dev)
    repeated = repeats_text(experiment, repeats(run_dir, *RETRAINED[experiment])) if experiment in RETRAINED else ""
    return table, render(experiment, task, table, plan, missing_jobs, repeated), allt, task, plan


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("experiment", choices=list(EXPERIMENTS))
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    args = ap.parse_args(argv)
    table, md, allt, task, plan = build(args.run_dir, args.experiment)
    tables = args.run_dir / "tables"
    write_csv(tables / f"{args.experiment}.csv", table)
    write_text(tables / f"{args.experiment}.md", md)
    figure(args.experiment, task, allt, table, plan, tables / f"{args.experiment}.png")
    print(md)


if __name__ == "__main__":
    run_stage(main)
