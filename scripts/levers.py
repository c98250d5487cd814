"""Every lever tried on the seed spread, in one table and one figure: for each setting of
pick-and-place that was trained more than once, the development-start successes of each of its
trainings, their range against the "within 20 points" criterion, and the TSR pooled over them; on
wiping, each model's six float64 trainings of the committed setting (the one wiping lever row).

It measures nothing new. It re-reads the committed tables of the studies that tried to bring the
training seeds together (docs/WEIGHTS.md, docs/DEMOS_STUDY.md), so that a reader can see at once
that no setting tried narrows what one training achieves:

  weights_arms.csv        the evaluated-weights arms (last iterate, snapshot mean, EMA, decay)
  weights_arms_f64.csv    the same jobs retrained on another host (machine twins), in float64
  budget_arms.csv         twice the budget (EMA, last iterate and SWA at 6400 steps)
  demos_seeds.csv         the demos study over seeds: the clean operator, habits left out, twice
                          the demos, the paper's batch, dropout, the leader target
  demos_seeds_confirm.csv the dropout rule's confirmation at fresh seeds 3-5
  noise_confirm.csv       less gradient noise at fresh seeds 3-5: the paper's batch, a tenth of its lr,
                          and the committed setting retrained here (b1_here, every model, both tasks)
                          (and the settings trained at seeds 0-2 and again at 3-5, as six trainings)
  paper_protocol.csv      the paper's protocol (batch 256 with dropout 0.1) over six seeds 0-5
  paper_protocol_proposed.csv  the same protocol for ACT (Proposed), seeds 0-2
  seed_factors.csv        3 weights seeds x 3 batch orders of the committed setting
  ensembles.csv           six ensembles of three trainings each (beyond the paper)
  seed_spread.csv         the committed seeds on the development and the evaluation starts, for reference
                          (and, with b1_here, each model's six float64 trainings of the committed setting)

Rows with one training are left out (a range needs two). Every row but the last group is on the 50
development starts (rollout.DEV_SEED0); the tables that chose anything chose on those. The
committed setting's row of demos_seeds.csv is the same 3 trainings as the EMA arm's of
weights_arms.csv for ACT and CVAE-LSTM: the script checks that they agree and keeps one.

Inputs:  DIR/tables/<the csvs above> (any missing source is named in the footer)
Outputs: DIR/tables/levers.{md,csv,png}
Usage:   .venv/bin/python scripts/levers.py [--run-dir results/cpu]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import metrics, tables  # noqa: E402
from common.io import StageError, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402

CRITERION = metrics.SEEDS_WITHIN_PTS  # points: "the 3 seeds' 50-start TSRs lie within 20 points"
HALF = metrics.HALF_WIDTH_PTS  # points: the trainings a pooled TSR needs to be known to +-HALF (95%)
TASK = "pick_and_place"
MODELS = ("act", "cvae_lstm", "act_proposed", "cvae_lstm_proposed")

WEIGHTS_ARMS = {"last": "last iterate", "mean": "mean of the last 4 snapshots",
                "ema": "EMA, budget/10 (the evaluated weights)", "decay": "lr linear to 0 over the last 20%"}
BUDGET_ARMS = {"ema": "6400 steps, EMA", "last": "6400 steps, last iterate", "swa": "6400 steps, SWA of the second half"}
DEMOS_CASES = {
    "person": "the committed setting (the person's demos)",
    "base": "the clean scripted operator's demos",
    "person_no_settle": "the person's demos, the settle left out",
    "person_no_noise": "the person's demos, the noise left out",
    "person_no_timing": "the person's demos, the timing left out",
    "person_demos8": "twice the demos (72), 3200 steps",
    "person_demos8_6400": "twice the demos (72), 6400 steps",
    "person_batch256": "the paper's batch of 256",
    "person_dropout01": "the original ACT's dropout of 0.1",
    "person_hidden256": "the paper's LSTM hidden size of 256",
    "person_leader_target": "the leader's next states as the target",
}
CONFIRM_CASES = {"b1": "the committed setting, seeds 3-5", "dropout01": "dropout 0.1, seeds 3-5"}
NOISE_CASES = {"batch256": "the paper's batch of 256, seeds 3-5",
               "lr1e4": "a tenth of the paper's lr (beyond the paper), seeds 3-5",
               "b1_here": "the committed setting retrained here (float64), seeds 3-5"}
# Settings trained at seeds 0-2 (the demos study) and again at the fresh seeds 3-5 (a confirmation):
# their six trainings together. lever key -> (setting, demos_seeds.csv's case, (source, its case)).
SIX_SEEDS = {
    "six_committed": ("the committed setting, seeds 0-5", "person", ("demos_seeds_confirm.csv", "b1")),
    "six_dropout01": ("dropout 0.1, seeds 0-5", "person_dropout01", ("demos_seeds_confirm.csv", "dropout01")),
    "six_batch256": ("the paper's batch of 256, seeds 0-5", "person_batch256", ("noise_confirm.csv", "batch256")),
}
# Every model's six trainings of the committed setting evaluated in float64 on the development
# starts: the committed weights of seeds 0-2 (seed_spread.csv's dev columns, scripts/dev_starts.py)
# and noise_confirm's b1_here, the same setting retrained here at seeds 3-5.
SIX_F64 = ("six_f64", "the committed setting, seeds 0-5, all in float64", "b1_here")
PROTOCOL_CASES = {"paper": "the paper's protocol (batch 256, dropout 0.1), seeds 0-5"}
PROPOSED_PROTOCOL_CASES = {"paper": "the paper's protocol (batch 256, dropout 0.1), seeds 0-2"}
LATIN = ("E0", "E1", "E2", "F0", "F1", "F2")  # ensembles.py's two orthogonal Latin squares
REFERENCE = "for reference: the committed weights"  # the weights every table evaluates, on either set of starts
COLUMNS = ["group", "task", "lever", "setting", "model", "trainings", "successes", "n", "range_pts", "within_criterion",
           "pooled_tsr", "lo", "hi", "share_within", "sd_pts", "trainings_for_half", "starts", "source"]


def _row(group, lever, setting, model, trainings, successes, n, starts, source, task=TASK) -> dict:
    """One setting's row; `lever` is its short key (no spaces, one per task: the docs quote cells by it)."""
    y = np.asarray(successes, float)
    tsrs = 100.0 * y / n
    lo, hi = metrics.seed_interval(tsrs)
    rng = float(tsrs.max() - tsrs.min())
    more = len(y) > 3  # the share and the sd of three trainings say too little to print
    sd = float(np.std(tsrs, ddof=1)) if more else float("nan")
    return dict(group=group, task=task, lever=lever, setting=setting, model=model, trainings=" ".join(map(str, trainings)),
                successes=" ".join(str(int(v)) for v in successes), n=int(n), range_pts=rng,
                within_criterion=bool(rng <= CRITERION), pooled_tsr=float(tsrs.mean()), lo=lo, hi=hi,
                share_within=metrics.chance_within(tsrs, CRITERION) if more else float("nan"), sd_pts=sd,
                trainings_for_half=metrics.trainings_for_halfwidth(sd, HALF) if more else float("nan"),
                starts=starts, source=source)


