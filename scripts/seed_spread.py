"""How much of the spread between training seeds is the seeds' own (issue 34's "within 20 points"):
for each (task, model), the 50 evaluation starts' outcomes of the 3 training seeds, and what
interchangeable seeds would give on the same starts.

Every seed's weights are rolled out on the same 50 starts (kind "starts": 04_rollout.py's
independent starts), so each start is a block and each seed a treatment: Cochran's Q tests
whether the seeds' success rates differ beyond what the starts' outcomes allow. The permutation
reading of the same null shuffles, start by start, which seed got which outcome (the starts'
difficulty stays where it is), and gives (i) how often interchangeable seeds spread at least as
far as measured, and (ii) how often they land within 20 points, the issue's criterion. The same
weights rolled out on the 50 development starts (scripts/dev_starts.py, which records each
file's weights digest; a file whose weights are no longer the run's is left out) repeat the
measurement on starts drawn independently of the first: two sets of starts that spread and rank
the seeds alike say the spread belongs to the weights, not to the starts drawn. Both sets
together (100 starts a seed) give each seed's TSR with half the starts' noise.

Inputs:  DIR/rollouts/<task>/<model>/rollouts.csv, DIR/seeds/seed<k>/rollouts/... (kind starts),
         DIR/dev_starts/<task>_<model>_seed<k>.csv where current
Outputs: DIR/tables/seed_spread.{md,csv}
Usage:   .venv/bin/python scripts/seed_spread.py [--run-dir results/cpu] [--permutations 20000]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import metrics, results, tables  # noqa: E402
from common.io import StageError, run_stage, write_csv, write_text  # noqa: E402

CRITERION = metrics.SEEDS_WITHIN_PTS  # points: "the 3 seeds' 50-start TSRs lie within 20 points"
PERM_SEED = 0


def outcomes(run_dir: Path, task: str, model: str) -> pd.DataFrame | None:
    """(start seed x training seed) success matrix on the evaluation starts, or None if a seed's
    rollouts are missing."""
    cols = {}
    for seed, run in results.seed_run_dirs(run_dir).items():
        r = results.read_rollouts(run, task, model)
        r = None if r is None else r[r["kind"] == "starts"]
        if r is None or r.empty:
            return None
        cols[seed] = r.set_index("init_seed")["success"]
    frame = pd.DataFrame(cols)
    if frame.isna().any().any():
        raise StageError(f"{task}/{model}: the seeds' runs rolled out different starts")
    return frame.astype(bool)


def cochran_q(x: np.ndarray) -> tuple[float, float]:
    """Cochran's Q (starts x seeds binary matrix) and its chi-square p (k - 1 df); nan where no
    start's outcome differs between seeds."""
    n, k = x.shape
    col, row = x.sum(0), x.sum(1)
    den = k * row.sum() - (row ** 2).sum()
    if den == 0:
        return float("nan"), float("nan")
    q = (k - 1) * (k * (col ** 2).sum() - row.sum() ** 2) / den
    return float(q), float(stats.chi2.sf(q, k - 1))


def permuted_ranges(x: np.ndarray, n_perm: int, rng: np.random.Generator) -> np.ndarray:
    """Range (max - min) of the seeds' TSRs in points when each start's outcomes are shuffled
    between the seeds (interchangeable seeds on the same starts)."""
    n, k = x.shape
    keys = rng.random((n_perm, n, k))
    order = np.argsort(keys, axis=2)
    shuffled = np.take_along_axis(np.broadcast_to(x, (n_perm, n, k)), order, axis=2)
    tsr = 100.0 * shuffled.sum(1) / n
    return tsr.max(1) - tsr.min(1)


def _spread(x: np.ndarray, n_perm: int, rng: np.random.Generator) -> dict:
    """A (starts x seeds) success matrix's range, Cochran's Q and permutation null."""
    tsr = 100.0 * x.mean(0)
    observed = float(tsr.max() - tsr.min())
    q, p = cochran_q(x)
    perm = permuted_ranges(x, n_perm, rng)
    return dict(successes=" ".join(str(int(v)) for v in x.sum(0)), range_pts=observed,
                within_criterion=observed <= CRITERION,
                discordant_starts=int(((x.sum(1) > 0) & (x.sum(1) < x.shape[1])).sum()),
                cochran_q=q, p_cochran=p, p_perm_range=float((perm >= observed - 1e-9).mean()),
                p_perm_within=float((perm <= CRITERION + 1e-9).mean()),
                perm_range_median=float(np.median(perm)))


