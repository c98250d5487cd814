"""What a training seed is made of (experiments/seed_factors.toml; issue 34's "within 20 points"):
the seed's two parts set apart, the initial weights (03_train.py --seed) and the batch order
(--batch-seed), for ACT and CVAE-LSTM on pick-and-place.

Each training is fixed by its pair (weights seed m, batch seed b). The 3 x 3 grid m in {0, 1, 2},
b in {1, 2, 3}, all trained on one machine; the diagonal b = m + 1 is what every committed run
draws. Each cell is its successes on the same 50 development starts at neutral z. The reading,
fixed in the experiment file before its jobs ran:
- a two-way additive decomposition of the 3 x 3 successes (weights seed as rows, batch seed as
  columns): each factor's sum of squares, its share of the total and its F test against the
  residual (2 and 4 degrees of freedom);
- the range of successes along a row (the weights fixed, only the batch order changed), along a
  column (the batch order fixed, only the weights changed), each averaged, and along the diagonal;
- a factor "carries the spread" if its p < 0.05 and its sum of squares is at least half the total;
  if neither does, the spread belongs to neither part alone.
Beyond that reading (said so in the table): what interchangeable trainings would give on the same
starts (each start's 9 outcomes shuffled between the trainings, as scripts/seed_spread.py does
between seeds): how often the 9 spread as far as measured (their variance), and how often each
factor's sum of squares is as large.
Twins of the diagonal, the same training with only the last bits changed (each reading fixed
before its jobs rolled out): the machine twins are the demos study's person case (the same seeds,
demos and settings, trained and rolled out on another machine); the thread twins retrain the
diagonal here at 2 torch threads. "The last bits alone give a new draw" for a model if its 3 twins
differ from the diagonal by TWIN_DRAW or more successes on average.

Beyond the reading too, where the weights are on this disk (the experiment's weights.pt are not
committed, so a fresh clone keeps the committed seed_factors_distances.csv until it retrains):
how far apart the evaluated weights lie, ||a - b|| / rms(||a||, ||b||) over every float tensor,
for the twins and for pairs that differ in the batch order, the weights seed, or both; a machine
twin's weights are the main run's committed weights of that seed (the same training as the demos
study's person case, on the same machine).

Inputs:  DIR/<task>_<model>_seed<m>_batch<b>[_threads2]/rollouts/<task>/<model>/{rollouts.csv,info.json},
         DEMOS/person/<task>_<model>_seed<m>/rollouts/... (the machine twins)
         MAIN/checkpoints/..., MAIN/seeds/seed<m>/checkpoints/... (the machine twins' weights)
Outputs: TABLES/seed_factors.{md,csv}, TABLES/seed_factors_{summary,twins,distances}.csv,
         TABLES/seed_factors.png
Usage:   .venv/bin/python scripts/sweep.py seed_factors
         .venv/bin/python scripts/seed_factors.py [--run-dir results/cpu/pilots/seed_factors]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import metrics, results, tables  # noqa: E402
from common.evaluate.rollout import START_SPLITS, starts_specs  # noqa: E402
from common.io import StageError, check_at_least, run_stage, write_csv, write_text  # noqa: E402

EXPERIMENT, DIAGONAL_EXPERIMENT, DIAGONAL_CASE = "seed_factors", "demos_seeds", "person"
TASK, MODELS = "pick_and_place", ("act", "cvae_lstm")
WEIGHT_SEEDS, BATCH_SEEDS = (0, 1, 2), (1, 2, 3)
ALPHA, SHARE = 0.05, 0.5  # the reading's thresholds: p < ALPHA and a share >= SHARE of the total
TWIN_DRAW = 5  # successes of 50 (10 points, half the issue's criterion): the twins' reading
WITHIN = 10  # successes of 50: the "3 seeds within 20 points"
PERMUTATIONS, PERM_SEED = 20000, 0
DEV_STARTS = {s.seed for s in starts_specs(START_SPLITS["dev"])}


def read_job(job_dir: Path, model: str) -> dict | None:
    """A finished job's development-start outcomes (start seed -> success), failures and weights
    sha256, or None where it has not rolled out yet."""
    df = results.read_rollouts(job_dir, TASK, model)
    df = None if df is None else df[df["kind"] == "starts"]
    if df is None or df.empty:
        return None
    if set(df["init_seed"]) - DEV_STARTS:
        raise StageError(f"{job_dir}: starts that are not the development starts")
    success = df.set_index("init_seed")["success"]
    reasons = df.loc[~df["success"], "failure_reason"].value_counts()
    info = json.loads((job_dir / "rollouts" / TASK / model / "info.json").read_text())
    return dict(outcomes=success, sha256=info.get("checkpoint_sha256", ""),
                failures="; ".join(f"{k} {v}" for k, v in reasons.items()))


def collect(run_dir: Path, demos_dir: Path) -> tuple[dict, dict]:
    """{(model, m, b): job} over the 3 x 3 grid, and {(kind, model, m, b): job} of the twins:
    kind "machine" (the demos study's person case) or "threads" (2 torch threads)."""
    cells, twins = {}, {}
    _, jobs = sweep.load_experiment(EXPERIMENT, {"run_dir": str(run_dir)})
    for job in jobs:
        p = job.params
        got = read_job(job.job_dir, p["model"])
        key = (p["model"], int(p["seed"]), int(p["batch_seed"]))
        if got is None:
            continue
        if int(p["threads"]) == 1:
            cells[key] = dict(got, source=str(job.job_dir))
        else:
            twins[("threads", *key)] = dict(got, source=str(job.job_dir))
    _, jobs = sweep.load_experiment(DIAGONAL_EXPERIMENT, {"run_dir": str(demos_dir)})
    for job in jobs:
        p = job.params
        if p["case"] != DIAGONAL_CASE or p["model"] not in MODELS or p["task"] != TASK:
            continue
        got = read_job(job.job_dir, p["model"])
        if got is not None:
            key = ("machine", p["model"], int(p["seed"]), int(p["seed"]) + 1)
            twins[key] = dict(got, source=str(job.job_dir))
    return cells, twins


def decompose(y: np.ndarray) -> dict:
    """Two-way additive decomposition of a rows x cols table without replication: sums of squares,
    each factor's F against the residual and its p."""
    a, b = y.shape
    grand = y.mean()
    ss_rows = b * float(((y.mean(1) - grand) ** 2).sum())
    ss_cols = a * float(((y.mean(0) - grand) ** 2).sum())
    ss_total = float(((y - grand) ** 2).sum())
    ss_resid = max(ss_total - ss_rows - ss_cols, 0.0)
    df_r, df_c, df_e = a - 1, b - 1, (a - 1) * (b - 1)
    out = dict(ss_total=ss_total, ss_rows=ss_rows, ss_cols=ss_cols, ss_resid=ss_resid)
    for name, ss, df in (("rows", ss_rows, df_r), ("cols", ss_cols, df_c)):
        f = (ss / df) / (ss_resid / df_e) if ss_resid > 0 else np.inf
        out[f"f_{name}"], out[f"p_{name}"] = f, float(stats.f.sf(f, df, df_e))
        out[f"share_{name}"] = ss / ss_total if ss_total > 0 else np.nan
    return out


def permuted(x: np.ndarray, n_perm: int, seed: int = PERM_SEED) -> dict[str, np.ndarray]:
    """x: (starts, 3, 3) outcomes. Each start's 9 outcomes shuffled between the trainings: the
    variance of the 9 successes and each factor's sum of squares, per permutation."""
    rng = np.random.default_rng(seed)
    n = x.shape[0]
    flat = x.reshape(n, -1)
    out = {"var": np.empty(n_perm), "ss_rows": np.empty(n_perm), "ss_cols": np.empty(n_perm)}
    for i in range(n_perm):
        y = rng.permuted(flat, axis=1).sum(0).reshape(3, 3).astype(float)
        d = decompose(y)
        out["var"][i], out["ss_rows"][i], out["ss_cols"][i] = y.var(), d["ss_rows"], d["ss_cols"]
    return out


def verdict(d: dict) -> str:
    carriers = [name for key, name in (("rows", "the weights seed"), ("cols", "the batch order"))
                if d[f"p_{key}"] < ALPHA and d[f"share_{key}"] >= SHARE]
    if carriers:
        return f"{' and '.join(carriers)} carries the spread"
    return "neither part alone carries the spread"


def analyse(cells: dict, n_perm: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    rows, summary = [], []
    for (model, m, b), c in sorted(cells.items()):
        rows.append(dict(task=TASK, model=model, weights_seed=m, batch_seed=b,
                         diagonal=b == m + 1, successes=int(c["outcomes"].sum()),
                         n=len(c["outcomes"]), failures=c["failures"], source=c["source"]))
    for model in MODELS:
        keys = [(model, m, b) for m in WEIGHT_SEEDS for b in BATCH_SEEDS]
        if not all(k in cells for k in keys):
            summary.append(dict(task=TASK, model=model, cells=sum(k in cells for k in keys)))
            continue
        frame = pd.DataFrame({k: cells[k]["outcomes"] for k in keys})
        if frame.isna().any().any():
            raise StageError(f"{model}: the trainings rolled out different starts")
        x = frame.to_numpy(bool).reshape(len(frame), 3, 3)
        y = x.sum(0).astype(float)
        d = decompose(y)
        perm = permuted(x, n_perm)
        summary.append(dict(
            task=TASK, model=model, cells=9, n_starts=len(frame),
            successes=" ".join(str(int(v)) for v in y.ravel()), **d,
            range_within_rows=float(np.mean(y.max(1) - y.min(1))),
            range_within_cols=float(np.mean(y.max(0) - y.min(0))),
            range_diagonal=float(np.ptp([y[i, i] for i in range(3)])),
            range_all=float(np.ptp(y)), range_min=float(y.min()), range_max=float(y.max()),
            share_resid=d["ss_resid"] / d["ss_total"] if d["ss_total"] > 0 else np.nan,
            sd_all=float(y.std(ddof=1)),
            p_perm_var=float((perm["var"] >= y.var() - 1e-9).mean()),
            p_perm_rows=float((perm["ss_rows"] >= d["ss_rows"] - 1e-9).mean()),
            p_perm_cols=float((perm["ss_cols"] >= d["ss_cols"] - 1e-9).mean()),
            perm_sd_median=float(np.median(np.sqrt(perm["var"] * 9 / 8))),
            verdict=verdict(d)))
    return pd.DataFrame(rows), pd.DataFrame(summary)


TWIN_KINDS = {"machine": "another machine (the demos study's person case)",
              "threads": "2 torch threads, this machine"}


def twins_frame(cells: dict, twins: dict) -> pd.DataFrame:
    """One row per twin found: its successes beside the diagonal training's here, the starts whose
    outcome flips, and whether the evaluated weights are the same bits."""
    rows = []
    for (kind, *key), twin in sorted(twins.items()):
        ref = cells.get(tuple(key))
        if ref is None:
            continue
        model, m, b = key
        a, t = int(ref["outcomes"].sum()), int(twin["outcomes"].sum())
        if set(ref["outcomes"].index) != set(twin["outcomes"].index):
            raise StageError(f"{model} seed {m}: the twin rolled out other starts")
        flips = int((ref["outcomes"].sort_index() != twin["outcomes"].sort_index()).sum())
        rows.append(dict(kind=kind, task=TASK, model=model, weights_seed=m, batch_seed=b,
                         here=a, twin=t, diff=t - a, starts_flipped=flips,
                         same_weights=bool(ref["sha256"]) and ref["sha256"] == twin["sha256"],
                         failures=twin["failures"]))
    return pd.DataFrame(rows)


def twins_text(tw: pd.DataFrame) -> str:
    if tw.empty:
        return "Twins: none rolled out yet.\n"
    body = [[TWIN_KINDS[r.kind], paper.MODEL_LABELS[r.model], str(r.weights_seed), str(r.here),
             str(r.twin), f"{r.diff:+d}", str(r.starts_flipped), "yes" if r.same_weights else "no"]
            for r in tw.itertuples()]
    lines = []
    for (kind, model), g in tw.groupby(["kind", "model"], sort=False):
        mean = float(g["diff"].abs().mean())
        reading = ("the last bits alone give a new draw" if len(g) == 3 and mean >= TWIN_DRAW
                   else "the last bits alone move it less than that" if len(g) == 3
                   else f"{len(g)} of 3 twins: not read yet")
        lines.append(f"- {TWIN_KINDS[kind]}, {paper.MODEL_LABELS[model]}: mean |difference| "
                     f"{mean:.1f} successes (reading, fixed first: {TWIN_DRAW} or more = a new "
                     f"draw): {reading}.")
    return tables.markdown(
        "Twins of the diagonal: the same seeds, demos and settings, only the last bits changed",
        ["twin", "model", "weights seed", "successes here (1 thread)", "twin's successes",
         "difference", "starts whose outcome flips", "same weights"], body,
        "Each twin is rolled out on the same 50 development starts as the diagonal training here "
        "(the cell of batch seed = weights seed + 1).") + "\n" + "\n".join(lines) + "\n"


def add_chances(summary: pd.DataFrame, cells: dict, tw: pd.DataFrame, twins: dict) -> pd.DataFrame:
    """Beyond the reading: each model's twins' mean |difference| per kind, and the share of every
    3 trainings that lie within WITHIN successes, over the grid and over the grid with its twins."""
    cols: dict[str, list] = {}
    for model, n_starts in zip(summary["model"], summary["n_starts"]):
        row = {}
        for kind in TWIN_KINDS:
            g = tw[(tw["kind"] == kind) & (tw["model"] == model)] if not tw.empty else tw
            row[f"twins_{kind}_n"] = len(g)
            row[f"twins_{kind}_mean_abs_diff"] = float(g["diff"].abs().mean()) if len(g) else np.nan
        grid = [int(c["outcomes"].sum()) for (m_, *_), c in cells.items() if m_ == model]
        every = grid + [int(t["outcomes"].sum()) for (_, m_, *_), t in twins.items() if m_ == model]
        row.update(n_grid=len(grid), n_all=len(every), within_grid=metrics.chance_within(grid, WITHIN),
                   within_all=metrics.chance_within(every, WITHIN))
        # what the spread implies: the trainings a pooled TSR needs for a 95% interval of +-WITHIN
        # points (half the criterion's 20), every measured training counted as one draw
        sd_points = 100.0 * float(np.std(every, ddof=1)) / n_starts if len(every) > 1 else np.nan
        row.update(sd_all_points=sd_points, trainings_for_half_width=(
            metrics.trainings_for_halfwidth(sd_points, metrics.HALF_WIDTH_PTS) if np.isfinite(sd_points)
            else np.nan))
        for k, v in row.items():
            cols.setdefault(k, []).append(v)
    return summary.assign(**cols)


def chances_text(summary: pd.DataFrame) -> str:
    body = [[paper.MODEL_LABELS[r.model], f"{r.within_grid:.0%} of {int(r.n_grid)}",
             f"{r.within_all:.0%} of {int(r.n_all)}",
             f"{r.sd_all_points:.1f}" if np.isfinite(r.sd_all_points) else "--",
             f"{r.trainings_for_half_width:.0f}" if np.isfinite(r.trainings_for_half_width) else "--"]
            for r in summary.itertuples()]
    return tables.markdown(
        f"Beyond the reading: how often three of these trainings meet the criterion (successes "
        f"within {WITHIN} of one another, {2 * WITHIN} points of 50)",
        ["model", "every 3 of the grid's trainings", "every 3 of the grid's and the twins' trainings",
         "sd of TSR over all of them (points)",
         f"trainings for a 95% interval of +-{metrics.HALF_WIDTH_PTS:.0f} points"],
        body,
        "The share of all 3-subsets of the measured trainings (the same data, protocol and "
        "development starts; each a training whose seeds or last bits differ) whose successes lie "
        "within the criterion: the chance that three such draws meet it, with the starts' noise "
        "included. The last two columns: the sd of the TSR over every measured training, and the "
        "fewest trainings whose pooled TSR would have a Student t 95% interval of "
        f"+-{metrics.HALF_WIDTH_PTS:.0f} points at that sd (metrics.trainings_for_halfwidth).")


def render(per_cell: pd.DataFrame, summary: pd.DataFrame, run_dir: Path,
           n_perm: int = PERMUTATIONS) -> str:
    parts = []
    for model in MODELS:
        sel = per_cell[per_cell["model"] == model]
        grid = {(r.weights_seed, r.batch_seed): r.successes for r in sel.itertuples()}
        body = [[f"weights seed {m}"] + [
            ("--" if (m, b) not in grid else f"**{grid[m, b]}**" if b == m + 1 else str(grid[m, b]))
            for b in BATCH_SEEDS] for m in WEIGHT_SEEDS]
        parts.append(tables.markdown(
            f"{paper.MODEL_LABELS[model]}, pick-and-place: successes on the 50 development starts "
            f"by weights seed (rows) and batch seed (columns)",
            ["", *(f"batch seed {b}" for b in BATCH_SEEDS)], body,
            "Bold: the diagonal (batch seed = weights seed + 1), the pairs every committed run "
            "draws; all nine trained on this machine."))
    srows = []
    for r in summary.itertuples():
        if r.cells < 9:
            srows.append([paper.MODEL_LABELS[r.model], f"{r.cells} of 9 cells"] + ["--"] * 6)
            continue
        srows.append([
            paper.MODEL_LABELS[r.model],
            f"{r.share_rows:.0%}, F {r.f_rows:.2f} (p {r.p_rows:.3g})",
            f"{r.share_cols:.0%}, F {r.f_cols:.2f} (p {r.p_cols:.3g})",
            f"{r.ss_resid / r.ss_total:.0%}",
            f"{r.range_within_rows:.1f} / {r.range_within_cols:.1f} / {r.range_diagonal:.0f}",
            f"{r.p_perm_var:.3g} (sd {r.sd_all:.1f} against {r.perm_sd_median:.1f})",
            f"{r.p_perm_rows:.3g} / {r.p_perm_cols:.3g}", r.verdict])
    parts.append(tables.markdown(
        "The spread set apart: the weights seed against the batch order",
        ["model", "weights seed: share of SS, F test", "batch order: share of SS, F test",
         "residual (interaction)", "range of successes: batch order alone / weights alone / both "
         "(diagonal)", "beyond the reading: interchangeable trainings, P(variance >= measured)",
         "beyond the reading: P(SS >= measured), weights / batch order", "reading (fixed first)"],
        srows,
        f"Generated by scripts/seed_factors.py from {run_dir}. "
        f"Two-way additive decomposition of each model's 3 x 3 successes (F with 2 and 4 df); a "
        f"factor carries the spread if p < {ALPHA} and its share is at least {SHARE:.0%}. Ranges: "
        f"the mean over rows of a row's range (the weights fixed), over columns of a column's "
        f"range, and the diagonal's. Interchangeable trainings: {n_perm} shuffles of each "
        f"start's 9 outcomes between the trainings (seed {PERM_SEED}); sd of the 9 successes "
        f"measured against the shuffles' median."))
    return "\n".join(parts)


def relative_distance(a: dict, b: dict) -> float:
    """||a - b|| / rms(||a||, ||b||) over the float tensors of two state dicts (summed by numpy in
    float64, whose order does not depend on torch's thread count, as torch's sum's does)."""
    keys = [k for k in a if a[k].is_floating_point()]
    x = {k: a[k].double().numpy() for k in keys}
    y = {k: b[k].double().numpy() for k in keys}
    diff = sum(float(np.sum((x[k] - y[k]) ** 2)) for k in keys)
    norm = sum(float(np.sum(x[k] ** 2) + np.sum(y[k] ** 2)) for k in keys) / 2
    return float(np.sqrt(diff / norm))


def distances(run_dir: Path, main_run_dir: Path) -> pd.DataFrame | None:
    """Relative distances between evaluated weights by kind of pair, or None where a weights.pt
    is missing (a fresh clone: the experiment's weights are not committed)."""
    import torch

    def load(path: Path) -> dict | None:
        return torch.load(path, weights_only=True)["state_dict"] if path.exists() else None

    def here(model, m, b, suffix=""):
        return load(run_dir / f"{TASK}_{model}_seed{m}_batch{b}{suffix}" / "checkpoints" / TASK
                    / model / "weights.pt")

    rows = []
    for model in MODELS:
        grid = {(m, b): here(model, m, b) for m in WEIGHT_SEEDS for b in BATCH_SEEDS}
        if any(v is None for v in grid.values()):
            return None
        pairs = {
            ("batch_order", "batch order alone (same row)"): [((m, b), (m, c)) for m in WEIGHT_SEEDS
                                             for b in BATCH_SEEDS for c in BATCH_SEEDS if b < c],
            ("weights_seed", "weights seed alone (same column)"): [((m, b), (n, b)) for b in BATCH_SEEDS
                                                 for m in WEIGHT_SEEDS for n in WEIGHT_SEEDS if m < n],
            ("both", "both (the diagonal)"): [((m, m + 1), (n, n + 1)) for m in WEIGHT_SEEDS
                                    for n in WEIGHT_SEEDS if m < n]}
        for (kind, label), ps in pairs.items():
            d = [relative_distance(grid[p], grid[q]) for p, q in ps]
            rows.append(dict(task=TASK, model=model, pair=kind, label=label, n=len(d),
                             mean=float(np.mean(d)),
                             min=float(np.min(d)), max=float(np.max(d))))
        for kind, label, other in (
                ("machine_twin", "machine twin", lambda m: load(results.weights_path(
                    results.seed_run_dir(main_run_dir, m), TASK, model))),
                ("thread_twin", "thread twin", lambda m: here(model, m, m + 1, "_threads2"))):
            d = [relative_distance(grid[m, m + 1], w) for m in WEIGHT_SEEDS
                 if (w := other(m)) is not None]
            if d:
                rows.append(dict(task=TASK, model=model, pair=kind, label=label, n=len(d),
                                 mean=float(np.mean(d)),
                                 min=float(np.min(d)), max=float(np.max(d))))
    return pd.DataFrame(rows)


def figure(per_cell: pd.DataFrame, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(MODELS), figsize=(4.2 * len(MODELS), 3.6), constrained_layout=True)
    for ax, model in zip(np.atleast_1d(axes), MODELS):
        y = np.full((3, 3), np.nan)
        for r in per_cell[per_cell["model"] == model].itertuples():
            y[WEIGHT_SEEDS.index(r.weights_seed), BATCH_SEEDS.index(r.batch_seed)] = r.successes
        im = ax.imshow(y, vmin=0, vmax=50, cmap="viridis")
        for i in range(3):
            for j in range(3):
                if not np.isnan(y[i, j]):
                    ax.text(j, i, f"{y[i, j]:.0f}", ha="center", va="center",
                            color="w" if y[i, j] < 30 else "k",
                            fontweight="bold" if j == i else "normal")
        ax.set_xticks(range(3), [f"batch {b}" for b in BATCH_SEEDS])
        ax.set_yticks(range(3), [f"weights {m}" for m in WEIGHT_SEEDS])
        ax.set_title(f"{paper.MODEL_LABELS[model]}: successes of 50")
    fig.colorbar(im, ax=axes, shrink=0.8)
    fig.suptitle("Pick-and-place, development starts: weights seed x batch-order seed "
                 "(bold: the pairs the committed runs draw)", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu/pilots/seed_factors"))
    ap.add_argument("--demos-run-dir", type=Path, default=Path("results/cpu/pilots/demos_seeds"))
    ap.add_argument("--main-run-dir", type=Path, default=Path("results/cpu"),
                    help="the main run (its committed weights are the machine twins')")
    ap.add_argument("--tables", type=Path, default=Path("results/cpu/tables"))
    ap.add_argument("--permutations", type=int, default=PERMUTATIONS)
    args = ap.parse_args(argv)
    check_at_least(args, 100, "permutations")
    cells, twins = collect(args.run_dir, args.demos_run_dir)
    if not cells:
        raise StageError(f"no finished job of {EXPERIMENT} under {args.run_dir} "
                         f"(run scripts/sweep.py {EXPERIMENT})")
    per_cell, summary = analyse(cells, args.permutations)
    tw = twins_frame(cells, twins)
    summary = add_chances(summary, cells, tw, twins)
    text = (render(per_cell, summary, args.run_dir, args.permutations) + "\n" + twins_text(tw)
            + "\n" + chances_text(summary))
    write_csv(args.tables / "seed_factors.csv", per_cell)
    write_csv(args.tables / "seed_factors_twins.csv", tw)
    write_csv(args.tables / "seed_factors_summary.csv", summary)
    write_text(args.tables / "seed_factors.md", text)
    figure(per_cell, args.tables / "seed_factors.png")
    dist = distances(args.run_dir, args.main_run_dir)
    if dist is None:
        print(f"seed_factors: a weights.pt of the grid is missing under {args.run_dir}; "
              f"seed_factors_distances.csv left as it is")
    else:
        write_csv(args.tables / "seed_factors_distances.csv", dist)
    print(text)


if __name__ == "__main__":
    run_stage(main)