def _read(tables_dir: Path, name: str, missing: list, task: str | None = TASK) -> pd.DataFrame | None:
    """The table's rows of `task` (None: every task's)."""
    path = tables_dir / name
    if not path.exists():
        missing.append(name)
        return None
    df = pd.read_csv(path)
    return df[df["task"] == task] if "task" in df and task is not None else df


def _n(df: pd.DataFrame) -> int:
    n = set(df["n"])
    if len(n) != 1:
        raise StageError(f"levers: trainings of one row rolled out different numbers of starts: {sorted(n)}")
    return int(n.pop())


def _grouped(df, key_col, labels, group, prefix, source, seed_col="seed", rows=None, skip=()):
    rows = [] if rows is None else rows
    for key, label in labels.items():
        for model in MODELS:
            sel = df[(df[key_col] == key) & (df["model"] == model)].sort_values(seed_col)
            if len(sel) < 2 or (key, model) in skip:
                continue
            rows.append(_row(group, f"{prefix}_{key}", label, model, [f"s{s}" for s in sel[seed_col]], list(sel["successes"]),
                             _n(sel), "development", source))
    return rows


def committed_dev(spread: pd.DataFrame) -> pd.DataFrame:
    """seed_spread.csv's development-start successes of the committed seeds (scripts/dev_starts.py's
    records), one row per task, model and seed with the starts rolled out; none for a model without them."""
    rows = [dict(task=r.task, model=r.model, seed=int(s), successes=int(v), n=int(r.dev_n_starts))
            for r in spread.itertuples() if isinstance(getattr(r, "dev_successes", None), str)
            for s, v in zip(str(r.seeds).split(), r.dev_successes.split())]
    return pd.DataFrame(rows, columns=["task", "model", "seed", "successes", "n"])


