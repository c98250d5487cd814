"""Does the host move a training's outcome? The machine twins of experiments/host_twins.toml.

The committed wiping seeds 0-2 of every model were collected and trained on another host; the
twins are the same seeds, code and setting retrained here. This reads, for each (model, seed), the
committed weights' successes on the 50 development starts (tables/seed_spread.csv, from
results/cpu/dev_starts) beside its twin's, and the same setting's fresh seeds 3-5 here
(tables/noise_confirm.csv, case b1_here), and applies the reading that experiments/host_twins.toml
fixed before its jobs ran:

- host effect: the mean paired difference d = twin - committed over the 12 (model, seed) pairs and
  its exact two-sided sign-flip p (every one of the 2^12 sign patterns); "lowers" / "raises" when
  p < 0.05 on that side, otherwise "no host effect shown";
- the seed carries over: the mean |d| against the mean |difference| between two trainings of the
  same model at different seeds (committed, twins and fresh seeds alike); "keeps its outcome" at
  most half of it, "does not" at least three quarters, otherwise "not settled".

Pick-and-place twins of ACT and CVAE-LSTM already exist (the EMA arm of tables/weights_arms_f64.csv,
retrained here, against the committed weights of the same seeds, both in float64); they are listed
below the reading, outside it.

Usage:   .venv/bin/python scripts/host_twins.py [--run-dir results/cpu]
Writes:  TABLES/host_twins.{md,csv}
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.io import StageError, load_script, run_stage, write_csv, write_text  # noqa: E402

EXPERIMENT = "host_twins"
TASK = "wiping"
SEEDS = (0, 1, 2)
ALPHA = 0.05  # the sign-flip test's level (experiments/host_twins.toml)
KEEPS, LOSES = 0.5, 0.75  # mean |d| against the distinct-seed mean |difference|
COLUMNS = ["task", "model", "seed", "committed", "twin", "d", "n", "source"]


def sign_flip_p(d) -> float:
    """Exact two-sided p of the mean of paired differences under random signs (all 2^n patterns)."""
    d = np.asarray(d, dtype=float)
    if d.size == 0:
        return float("nan")
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=d.size)))
    means = np.abs(signs @ d) / d.size
    return float(np.mean(means >= abs(d.mean()) - 1e-12))


def distinct_seed_gap(trainings: pd.DataFrame) -> float:
    """Mean |successes difference| over every pair of trainings of one model at different seeds
    (columns model, seed, successes; a twin and its committed seed share a number and are left out)."""
    gaps = [abs(a.successes - b.successes)
            for _, g in trainings.groupby("model")
            for a, b in itertools.combinations(g.itertuples(), 2) if a.seed != b.seed]
    return float(np.mean(gaps)) if gaps else float("nan")


def host_reading(d, alpha: float = ALPHA) -> tuple[str, float]:
    p = sign_flip_p(d)
    if np.mean(d) < 0 and p < alpha:
        return "this host lowers the trainings", p
    if np.mean(d) > 0 and p < alpha:
        return "this host raises the trainings", p
    return "no host effect shown", p


def carry_reading(mean_abs_d: float, gap: float) -> str:
    if mean_abs_d <= KEEPS * gap:
        return "a seed number keeps its outcome across hosts"
    if mean_abs_d >= LOSES * gap:
        return "a seed number does not keep its outcome across hosts"
    return "not settled"


def committed_dev(tables: Path) -> pd.DataFrame:
    """The committed seeds' development-start successes, both tasks (seed_spread.csv's dev columns)."""
    levers = load_script(ROOT / "scripts" / "levers.py", "levers")
    spread = tables / "seed_spread.csv"
    if not spread.is_file():
        raise StageError(f"missing {spread} (run scripts/seed_spread.py first)")
    return levers.committed_dev(pd.read_csv(spread))


def fresh_here(tables: Path, task: str) -> pd.DataFrame:
    """noise_confirm's b1_here: the committed setting at fresh seeds 3-5, trained here."""
    path = tables / "noise_confirm.csv"
    if not path.is_file():
        return pd.DataFrame(columns=["model", "seed", "successes", "n"])
    df = pd.read_csv(path)
    return df[(df["case"] == "b1_here") & (df["task"] == task)][["model", "seed", "successes", "n"]]


def twin_rows(run_dir: Path) -> pd.DataFrame:
    """One row per finished twin job (demos_seeds.job_successes on this experiment)."""
    demos_seeds = load_script(ROOT / "scripts" / "demos_seeds.py", "demos_seeds")
    return demos_seeds.job_successes(run_dir / "pilots" / EXPERIMENT, EXPERIMENT)


def pick_twins(tables: Path, committed: pd.DataFrame) -> pd.DataFrame:
    """The pick-and-place twins that exist, outside the reading: weights_arms_f64's EMA arm at the
    budget's end (retrained here) against the committed weights of the same seeds (which the pipeline
    adopted from the weights pilots), both evaluated in float64 on the development starts."""
    path = tables / "weights_arms_f64.csv"
    if not path.is_file():
        return pd.DataFrame(columns=COLUMNS)
    here = pd.read_csv(path)
    here = here[(here["arm"] == "ema") & (here["step"] == here["budget"])]
    return pairs(committed[committed["task"] == "pick_and_place"], here, "pick_and_place",
                 "weights_arms_f64.csv (EMA) vs seed_spread.csv")


