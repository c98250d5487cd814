"""Pick-and-place success under the two readings of the paper's definition (CHOICES
"placement_success"): the committed one, in which the block must end inside one of the three
placement areas, and the paper's four listed failure cases alone, in which a block set down
outside the areas also counts (the same check without its area test).

The paper: success is "grasping the object from the initial pose and placing it onto the
designated workspace"; the failures "included missing the object during grasping, unintended
gripper actuation mid-air, failure to open the gripper during placement, or unintentional
stopping". Every table here uses the first reading. This script rolls nothing out: a rollout's
`failure_reason` already says when its only fault was the place ("block not placed in an area",
tasks.pick_and_place_check's last test), so the second reading is the first one's successes plus
those rollouts. It reads the committed rollouts.csv files:

  the committed run, each training seed (DIR, DIR/seeds/seed<k>): the 50 evaluation starts and
      the z_cmd grid's 8 matched sets (results.grid_rows, the paper-format table's TSR)
  the paper's protocol (DIR/pilots/paper_protocol, paper_protocol_proposed): ACT at seeds 0-5 and
      ACT (Proposed) at seeds 0-2, the 50 development starts
  the demos study's paper sizes (DIR/pilots/demos_seeds, descriptive): its person case (batch 64,
      LSTM hidden 128) beside the paper's batch of 256 (ACT, CVAE-LSTM) and the paper's LSTM
      hidden size of 256 (CVAE-LSTM), seeds 0-2, the 50 development starts

and gives each training's TSR under both readings, and per model the two criteria the evaluated-
weights work is judged by: every seed at least claims.PP_HIGH_TSR, and the seeds within
metrics.SEEDS_WITHIN_PTS points of one another.

Inputs:  DIR/rollouts/pick_and_place/<model>/rollouts.csv, DIR/seeds/seed<k>/rollouts/...,
         DIR/pilots/paper_protocol{,_proposed}/paper/pick_and_place_<model>_seed<k>/rollouts/pick_and_place/<model>/rollouts.csv
         DIR/pilots/demos_seeds/<case>/pick_and_place_<model>_seed<k>/rollouts/pick_and_place/<model>/rollouts.csv
Outputs: DIR/tables/success_readings.csv   one row per training and rollout kind
         DIR/tables/success_readings.md    that, and per model the criteria under each reading
         DIR/tables/success_readings.png   each training's TSR under both readings
Usage:   .venv/bin/python scripts/success_readings.py [--run-dir results/cpu]
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import claims, metrics, results, tables  # noqa: E402
from common.io import StageError, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402

TASK = "pick_and_place"
PLACE_ONLY = "block not placed in an area"  # tasks.pick_and_place_check's area test
HIGH = claims.PP_HIGH_TSR
WITHIN = metrics.SEEDS_WITHIN_PTS
# The paper's protocol's jobs (experiments/paper_protocol.toml, paper_protocol_proposed.toml): model, folder
PROTOCOL = {"act": Path("pilots") / "paper_protocol" / "paper",
            "act_proposed": Path("pilots") / "paper_protocol_proposed" / "paper"}
# The demos study's cases at the paper's sizes, and its person case they are read against
# (experiments/demos_seeds.toml): source -> (case folder, models)
DEMOS = Path("pilots") / "demos_seeds"
DEMOS_CASES = {"demos_person": ("person", ("act", "cvae_lstm")),
               "demos_batch256": ("person_batch256", ("act", "cvae_lstm")),
               "demos_hidden256": ("person_hidden256", ("cvae_lstm",))}
SOURCES = {"starts": "evaluation starts (50)", "grid": "z_cmd grid, 8 sets", "protocol": "development starts (50), the paper's protocol",
           "demos_person": "development starts (50), the demos study's person case (batch 64, LSTM hidden 128)",
           "demos_batch256": "development starts (50), the paper's batch of 256",
           "demos_hidden256": "development starts (50), the paper's LSTM hidden size of 256"}
COLUMNS = ["source", "model", "seed", "n", "successes", "not_placed", "successes_listed", "tsr", "tsr_listed"]
CRITERIA_COLUMNS = ["source", "model", "seeds"] + [f"{k}{tag}" for tag in ("", "_listed")
                                                   for k in ("range", "within", "share3", "all_high", "pooled")]


def counts(df: pd.DataFrame) -> dict:
    """n, successes under the committed reading, the rollouts whose only fault was the place, and
    the successes under the listed-failures reading (the two summed)."""
    ok = results.as_bool(df["success"])
    place = (~ok) & (df["failure_reason"].fillna("") == PLACE_ONLY).to_numpy()
    n, k, p = len(df), int(ok.sum()), int(place.sum())
    return dict(n=n, successes=k, not_placed=p, successes_listed=k + p,
                tsr=100.0 * k / n, tsr_listed=100.0 * (k + p) / n)


def training_rows(run_dir: Path) -> pd.DataFrame:
    """One row per (source, model, training seed) that the committed files hold."""
    rows = []
    for seed, d in results.seed_run_dirs(run_dir).items():
        for model in results.ROW_ORDER:
            df = results.read_rollouts(d, TASK, model)
            if df is None:
                continue
            for source, part in (("starts", df[df["kind"] == "starts"]), ("grid", results.grid_rows(df))):
                if len(part):
                    rows.append(dict(source=source, model=model, seed=seed, **counts(part)))
    jobs = [("protocol", model, run_dir / folder) for model, folder in PROTOCOL.items()]
    jobs += [(source, model, run_dir / DEMOS / case) for source, (case, models) in DEMOS_CASES.items()
             for model in models]
    for source, model, folder in jobs:
        for seed, job in sorted((sweep.job_seed(p), p) for p in folder.glob(f"{TASK}_{model}_seed*")):
            df = results.read_rollouts(job, TASK, model)
            if df is not None and len(df[df["kind"] == "starts"]):
                rows.append(dict(source=source, model=model, seed=seed, **counts(df[df["kind"] == "starts"])))
    if not rows:
        raise StageError(f"no pick-and-place rollouts under {run_dir} (run 04_rollout.py first)")
    return pd.DataFrame(rows, columns=COLUMNS).sort_values(["source", "model", "seed"], kind="stable",
                                                           key=lambda c: c.map(_order) if c.name != "seed" else c)


def _order(v):
    keys = list(SOURCES) + list(results.ROW_ORDER)
    return keys.index(v) if v in keys else len(keys)


def criteria(df: pd.DataFrame) -> pd.DataFrame:
    """Per (source, model) with at least two trainings, under each reading: the per-seed TSRs,
    their range, whether it is within WITHIN points (and, over more than 3 trainings, the share of
    every 3 of them that are: metrics.chance_within, as tables/levers.md), and whether every seed
    reaches HIGH."""
    out = []
    for (source, model), g in df.groupby(["source", "model"], sort=False):
        if len(g) < 2:
            continue
        row = dict(source=source, model=model, seeds=" ".join(map(str, g["seed"])))
        for tag, col in (("", "tsr"), ("_listed", "tsr_listed")):
            v = g[col].to_numpy(float)
            row[f"range{tag}"] = float(v.max() - v.min())
            row[f"within{tag}"] = bool(v.max() - v.min() <= WITHIN + 1e-9)  # a TSR of k/104 is not exact
            row[f"share3{tag}"] = metrics.chance_within(v, WITHIN)
            row[f"all_high{tag}"] = bool((v >= HIGH).all())
            row[f"pooled{tag}"] = float(100.0 * g[f"successes{tag}"].sum() / g["n"].sum())
        out.append(row)
    return pd.DataFrame(out, columns=CRITERIA_COLUMNS)


def markdown(df: pd.DataFrame, crit: pd.DataFrame) -> str:
    def per_seed(g, col):
        return " / ".join(f"{v:.0f}" for v in g[col])

    rows = []
    for (source, model), g in df.groupby(["source", "model"], sort=False):
        c = crit[(crit["source"] == source) & (crit["model"] == model)]
        c = c.iloc[0] if len(c) else None
        yes = {True: "yes", False: "no"}

        def within(tag):
            w = yes[c[f"within{tag}"]]
            return w if len(g) <= 3 else f"{w} ({c[f'share3{tag}']:.2f} of every 3)"
        rows.append([SOURCES[source], paper.MODEL_LABELS[model], " ".join(map(str, g["seed"])),
                     f"{int(g['not_placed'].sum())} of {int(g['n'].sum())}",
                     per_seed(g, "tsr"), per_seed(g, "tsr_listed"),
                     "--" if c is None else f"{c['range']:.0f} / {c['range_listed']:.0f}",
                     "--" if c is None else f"{within('')} / {within('_listed')}",
                     "--" if c is None else f"{yes[c['all_high']]} / {yes[c['all_high_listed']]}"])
    return tables.markdown(
        "Pick-and-place success under two readings of 'placing it onto the designated workspace'",
        ["rollouts", "model", "seeds", "set down outside the areas", "TSR per seed (%), in an area",
         "TSR per seed (%), the listed failures only", "range (points)", f"within {WITHIN:.0f}?",
         f"every seed >= {HIGH:.0f}%?"], rows,
        "Generated by scripts/success_readings.py from the committed rollouts.csv files (it rolls nothing out). "
        "In an area: the committed reading, every table's (CHOICES 'placement_success'): the block ends inside one "
        "of the three placement areas. The listed failures only: the paper's four failure cases alone, so a block "
        f"set down outside the areas also succeeds (a rollout failed for '{PLACE_ONLY}' and nothing else). "
        "Where the rollouts' traces were read (tables/placements.md), each such block of ACT at the paper's "
        "protocol lies on the areas' arc between two areas. Pairs a / b: the committed reading / the other. The grid's TSR is the paper-format table's (every z_cmd "
        "setting of the 8 matched sets); development starts: the trainings of experiments/paper_protocol.toml "
        "(ACT) and paper_protocol_proposed.toml (ACT (Proposed)) at batch 256 with dropout 0.1, and the cases of "
        "experiments/demos_seeds.toml (the person's demos, one size changed at a time; descriptive).")


def figure(df: pd.DataFrame, path: Path) -> None:
    plt = pyplot()
    groups = list(df.groupby("source", sort=False))
    ncols = min(3, len(groups))
    nrows = -(-len(groups) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.4 * nrows), squeeze=False, sharey=True)
    for ax in axes.flat[len(groups):]:
        ax.set_visible(False)
    for ax, (source, g) in zip(axes.flat, groups):
        models = list(dict.fromkeys(g["model"]))
        for i, m in enumerate(models):
            r = g[g["model"] == m]
            x = i + np.linspace(-0.15, 0.15, len(r)) if len(r) > 1 else np.array([float(i)])
            ax.vlines(x, r["tsr"], r["tsr_listed"], color="0.6", lw=1)
            ax.plot(x, r["tsr"], "o", color="tab:blue", ms=5, label="in an area (every table's)" if i == 0 else None)
            ax.plot(x, r["tsr_listed"], "^", color="tab:orange", ms=5,
                    label="the listed failures only" if i == 0 else None)
        ax.axhline(HIGH, color="k", ls=":", lw=0.8)
        ax.set_xticks(range(len(models)))
        ax.set_xlim(-0.5, max(len(models), 2) - 0.5)
        ax.set_xticklabels([paper.MODEL_LABELS[m].replace(" (", "\n(") for m in models], fontsize=8)
        ax.set_title(textwrap.fill(SOURCES[source], 48), fontsize=8)
        ax.set_ylim(-3, 103)
    for ax in axes[:, 0]:
        ax.set_ylabel(f"TSR per training (%); dotted: {HIGH:.0f}")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle("Pick-and-place: each training's TSR under the two readings of success", fontsize=10)
    fig.tight_layout()
    save_figure(path, fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    args = ap.parse_args(argv)
    df = training_rows(args.run_dir)
    crit = criteria(df)
    out = args.run_dir / "tables"
    write_csv(out / "success_readings.csv", df)
    write_text(out / "success_readings.md", markdown(df, crit))
    figure(df, out / "success_readings.png")
    print((out / "success_readings.md").read_text())


if __name__ == "__main__":
    run_stage(main)