def lever_rows(run_dir: Path) -> tuple[pd.DataFrame, list[str]]:
    """The rows of every source found, and the names of those missing."""
    t, missing, rows = run_dir / "tables", [], []
    arms = _read(t, "weights_arms.csv", missing)
    if arms is not None:
        arms = arms[arms["step"] == arms["budget"]]  # the end of the budget, not the spread's steps
        _grouped(arms, "arm", WEIGHTS_ARMS, "evaluated weights", "arm", "weights_arms.csv", rows=rows)
    twins = _read(t, "weights_arms_f64.csv", missing)
    if twins is not None:
        twins = twins[twins["step"] == twins["budget"]]
        _grouped(twins, "arm", {k: f"twins: {v}" for k, v in WEIGHTS_ARMS.items()},
                 "evaluated weights: machine twins, float64", "arm64",
                 "weights_arms_f64.csv", rows=rows)
    budget = _read(t, "budget_arms.csv", missing)
    if budget is not None:
        _grouped(budget[budget["step"] == budget["step"].max()], "arm", BUDGET_ARMS, "twice the budget", "budget",
                 "budget_arms.csv", rows=rows)
    demos = _read(t, "demos_seeds.csv", missing)
    if demos is not None:
        skip = set()
        if arms is not None:  # the same trainings as the EMA arm: check, and keep the arm's row
            for model in ("act", "cvae_lstm"):
                a = arms[(arms["arm"] == "ema") & (arms["model"] == model)].sort_values("seed")
                d = demos[(demos["case"] == "person") & (demos["model"] == model)].sort_values("seed")
                if len(a) and len(d):
                    if list(a["successes"]) != list(d["successes"]) or list(a["seed"]) != list(d["seed"]):
                        raise StageError(f"levers: {model}'s committed setting differs between weights_arms.csv "
                                         f"({list(a['successes'])}) and demos_seeds.csv ({list(d['successes'])})")
                    skip.add(("person", model))
        _grouped(demos, "case", DEMOS_CASES, "demos and protocol", "demos", "demos_seeds.csv", rows=rows, skip=skip)
    confirm = _read(t, "demos_seeds_confirm.csv", missing)
    if confirm is not None:
        _grouped(confirm, "case", CONFIRM_CASES, "fresh seeds", "confirm", "demos_seeds_confirm.csv", rows=rows)
    noise_all = _read(t, "noise_confirm.csv", missing, task=None)
    noise = None if noise_all is None else noise_all[noise_all["task"] == TASK]
    if noise is not None:
        _grouped(noise, "case", NOISE_CASES, "fresh seeds", "noise", "noise_confirm.csv", rows=rows)
    fresh = {"demos_seeds_confirm.csv": confirm, "noise_confirm.csv": noise}
    for key, (setting, case, (source, fresh_case)) in SIX_SEEDS.items():
        if demos is None or fresh[source] is None:
            continue
        for model in MODELS:
            sel = pd.concat([demos[(demos["case"] == case) & (demos["model"] == model)],
                             fresh[source][(fresh[source]["case"] == fresh_case)
                                           & (fresh[source]["model"] == model)]]).sort_values("seed")
            if len(sel) > 3 and sel["seed"].min() <= 2 < sel["seed"].max():  # trainings of both parts
                rows.append(_row("six seeds: 0-2 and fresh 3-5", key, setting, model, [f"s{s}" for s in sel["seed"]],
                                 list(sel["successes"]), _n(sel), "development", f"demos_seeds.csv + {source}"))
    spread_all = _read(t, "seed_spread.csv", missing, task=None)
    spread = None if spread_all is None else spread_all[spread_all["task"] == TASK]
    dev_all = None if spread_all is None else committed_dev(spread_all)
    dev = None if dev_all is None else dev_all[dev_all["task"] == TASK]
    if dev_all is not None and noise_all is not None:
        key, setting, case = SIX_F64
        for task in (TASK, "wiping"):  # the one lever row on wiping: each model's six float64 trainings
            on = "" if task == TASK else f", {task}"
            for model in MODELS:
                first = dev_all[(dev_all["task"] == task) & (dev_all["model"] == model)]
                here = noise_all[(noise_all["task"] == task) & (noise_all["case"] == case)
                                 & (noise_all["model"] == model)].sort_values("seed")
                if not len(first) or len(here) < 2:
                    continue
                if _n(first) != _n(here):
                    raise StageError(f"levers: {model}'s committed seeds rolled out {_n(first)} development "
                                     f"starts of {task} and noise_confirm's {case} {_n(here)}")
                sel = pd.concat([first, here])
                rows.append(_row(f"six seeds in float64: committed 0-2 and retrained 3-5{on}",
                                 key if task == TASK else f"{key}_{task}", (on[2:] + ": " if on else "") + setting,
                                 model, [f"s{v}" for v in sel["seed"]], list(sel["successes"]), _n(here),
                                 "development", "seed_spread.csv + noise_confirm.csv", task=task))
    protocol = _read(t, "paper_protocol.csv", missing)
    if protocol is not None:
        _grouped(protocol, "case", PROTOCOL_CASES, "six seeds: the paper's protocol", "protocol",
                 "paper_protocol.csv", rows=rows)
    proposed = _read(t, "paper_protocol_proposed.csv", missing)
    if proposed is not None:
        _grouped(proposed, "case", PROPOSED_PROTOCOL_CASES, "the paper's protocol for ACT (Proposed)",
                 "protocol_proposed", "paper_protocol_proposed.csv", rows=rows)
    factors = _read(t, "seed_factors.csv", missing)
    if factors is not None:
        for model in MODELS:
            sel = factors[factors["model"] == model].sort_values(["weights_seed", "batch_seed"])
            if len(sel) >= 2:
                rows.append(_row("what a seed is made of", "seed_factors", "3 weights seeds x 3 batch orders", model,
                                 [f"w{w}b{b}" for w, b in zip(sel["weights_seed"], sel["batch_seed"])],
                                 list(sel["successes"]), _n(sel), "development", "seed_factors.csv"))
    ens = _read(t, "ensembles.csv", missing)
    if ens is not None:
        for model in MODELS:
            sel = ens[(ens["model"] == model) & ens["ensemble"].isin(LATIN)]
            sel = sel.set_index("ensemble").reindex([e for e in LATIN if e in set(sel["ensemble"])])
            if len(sel) >= 2:
                rows.append(_row("prediction ensembles (beyond the paper)", "ensembles", "6 ensembles of 3 trainings each",
                                 model, list(sel.index), list(sel["successes"]), _n(sel), "development",
                                 "ensembles.csv"))
    if spread is not None:
        for r in spread.itertuples():
            seeds = [f"s{s}" for s in str(r.seeds).split()]
            d = dev[dev["model"] == r.model]
            if len(d):
                rows.append(_row(REFERENCE, "committed_dev", "the committed seeds 0-2", r.model, seeds,
                                 list(d["successes"]), _n(d), "development", "seed_spread.csv"))
            rows.append(_row(REFERENCE, "committed", "the committed seeds 0-2", r.model, seeds,
                             [int(v) for v in str(r.successes).split()], int(r.n_starts), "evaluation",
                             "seed_spread.csv"))
    if not rows:
        raise StageError(f"levers: none of the sources is in {t} ({', '.join(missing)})")
    return pd.DataFrame(rows, columns=COLUMNS), missing


