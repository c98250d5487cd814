"""scripts/wiping_pool.py: the two readings at their thresholds, the per-model summary (interval,
half-width, the trainings a +-10 interval needs, which jobs it still waits for), and the committed
table rebuilt from its records."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.evaluate import metrics  # noqa: E402
from common.io import load_script  # noqa: E402


@pytest.fixture(scope="module")
def wp():
    return load_script(ROOT / "scripts" / "wiping_pool.py", "wiping_pool")


def test_known_reading_at_its_threshold(wp):
    assert wp.known_reading(10.0) == "known to +-10 points"
    assert wp.known_reading(10.01) == "not yet"


def test_target_reading_reads_the_whole_interval(wp):
    assert wp.target_reading(95.0, 99.0) == "reaches 95%"
    assert wp.target_reading(80.0, 94.9) == "falls short"
    assert wp.target_reading(90.0, 95.0) == "not settled"


def _trainings(model, successes, seed0=0):
    return pd.DataFrame(dict(model=model, seed=range(seed0, seed0 + len(successes)), successes=successes, n=50))


def test_summary_pools_each_model_and_marks_what_waits(wp):
    allt = pd.concat([_trainings("act", [49, 49, 48, 50, 49, 49]),
                      _trainings("cvae_lstm", [10, 40, 20, 30, 25, 35, 15])], ignore_index=True)
    missing = {"act": 0, "act_proposed": 0, "cvae_lstm": 3, "cvae_lstm_proposed": 4}
    t = wp.summary(allt, missing).set_index("model")
    assert list(t.index) == ["act", "cvae_lstm"]  # paper.MODELS' order; models without trainings left out
    act, lstm = t.loc["act"], t.loc["cvae_lstm"]
    tsrs = [98, 98, 96, 100, 98, 98]
    lo, hi = metrics.t_interval(tsrs)
    assert act.pooled_tsr == pytest.approx(98.0) and act.half_width == pytest.approx((hi - lo) / 2)
    assert act.known == "known to +-10 points" and act.target == "reaches 95%" and act.complete
    assert lstm.known == "not yet" and lstm.target == "falls short" and not lstm.complete
    assert lstm.trainings_for_half == metrics.trainings_for_halfwidth(lstm.sd_pts, 10.0)
    assert lstm.mean_0_2 == pytest.approx(70 / 3) and lstm.mean_3_5 == pytest.approx(30.0)
    assert lstm.mean_6_9 == pytest.approx(15.0)  # seed 6 only
    md = wp.render(t.reset_index(), missing)
    assert "7 of the 8 jobs" in md and "| CVAE-LSTM | 7 |" in md and "not yet (waits)" in md
    assert "| ACT | 6 | 49 / 49 / 48 / 50 / 49 / 49 | 98.0 [" in md and "reaches 95% |" in md


@pytest.mark.skipif(not (ROOT / "results" / "cpu" / "tables" / "wiping_pool.md").exists(),
                    reason="no committed wiping_pool table")
def test_the_committed_table_is_what_its_jobs_make(wp):
    """Rebuilt from the committed job records (rollouts.csv) and study tables, byte for byte."""
    run = ROOT / "results" / "cpu"
    rows, md, _ = wp.build(run)
    assert md == (run / "tables" / "wiping_pool.md").read_text()
    assert rows.to_csv(index=False) == (run / "tables" / "wiping_pool.csv").read_text()
