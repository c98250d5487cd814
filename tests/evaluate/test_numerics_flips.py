"""scripts/numerics_flips.py: the committed count of outcomes the float64 decoder flipped equals a
fresh comparison of the two commits' rollouts.csv files (a clone without them skips)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from common.io import load_script

ROOT = Path(__file__).resolve().parents[2]


def test_the_committed_flips_equal_a_fresh_comparison_of_the_two_commits():
    mod = load_script(ROOT / "scripts" / "numerics_flips.py", "numerics_flips")
    for commit in ("95c6c6d", "0029aaf"):
        if subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", commit], capture_output=True).returncode:
            pytest.skip(f"commit {commit} is not in this clone")
    fresh = mod.flips("95c6c6d", "0029aaf", "results/cpu")
    assert fresh.to_csv(index=False) == (ROOT / "results/cpu/tables/numerics_flips.csv").read_text()
    files, total = fresh[fresh["scope"] == "file"], fresh[fresh["scope"] == "total"].iloc[0]
    assert total["flipped"] == files["flipped"].sum() == total["gained"] + total["lost"]
    assert (files["flipped"] <= files["n"]).all() and (files["net"] == files["gained"] - files["lost"]).all()