def markdown(df: pd.DataFrame, missing: list[str]) -> str:
    head = ["group", "setting", "model", "successes per training (of 50)", "range (points)",
            f"within {CRITERION:.0f}?", "pooled TSR (%) [95% t over trainings]",
            f"share of 3 within {CRITERION:.0f}", f"trainings for +-{HALF:.0f} (sd)", "starts"]
    rows = []
    for r in df.itertuples():
        rows.append([r.group, r.setting, paper.MODEL_LABELS[r.model], r.successes.replace(" ", " / "),
                     f"{r.range_pts:.0f}", "yes" if r.within_criterion else "no",
                     f"{r.pooled_tsr:.1f}{tables.interval_text(r.lo, r.hi, 1)}",
                     "" if np.isnan(r.share_within) else f"{r.share_within:.2f}",
                     "" if np.isnan(r.sd_pts) else f"{r.trainings_for_half:.0f} ({r.sd_pts:.1f})", r.starts])
    dev = df[df["starts"] == "development"]
    within = int(dev["within_criterion"].sum())
    wiping = (df["task"] == "wiping").any()
    caption = ("Every setting trained more than once on pick-and-place"
               + (", and on wiping each model's six float64 trainings of the committed setting" if wiping else "")
               + f": how far its trainings spread ({within} of {len(dev)} development-start rows within "
               f"{CRITERION:.0f} points)")
    sources = sorted({name for src in df["source"] for name in src.split(" + ")})
    footer = ("Generated by scripts/levers.py from the committed tables " + ", ".join(sources)
              + " (it rolls nothing out). A training's successes on the 50 development starts "
              "(rollout.DEV_SEED0) unless the starts column says evaluation. Range: the largest minus the "
              "smallest TSR of the row's trainings. Share of 3 within: for rows of more than 3 trainings, "
              "the share of every 3 of them within the criterion (metrics.chance_within), and the trainings a "
              f"pooled TSR would need for a 95% t interval of +-{HALF:.0f} points at their sd in points "
              "(metrics.trainings_for_halfwidth; each training counted with its starts' noise). The pooled interval "
              "treats the training as the cluster (metrics.seed_interval). The demos study's committed-setting "
              "rows of ACT and CVAE-LSTM are the EMA arm's trainings and are shown once. Six seeds: one "
              "setting's trainings at seeds 0-2 (the demos study) and at the fresh seeds 3-5 (its "
              "confirmation) together; noise_confirm.csv's and paper_protocol.csv's were trained here and "
              "evaluated in float64, the older studies' in float32 on the machines they ran on. Six seeds in float64: "
              "the committed weights of seeds 0-2 (scripts/dev_starts.py) with the committed setting retrained "
              "here at seeds 3-5, all evaluated in float64"
              + (", on pick-and-place and (the rows marked wiping) on the 50 development starts of wiping." if wiping
                 else ".")
              + (f" Sources not found: {', '.join(missing)}." if missing else ""))
    return tables.markdown(caption, head, rows, footer)


