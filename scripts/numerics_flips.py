"""How many rollout outcomes one change of the evaluation's numerics flipped: every committed
rollouts.csv of a run directory (the main run, its seeds, the tuned rollouts) at two commits of
this repository, compared row by row.

The committed case: the decoder's evaluation in float32 (commit 95c6c6d) against float64 (0029aaf,
paper.CHOICES "eval_numerics"), the same weights and starts. Both commits are read with git show,
so this runs in any full clone and trains or rolls out nothing.

Outputs: TABLES/numerics_flips.csv  one row per rollouts.csv (scope 'file': task, model, seed
                                    folder, rollouts, outcomes flipped, gained, lost, net) and a
                                    'total' row (and its share of flipped outcomes, %)
Usage:   .venv/bin/python scripts/numerics_flips.py [--before 95c6c6d --after 0029aaf]
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common.io import StageError, run_stage, write_csv  # noqa: E402

# The columns that name a rollout: two commits' rows must agree on them, in order.
KEYS = ["task", "model", "kind", "trial", "axis", "z1", "z2", "z3", "weighting", "seed", "init_set"]
COLUMNS = ["scope", "file", "task", "model", "folder", "n", "flipped", "gained", "lost", "net", "pct"]


def git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


def rollout_files(commit: str, run_dir: str) -> list[str]:
    out = git("ls-tree", "-r", "--name-only", commit, run_dir)
    if out.returncode:
        raise StageError(f"commit {commit} is not in this clone's history: {out.stderr.strip()}")
    return sorted(f for f in out.stdout.split() if f.endswith("/rollouts.csv") and "/pilots/" not in f)


def read_at(commit: str, path: str) -> pd.DataFrame | None:
    out = git("show", f"{commit}:{path}")
    return None if out.returncode else pd.read_csv(io.StringIO(out.stdout))


def flips(before: str, after: str, run_dir: str) -> pd.DataFrame:
    rows = []
    for path in rollout_files(after, run_dir):
        a, b = read_at(before, path), read_at(after, path)
        if a is None:
            continue
        if not a[KEYS].astype(str).equals(b[KEYS].astype(str)):
            raise StageError(f"{path}: the two commits' rollouts are not the same rollouts in the same order")
        ok_a, ok_b = a["success"].astype(bool), b["success"].astype(bool)
        parts = Path(path).parts
        rows.append(dict(scope="file", file=path, task=parts[-3], model=parts[-2],
                         folder=parts[-5] if parts[-5] != Path(run_dir).name else "main",
                         n=len(a), flipped=int((ok_a != ok_b).sum()), gained=int((~ok_a & ok_b).sum()),
                         lost=int((ok_a & ~ok_b).sum()), net=int(ok_b.sum() - ok_a.sum())))
    if not rows:
        raise StageError(f"no rollouts.csv under {run_dir} at both {before} and {after}")
    frame = pd.DataFrame(rows)
    total = dict(scope="total", file="", task="", model="", folder="",
                 **{c: int(frame[c].sum()) for c in ("n", "flipped", "gained", "lost", "net")})
    total["pct"] = round(100.0 * total["flipped"] / total["n"], 2)
    return pd.concat([frame, pd.DataFrame([total])], ignore_index=True)[COLUMNS]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="95c6c6d", help="the commit of the old numerics (float32 decoder)")
    ap.add_argument("--after", default="0029aaf", help="the commit of the new numerics (float64 decoder)")
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--tables", default="results/cpu/tables")
    args = ap.parse_args(argv)
    frame = flips(args.before, args.after, args.run_dir)
    write_csv(Path(args.tables) / "numerics_flips.csv", frame)
    t = frame[frame["scope"] == "total"].iloc[0]
    print(f"{t['flipped']} of {t['n']} outcomes flipped ({t['pct']}%), {t['gained']} gained, {t['lost']} lost; "
          f"the largest net change of one file: {frame.loc[frame['scope'] == 'file', 'net'].abs().max()}")


if __name__ == "__main__":
    run_stage(main)
