"""How many rollout outcomes a change of numerics flipped: every committed rollouts.csv of a run
directory (the main run, its seeds, the tuned rollouts) at two commits of this repository, or at a
commit and in another clone's working tree, compared row by row.

The committed cases:
- numerics_flips: the decoder's evaluation in float32 (commit 95c6c6d) against float64 (0029aaf,
  paper.CHOICES "eval_numerics"), the same weights and starts. Both commits are read with git show,
  so this runs in any full clone and trains or rolls out nothing.
- other_cpu: the committed tables of a49f48f's parent (99aac06, trained and rolled out on an AMD
  EPYC of family 25 model 17, AVX-512) against a fresh clone's `bash reproduce_all.sh
  --from-checkpoints` on an AMD EPYC of family 25 model 1 (no AVX-512; --after-dir, that clone's
  working tree), with --cells: how far every committed table's cells moved.

Outputs: TABLES/<name>.csv  one row per rollouts.csv (scope 'file': task, model, seed folder,
                            rollouts, outcomes flipped, gained, lost, net) and a 'total' row (and
                            its share of flipped outcomes, %)
         TABLES/<name>_cells.csv  with --cells: per table csv under TABLES, its numeric cells,
                            how many differ and by how much at most, and its text cells that differ
Usage:   .venv/bin/python scripts/numerics_flips.py [--before 95c6c6d --after 0029aaf]
         .venv/bin/python scripts/numerics_flips.py --before 99aac06 --after-dir /tmp/regen --name other_cpu --cells
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common.io import StageError, git_show, run_stage, write_csv  # noqa: E402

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


def read_at(commit: str, path: str, **kw) -> pd.DataFrame | None:
    """A csv as `commit` holds it (None where it does not); kw go to pd.read_csv."""
    text = git_show(commit, path)
    return None if text is None else pd.read_csv(io.StringIO(text), **kw)


def read_in(root: Path, path: str, **kw) -> pd.DataFrame | None:
    """A csv in another clone's working tree (None where it has none)."""
    return pd.read_csv(root / path, **kw) if (root / path).exists() else None


def flips(before: str, after: str, run_dir: str, after_dir: Path | None = None) -> pd.DataFrame:
    rows = []
    files = (sorted(str(p.relative_to(after_dir)) for p in (after_dir / run_dir).rglob("rollouts.csv")
                    if "pilots" not in p.relative_to(after_dir).parts) if after_dir else rollout_files(after, run_dir))
    for path in files:
        a = read_at(before, path)
        b = read_in(after_dir, path) if after_dir else read_at(after, path)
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


def cells(before: str, after_dir: Path, tables: str) -> pd.DataFrame:
    """Per table csv of `tables` at `before` and in after_dir: the cells that parse as numbers on both
    sides, how many differ and the largest absolute difference, and the other cells that differ (as
    text; a changed shape counts every cell)."""
    listed = git("ls-tree", "-r", "--name-only", before, tables).stdout.split()
    if not any(f.endswith(".csv") for f in listed):
        raise StageError(f"no table csv under {tables} at {before} (--tables names the committed tables' folder)")
    rows = []
    for path in sorted(f for f in listed if f.endswith(".csv")):
        text = dict(dtype=str, keep_default_na=False)
        a, b = read_at(before, path, **text), read_in(after_dir, path, **text)
        if b is None:
            continue
        if a.shape != b.shape or list(a.columns) != list(b.columns):
            rows.append(dict(table=Path(path).name, numeric=0, numeric_differ=0, max_abs_diff=float("nan"),
                             text_differ=int(max(a.size, b.size)), same_shape=False))
            continue
        x = a.apply(pd.to_numeric, errors="coerce").to_numpy(float)
        y = b.apply(pd.to_numeric, errors="coerce").to_numpy(float)
        numeric = ~np.isnan(x) & ~np.isnan(y)
        moved = numeric & (x != y)
        text_moved = ~numeric & (a.to_numpy() != b.to_numpy())
        with np.errstate(invalid="ignore"):
            gap = np.abs(x - y)[moved]
        rows.append(dict(table=Path(path).name, numeric=int(numeric.sum()), numeric_differ=int(moved.sum()),
                         max_abs_diff=float(np.nanmax(gap)) if gap.size else 0.0,
                         text_differ=int(text_moved.sum()), same_shape=True))
    return pd.DataFrame(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="95c6c6d", help="the commit of the old numerics (float32 decoder)")
    ap.add_argument("--after", default="0029aaf", help="the commit of the new numerics (float64 decoder)")
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--after-dir", type=Path, default=None,
                    help="another clone's root: its working tree's files instead of --after's")
    ap.add_argument("--tables", default="results/cpu/tables")
    ap.add_argument("--name", default="numerics_flips", help="the tables' stem: TABLES/<name>.csv")
    ap.add_argument("--cells", action="store_true", help="also compare every table csv (needs --after-dir)")
    args = ap.parse_args(argv)
    if args.cells and not args.after_dir:
        raise StageError("--cells compares the tables of another clone: pass --after-dir")
    frame = flips(args.before, args.after, args.run_dir, args.after_dir)
    write_csv(Path(args.tables) / f"{args.name}.csv", frame)
    if args.cells:
        table = cells(args.before, args.after_dir, args.tables)
        write_csv(Path(args.tables) / f"{args.name}_cells.csv", table)
        moved = table[(table["numeric_differ"] > 0) | (table["text_differ"] > 0)]
        print(f"{len(moved)} of {len(table)} tables differ; the largest numeric change {table['max_abs_diff'].max():.3g}")
    t = frame[frame["scope"] == "total"].iloc[0]
    print(f"{t['flipped']} of {t['n']} outcomes flipped ({t['pct']}%), {t['gained']} gained, {t['lost']} lost; "
          f"the largest net change of one file: {frame.loc[frame['scope'] == 'file', 'net'].abs().max()}")


if __name__ == "__main__":
    run_stage(main)