def spread_rows(run_dir: Path, n_perm: int) -> pd.DataFrame:
    rows = []
    rng = np.random.default_rng(PERM_SEED)
    rng_dev = np.random.default_rng(PERM_SEED + 1)  # its own stream: the evaluation starts' draws stay
    for task in paper.TASKS:
        for model in paper.MODELS:
            frame = outcomes(run_dir, task, model)
            if frame is None:
                continue
            x = frame.to_numpy().astype(int)
            seeds = list(frame.columns)
            row = dict(task=task, model=model, seeds=" ".join(map(str, seeds)), n_starts=len(x),
                       **_spread(x, n_perm, rng))
            dev = results.dev_outcomes(run_dir, task, model, seeds)
            if dev is not None:
                xd = dev.to_numpy().astype(int)
                d = _spread(xd, n_perm, rng_dev)
                both = 100.0 * (x.sum(0) + xd.sum(0)) / (len(x) + len(xd))
                both_range = float(both.max() - both.min())
                row.update({f"dev_{k}": v for k, v in d.items() if k != "discordant_starts"},
                           dev_n_starts=len(xd),
                           same_order_dev=bool((np.argsort(-xd.sum(0), kind="stable")
                                                == np.argsort(-x.sum(0), kind="stable")).all()),
                           both_tsr=" ".join(f"{v:.0f}" for v in both),
                           both_range_pts=both_range, both_within_criterion=both_range <= CRITERION)
            rows.append(row)
    if not rows:
        raise StageError(f"no seed runs' independent starts under {run_dir} (run with --seeds 3)")
    return pd.DataFrame(rows)


def markdown(df: pd.DataFrame, n_perm: int) -> str:
    head = ["task", "model", "successes per seed (of 50)", "range (points)", f"within {CRITERION:.0f}?",
            "starts where seeds differ", "Cochran's Q (p)", "interchangeable seeds: P(range >= measured)",
            f"P(range <= {CRITERION:.0f})", "median range"]
    rows = [[r.task, paper.MODEL_LABELS[r.model], r.successes.replace(" ", " / "),
             f"{r.range_pts:.0f}", "yes" if r.within_criterion else "no", str(r.discordant_starts),
             "--" if np.isnan(r.cochran_q) else f"{r.cochran_q:.1f} ({r.p_cochran:.3g})",
             f"{r.p_perm_range:.3g}", f"{r.p_perm_within:.2f}", f"{r.perm_range_median:.0f}"]
            for r in df.itertuples()]
    text = tables.markdown(
        "How far the 3 training seeds spread on the 50 evaluation starts, against interchangeable seeds",
        head, rows,
        f"Generated by scripts/seed_spread.py from the rollouts of kind 'starts' of the main run and "
        f"its seed runs (the evaluated EMA weights). Every seed runs the same 50 starts; Cochran's Q "
        f"tests equal success rates with the starts as blocks. Interchangeable seeds: {n_perm} "
        f"permutations of each start's outcomes between the seeds (permutation seed {PERM_SEED}).")
    if "dev_successes" not in df or df["dev_successes"].isna().all():
        return text
    head = ["task", "model", "successes per seed (of 50)", "range (points)", f"within {CRITERION:.0f}?",
            "Cochran's Q (p)", "interchangeable seeds: P(range >= measured)", "seeds in the same order?",
            "both sets, 100 starts: TSR per seed (%)", "range (points)", f"within {CRITERION:.0f}?"]
    rows = [[r.task, paper.MODEL_LABELS[r.model], r.dev_successes.replace(" ", " / "),
             f"{r.dev_range_pts:.0f}", "yes" if r.dev_within_criterion else "no",
             "--" if np.isnan(r.dev_cochran_q) else f"{r.dev_cochran_q:.1f} ({r.dev_p_cochran:.3g})",
             f"{r.dev_p_perm_range:.3g}", "yes" if r.same_order_dev else "no",
             r.both_tsr.replace(" ", " / "), f"{r.both_range_pts:.0f}",
             "yes" if r.both_within_criterion else "no"]
            for r in df.itertuples() if isinstance(r.dev_successes, str)]
    return text + "\n" + tables.markdown(
        "The same weights on the 50 development starts, and on both sets together", head, rows,
        f"The evaluated weights of each seed rolled out on the 50 development starts "
        f"(rollout.DEV_SEED0; scripts/dev_starts.py, one batch per training, each record with its "
        f"weights' digest), drawn independently of the evaluation starts; no choice reads them. "
        f"Same order: the seeds ranked alike on both sets. Both sets: each seed's TSR over its 100 "
        f"starts. Interchangeable seeds: {n_perm} permutations (seed {PERM_SEED + 1}).")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    ap.add_argument("--permutations", type=int, default=20000)
    a = ap.parse_args(argv)
    if a.permutations < 100:
        raise StageError(f"--permutations must be at least 100, got {a.permutations}")
    df = spread_rows(a.run_dir, a.permutations)
    out = a.run_dir / "tables"
    write_csv(out / "seed_spread.csv", df)
    write_text(out / "seed_spread.md", markdown(df, a.permutations))
    print((out / "seed_spread.md").read_text())


if __name__ == "__main__":
    run_stage(main)
