"""Criterion 3 read as "N trainings per model": each wiping model's TSR pooled over enough trainings.

Instead of asking three seeds to agree, pool the trainings of the committed setting until the pooled
TSR is known to +-10 points. Each wiping model's float64 trainings on the 50 development starts: the
committed seeds 0-2 (tables/seed_spread.csv), the same setting retrained here at seeds 3-5
(tables/noise_confirm.csv, case b1_here) and, for the two CVAE-LSTMs, at seeds 6-9
(experiments/wiping_pool.toml's jobs). It applies the reading that experiment fixed before its jobs
ran, per model over all its trainings, with metrics.seed_interval (95% Student t over the trainings):

- "known to +-10 points" if the interval's half-width (before clipping) is at most
  metrics.HALF_WIDTH_PTS, otherwise "not yet" (metrics.trainings_for_halfwidth at their sd beside it);
- criterion 2's target under the same reading: "reaches 95%" if the lower bound is at least
  metrics.TSR_TARGETS["wiping"], "falls short" if the upper bound is below it, else "not settled".

Beside it, not read: the mean of seeds 6-9 against the committed seeds 0-2 and the seeds 3-5 here,
and the share of three trainings drawn at random within 20 points (metrics.chance_within).

Usage:   .venv/bin/python scripts/wiping_pool.py [--run-dir results/cpu]
Writes:  TABLES/wiping_pool.{md,csv,png}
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
from common import paper  # noqa: E402
from common.evaluate import metrics  # noqa: E402
from common.io import StageError, load_script, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402

EXPERIMENT = "wiping_pool"
TASK = "wiping"
POOLED_MODELS = ("cvae_lstm", "cvae_lstm_proposed")  # the models the experiment trains at seeds 6-9
NEW_SEEDS = (6, 7, 8, 9)
GROUPS = (("committed seeds 0-2 (other host)", (0, 1, 2)), ("seeds 3-5 here", (3, 4, 5)),
          ("seeds 6-9 here", NEW_SEEDS))
COLUMNS = ["task", "model", "trainings", "successes", "n", "pooled_tsr", "lo", "hi", "half_width",
           "sd_pts", "trainings_for_half", "known", "target", "share_within", "mean_0_2", "mean_3_5",
           "mean_6_9", "complete"]


def known_reading(half_width: float, half: float = metrics.HALF_WIDTH_PTS) -> str:
    return "known to +-10 points" if half_width <= half else "not yet"


def target_reading(lo: float, hi: float, target: float = metrics.TSR_TARGETS[TASK]) -> str:
    if lo >= target:
        return f"reaches {target:g}%"
    if hi < target:
        return "falls short"
    return "not settled"


def trainings(run_dir: Path) -> tuple[pd.DataFrame, dict]:
    """Every float64 training of the committed wiping setting on the development starts (model, seed,
    successes, n), and per model how many of the experiment's jobs are still missing."""
    twins = load_script(ROOT / "scripts" / "host_twins.py", "host_twins")
    demos_seeds = load_script(ROOT / "scripts" / "demos_seeds.py", "demos_seeds")
    tables = run_dir / "tables"
    committed = twins.committed_dev(tables)
    committed = committed[committed["task"] == TASK][["model", "seed", "successes", "n"]]
    fresh = twins.fresh_here(tables, TASK)
    if fresh.empty:
        raise StageError(f"no b1_here trainings of {TASK} in {tables / 'noise_confirm.csv'} "
                         f"(run scripts/demos_seeds.py after scripts/sweep.py noise_confirm)")
    new = demos_seeds.job_successes(run_dir / "pilots" / EXPERIMENT, EXPERIMENT)
    new = new[new["task"] == TASK][["model", "seed", "successes", "n"]]
    allt = pd.concat([committed, fresh, new], ignore_index=True)
    if allt.duplicated(["model", "seed"]).any():
        raise StageError("two trainings of one model at one seed (committed, noise_confirm and wiping_pool overlap)")
    if allt["n"].nunique() > 1:
        raise StageError(f"trainings rolled out on different numbers of starts: {sorted(allt['n'].unique())}")
    missing = {m: len(NEW_SEEDS) - int((new["model"] == m).sum()) if m in POOLED_MODELS else 0
               for m in paper.MODELS}
    return allt, missing


def summary(allt: pd.DataFrame, missing_jobs: dict) -> pd.DataFrame:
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
        rows.append(dict(task=TASK, model=model, trainings=" ".join(str(int(s)) for s in g["seed"]),
                         successes=" ".join(str(int(v)) for v in g["successes"]), n=n,
                         pooled_tsr=float(tsrs.mean()), lo=lo, hi=hi, half_width=half, sd_pts=sd,
                         trainings_for_half=metrics.trainings_for_halfwidth(sd, metrics.HALF_WIDTH_PTS),
                         known=known_reading(half), target=target_reading(lo_raw, hi_raw),
                         share_within=metrics.chance_within(tsrs, metrics.SEEDS_WITHIN_PTS),
                         mean_0_2=mean_of(GROUPS[0][1]), mean_3_5=mean_of(GROUPS[1][1]),
                         mean_6_9=mean_of(GROUPS[2][1]), complete=missing_jobs[model] == 0))
    return pd.DataFrame(rows, columns=COLUMNS)