def pairs(committed: pd.DataFrame, twins: pd.DataFrame, task: str = TASK,
          source: str = "host_twins jobs vs seed_spread.csv") -> pd.DataFrame:
    """One row per (model, seed) with both: the committed weights' successes, the twin's, d."""
    m = committed.merge(twins[["model", "seed", "successes", "n"]], on=["model", "seed"],
                        suffixes=("_committed", "_twin"))
    if (m["n_committed"] != m["n_twin"]).any():
        raise StageError("a twin and its committed seed were rolled out on different numbers of starts")
    out = pd.DataFrame(dict(task=task, model=m["model"], seed=m["seed"].astype(int), committed=m["successes_committed"],
                            twin=m["successes_twin"], d=m["successes_twin"] - m["successes_committed"],
                            n=m["n_twin"], source=source))
    order = {k: i for i, k in enumerate(paper.MODELS)}
    return out.sort_values(["model", "seed"], key=lambda c: c.map(order) if c.name == "model" else c)


def render(wiping: pd.DataFrame, fresh: pd.DataFrame, committed: pd.DataFrame, twins: pd.DataFrame,
           pick: pd.DataFrame, expected: int) -> str:
    lab = paper.MODEL_LABELS
    lines = ["**Machine twins: the committed wiping seeds 0-2 retrained on this host, on the 50 development "
             "starts (successes of 50)**", "",
             f"{len(wiping)} of the {expected} pairs of experiments/host_twins.toml have finished.", "",
             "| model | committed seeds 0 / 1 / 2 (other host) | twins 0 / 1 / 2 (here) | d = twin - committed "
             "| fresh seeds 3 / 4 / 5 (here) |", "|---|---|---|---|---|"]

    def counts(df, model):
        g = df[df["model"] == model].sort_values("seed")
        return " / ".join(str(int(v)) for v in g["successes"]) or "--"
    for model in paper.MODELS:
        g = wiping[wiping["model"] == model]
        lines.append(f"| {lab[model]} | {counts(committed, model)} | {counts(twins, model)} | "
                     f"{' / '.join(f'{int(v):+d}' for v in g['d']) or '--'} | {counts(fresh, model)} |")
    lines.append("")
    if len(wiping) == expected:
        d = wiping["d"].to_numpy(float)
        verdict, p = host_reading(d)
        allt = pd.concat([committed.assign(src="c"), twins.assign(src="t"), fresh.assign(src="f")])
        gap, mad = distinct_seed_gap(allt[["model", "seed", "successes"]]), float(np.abs(d).mean())
        lstm = wiping[wiping["model"] == "cvae_lstm"]["d"].to_numpy(float)
        lstm_twin = float(twins[twins["model"] == "cvae_lstm"]["successes"].mean())
        lstm_fresh = float(fresh[fresh["model"] == "cvae_lstm"]["successes"].mean())
        lstm_comm = float(committed[committed["model"] == "cvae_lstm"]["successes"].mean())
        nearer = "its fresh seeds 3-5 here" if abs(lstm_twin - lstm_fresh) < abs(lstm_twin - lstm_comm) \
            else "its committed seeds 0-2" if abs(lstm_twin - lstm_comm) < abs(lstm_twin - lstm_fresh) else "neither"
        lines += [f"- **Host effect: {verdict}.** Mean d {d.mean():+.2f} successes over the {len(d)} pairs "
                  f"({(d < 0).sum()} lower, {(d > 0).sum()} higher, {(d == 0).sum()} equal); exact two-sided "
                  f"sign-flip p = {p:.3f} (the reading: below {ALPHA} on one side).",
                  f"- **The seed across hosts: {carry_reading(mad, gap)}.** Mean |d| {mad:.2f} successes against "
                  f"{gap:.2f} between two trainings of a model at different seeds (keeps: at most {KEEPS:g} of it; "
                  f"does not: at least {LOSES:g}).",
                  f"- Beside it, not read: CVAE-LSTM's 3 pairs, mean d {lstm.mean():+.2f}, sign-flip p = "
                  f"{sign_flip_p(lstm):.3f} (8 patterns: 0.25 at the least); its twins' mean {lstm_twin:.1f} lies "
                  f"nearer {nearer} ({lstm_fresh:.1f} here at seeds 3-5, {lstm_comm:.1f} committed)."]
    else:
        lines.append("- The reading waits for every pair.")
    if len(pick):
        lines += ["", "Pick-and-place twins measured earlier (the EMA weights of experiments/weights_arms_f64.toml, "
                  "retrained here, against the committed weights of the same seeds, both in float64; outside the "
                  "reading):", "",
                  "| model | seed | committed | twin | d |", "|---|---|---|---|---|"]
        lines += [f"| {lab[r.model]} | {r.seed} | {r.committed} | {r.twin} | {int(r.d):+d} |" for r in pick.itertuples()]
    lines += ["", "Generated by scripts/host_twins.py from the jobs of experiments/host_twins.toml, "
              "tables/seed_spread.csv (the committed weights on the development starts) and "
              "tables/noise_confirm.csv (case b1_here)."]
    return "\n".join(lines) + "\n"


def build(run_dir: Path) -> tuple[pd.DataFrame, str]:
    """host_twins.csv's rows and host_twins.md's text from a run dir's tables and twin jobs."""
    tables = run_dir / "tables"
    committed_all, fresh, twins = committed_dev(tables), fresh_here(tables, TASK), twin_rows(run_dir)
    committed, twins = committed_all[committed_all["task"] == TASK], twins[twins["task"] == TASK]
    wiping, pick = pairs(committed, twins), pick_twins(tables, committed_all)
    expected = len(paper.MODELS) * len(SEEDS)
    return (pd.concat([wiping, pick], ignore_index=True)[COLUMNS],
            render(wiping, fresh, committed, twins, pick, expected))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run-dir", type=Path, default=Path("results/cpu"))
    args = ap.parse_args(argv)
    rows, md = build(args.run_dir)
    tables = args.run_dir / "tables"
    write_csv(tables / "host_twins.csv", rows)
    write_text(tables / "host_twins.md", md)
    print(md)


if __name__ == "__main__":
    run_stage(main)
