"""scripts/host_twins.py: the exact sign-flip test, the two readings at their thresholds, the
distinct-seed gap (a twin and its committed seed are not a pair of different seeds), and the table
once every pair is in."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.io import StageError, load_script  # noqa: E402


@pytest.fixture(scope="module")
def ht():
    return load_script(ROOT / "scripts" / "host_twins.py", "host_twins")


def test_sign_flip_p_is_exact(ht):
    assert ht.sign_flip_p([1.0] * 12) == pytest.approx(2 / 4096)  # only all + and all - reach it
    assert ht.sign_flip_p([0.0] * 12) == 1.0
    assert ht.sign_flip_p([3.0, -3.0]) == 1.0
    assert ht.sign_flip_p([2.0, 1.0, 1.0]) == pytest.approx(2 / 8)  # 8 patterns: 0.25 at the least
    # [5, 1]: |mean| 3 is reached by (+,+) and (-,-) only; (+,-) gives 2
    assert ht.sign_flip_p([5.0, 1.0]) == pytest.approx(0.5)


def test_host_reading_needs_both_the_side_and_the_level(ht):
    assert ht.host_reading([-2.0] * 12)[0] == "this host lowers the trainings"
    assert ht.host_reading([2.0] * 12)[0] == "this host raises the trainings"
    assert ht.host_reading([-2.0] * 5 + [1.0] * 7)[0] == "no host effect shown"
    assert ht.host_reading([-30.0, -1.0, -1.0])[0] == "no host effect shown"  # 3 pairs cannot reach 0.05


def test_carry_reading_thresholds(ht):
    assert ht.carry_reading(5.0, 10.0) == "a seed number keeps its outcome across hosts"
    assert ht.carry_reading(7.5, 10.0) == "a seed number does not keep its outcome across hosts"
    assert ht.carry_reading(6.0, 10.0) == "not settled"


def test_distinct_seed_gap_leaves_out_pairs_of_one_seed_number(ht):
    t = pd.DataFrame(dict(model=["a", "a", "a", "b", "b"], seed=[0, 0, 1, 0, 3],
                          successes=[10, 40, 20, 5, 9]))
    # model a: (0:10, 1:20) -> 10, (0:40, 1:20) -> 20; the two seed-0 trainings are not a pair; b: 4
    assert ht.distinct_seed_gap(t) == pytest.approx((10 + 20 + 4) / 3)


def test_pairs_refuse_different_numbers_of_starts(ht):
    committed = pd.DataFrame(dict(task="wiping", model=["act"], seed=[0], successes=[40], n=[50]))
    twins = pd.DataFrame(dict(model=["act"], seed=[0], successes=[30], n=[49]))
    with pytest.raises(StageError, match="different numbers of starts"):
        ht.pairs(committed, twins)
    out = ht.pairs(committed, twins.assign(n=50))
    assert out[["model", "seed", "committed", "twin", "d"]].values.tolist() == [["act", 0, 40, 30, -10]]


def test_the_table_reads_out_once_every_pair_is_in(ht):
    models = ("act", "act_proposed", "cvae_lstm", "cvae_lstm_proposed")
    committed = pd.DataFrame([dict(task="wiping", model=m, seed=s, successes=40, n=50) for m in models for s in range(3)])
    twins = committed.assign(successes=30)  # every twin 10 lower: 12 of 12 pairs on one side
    fresh = committed.assign(seed=committed["seed"] + 3, successes=31)
    wiping = ht.pairs(committed, twins)
    md = ht.render(wiping, fresh, committed, twins, pd.DataFrame(columns=ht.COLUMNS), expected=12)
    assert "12 of the 12 pairs" in md
    assert "**Host effect: this host lowers the trainings.** Mean d -10.00" in md
    assert "p = 0.000" in md
    # distinct seeds: committed/twin 40 or 30 against fresh 31 or each other -> a gap of 150/33 = 4.5, |d| 10
    assert "a seed number does not keep its outcome across hosts" in md
    assert "nearer its fresh seeds 3-5 here" in md
    half = ht.render(wiping.iloc[:5], fresh, committed, twins, pd.DataFrame(columns=ht.COLUMNS), expected=12)
    assert "The reading waits for every pair." in half and "Host effect" not in half


@pytest.mark.skipif(not (ROOT / "results" / "cpu" / "tables" / "host_twins.md").exists(),
                    reason="no committed host_twins table")
def test_the_committed_table_is_what_its_jobs_make(ht):
    """Rebuilt from the committed job records (rollouts.csv) and study tables, byte for byte."""
    run = ROOT / "results" / "cpu"
    rows, md = ht.build(run)
    assert md == (run / "tables" / "host_twins.md").read_text()
    assert rows.to_csv(index=False) == (run / "tables" / "host_twins.csv").read_text()