def render(table: pd.DataFrame, missing_jobs: dict) -> str:
    lab, target = paper.MODEL_LABELS, metrics.TSR_TARGETS[TASK]
    lines = ["**Wiping, each model's float64 trainings of the committed setting pooled: is its TSR known to "
             f"+-{metrics.HALF_WIDTH_PTS:g} points, and does it reach {target:g}%? (50 development starts each)**", ""]
    if sum(missing_jobs.values()):
        lines += [f"{sum(missing_jobs.values())} of the {len(POOLED_MODELS) * len(NEW_SEEDS)} jobs of "
                  f"experiments/{EXPERIMENT}.toml have not finished; the readings marked (waits) wait for them.", ""]
    lines += ["| model | trainings | successes per training (of 50) | pooled TSR (%) [95% t over trainings] "
              "| half-width (points) | known to +-10? | trainings for +-10 (sd) | 95% target | "
              "share of 3 within 20 | mean: seeds 0-2 / 3-5 / 6-9 |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table.itertuples():
        means = " / ".join("--" if math.isnan(v) else f"{v:.1f}" for v in (r.mean_0_2, r.mean_3_5, r.mean_6_9))
        wait = "" if r.complete else " (waits)"
        lines.append(f"| {lab[r.model]} | {len(r.trainings.split())} | {r.successes.replace(' ', ' / ')} | "
                     f"{r.pooled_tsr:.1f} [{r.lo:.1f}, {r.hi:.1f}] | {r.half_width:.1f} | {r.known}{wait} | "
                     f"{r.trainings_for_half} ({r.sd_pts:.1f}) | {r.target}{wait} | {r.share_within:.2f} | {means} |")
    lines += ["", f"Generated by scripts/wiping_pool.py from tables/seed_spread.csv (the committed seeds 0-2, "
              "trained on another host), tables/noise_confirm.csv (case b1_here: seeds 3-5, trained here) and the "
              f"jobs of experiments/{EXPERIMENT}.toml (the two CVAE-LSTMs at seeds 6-9, trained here), all evaluated in "
              "float64 on the same 50 development starts. The interval treats the training as the cluster "
              "(metrics.seed_interval, clipped to [0, 100]; the half-width before clipping). Known to +-10: half-width "
              f"at most {metrics.HALF_WIDTH_PTS:g}. Target: the unclipped interval's lower bound at least {target:g} "
              "(reaches), its upper bound below it (falls short), otherwise not settled. The readings were fixed in "
              "the experiment file before its jobs ran; the last two columns are descriptive."]
    return "\n".join(lines) + "\n"


def figure(allt: pd.DataFrame, table: pd.DataFrame, path: Path) -> None:
    """Each training's TSR by model, coloured by where it was trained, the pooled TSR with its
    interval, and the target."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    colors = ("tab:blue", "tab:orange", "tab:green")
    models = list(table["model"])
    for i, model in enumerate(models):
        g = allt[allt["model"] == model]
        for (label, seeds), color in zip(GROUPS, colors):
            sel = g[g["seed"].isin(seeds)]
            ax.scatter(100.0 * sel["successes"] / sel["n"], np.full(len(sel), i) + 0.12 * (colors.index(color) - 1),
                       color=color, s=22, zorder=3, label=label if i == 0 else None)
        r = table[table["model"] == model].iloc[0]
        ax.errorbar([r.pooled_tsr], [i - 0.3], xerr=[[r.pooled_tsr - r.lo], [r.hi - r.pooled_tsr]], fmt="D",
                    color="k", ms=5, capsize=3, label="pooled [95% t over trainings]" if i == 0 else None)
    target = metrics.TSR_TARGETS[TASK]
    ax.axvline(target, color="tab:red", ls="--", lw=1, label=f"target {target:g}%")
    ax.set_yticks(range(len(models)), [paper.MODEL_LABELS[m] for m in models], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlim(-2, 102)
    ax.set_xlabel("wiping TSR on the 50 development starts (%), one dot per training", fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3, frameon=False)
    fig.tight_layout()
    save_figure(path, fig)


def build(run_dir: Path) -> tuple[pd.DataFrame, str]:
    """wiping_pool.csv's rows, wiping_pool.md's text and the trainings from a run dir's tables and the
    experiment's jobs."""
    allt, missing_jobs = trainings(run_dir)
    table = summary(allt, missing_jobs)
    return table, render(table, missing_jobs), allt


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    args = ap.parse_args(argv)
    table, md, allt = build(args.run_dir)
    tables = args.run_dir / "tables"
    write_csv(tables / "wiping_pool.csv", table)
    write_text(tables / "wiping_pool.md", md)
    figure(allt, table, tables / "wiping_pool.png")
    print(md)


if __name__ == "__main__":
    run_stage(main)