def figure(df: pd.DataFrame, path: Path) -> None:
    plt = pyplot()
    models = [m for m in MODELS if m in set(df["model"])]
    sizes = [int((df["model"] == m).sum()) for m in models]
    fig, axes = plt.subplots(len(models), 1, figsize=(8.5, 0.28 * sum(sizes) + 1.2 * len(models)),
                             gridspec_kw={"height_ratios": sizes}, squeeze=False)
    for ax, model in zip(axes[:, 0], models):
        sel = df[df["model"] == model].reset_index(drop=True)
        for i, r in sel.iterrows():
            tsrs = np.array([int(v) for v in r.successes.split()]) * 100.0 / r.n
            color = "tab:green" if r.within_criterion else "tab:red"
            ax.plot([tsrs.min(), tsrs.max()], [i, i], color=color, lw=2.5, alpha=0.45, solid_capstyle="butt")
            marker = "o" if r.starts == "development" else "s"
            ax.scatter(tsrs, np.full(len(tsrs), i), color=color, s=18, marker=marker, zorder=3)
            ax.scatter([r.pooled_tsr], [i], color="k", marker="|", s=120, zorder=4)
        ax.set_yticks(range(len(sel)), list(sel.setting), fontsize=7)
        for i in range(1, len(sel)):  # a rule between the groups of levers
            if sel.group[i] != sel.group[i - 1]:
                ax.axhline(i - 0.5, color="0.6", lw=0.6)
        ax.invert_yaxis()
        ax.set_xlim(-2, 102)
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(f"{paper.MODEL_LABELS[model]}, pick-and-place"
                     + (" (the rows marked wiping: wiping)" if (sel.task == "wiping").any() else ""),
                     fontsize=9, loc="left")
    axes[-1, 0].set_xlabel(f"TSR of each training (%); green: within {CRITERION:.0f} points, red: wider; "
                           "| pooled; squares: evaluation starts", fontsize=8)
    fig.tight_layout()
    save_figure(path, fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    a = ap.parse_args(argv)
    df, missing = lever_rows(a.run_dir)
    out = a.run_dir / "tables"
    write_csv(out / "levers.csv", df)
    write_text(out / "levers.md", markdown(df, missing))
    figure(df, out / "levers.png")
    print((out / "levers.md").read_text())


if __name__ == "__main__":
    run_stage(main)
