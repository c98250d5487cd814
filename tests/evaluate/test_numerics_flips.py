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


def test_a_clone_compared_with_its_own_commit_moves_nothing():
    """The --after-dir path on this clone's own working tree against HEAD: in a clean clone every
    rollout and every table cell is the same, so nothing flips and nothing moves."""
    mod = load_script(ROOT / "scripts" / "numerics_flips.py", "numerics_flips")
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "results/cpu"],
                           capture_output=True, text=True).stdout
    if dirty.strip():
        pytest.skip("results/cpu differs from HEAD in this checkout")
    total = mod.flips("HEAD", "", "results/cpu", ROOT).iloc[-1]
    assert total["scope"] == "total" and total["n"] > 1000 and total["flipped"] == 0
    table = mod.cells("HEAD", ROOT, "results/cpu/tables")
    assert len(table) > 20 and table["same_shape"].all()
    assert (table["numeric_differ"] == 0).all() and (table["text_differ"] == 0).all()
    assert table["numeric"].sum() > 10000
