"""scripts/pool.py: the two readings at their thresholds, the plan read from each experiment file,
the per-model summary (interval, half-width, the trainings a +-10 interval needs, which jobs it still
waits for), and each committed table rebuilt from its records."""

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
def pool():
    return load_script(ROOT / "scripts" / "pool.py", "pool")


def test_known_reading_at_its_threshold(pool):
    assert pool.known_reading(10.0) == "known to +-10 points"
    assert pool.known_reading(10.01) == "not yet"


def test_target_reading_reads_the_whole_interval(pool):
    assert pool.target_reading(95.0, 99.0, 95.0) == "reaches 95%"
    assert pool.target_reading(80.0, 94.9, 95.0) == "falls short"
    assert pool.target_reading(90.0, 95.0, 95.0) == "not settled"
    assert pool.target_reading(90.0, 95.0, 90.0) == "reaches 90%"


def test_each_experiment_files_plan(pool, tmp_path):
    task, plan = pool.planned("wiping_pool", tmp_path)  # seeds 10-12: the extension
    assert task == "wiping" and plan == {"cvae_lstm": list(range(6, 13)), "cvae_lstm_proposed": list(range(6, 13)),
                                         "act_proposed": list(range(6, 12))}
    task, plan = pool.planned("wiping_pool_eval", tmp_path)
    assert task == "wiping" and plan["act"] == [3, 4, 5] and plan["cvae_lstm"] == list(range(3, 13))
    assert plan["act_proposed"] == list(range(3, 12))
    assert pool.new_seeds(plan, "cvae_lstm") == list(range(6, 13)) and pool.new_seeds(plan, "act") == []
    task, plan = pool.planned("pick_pool", tmp_path)
    assert task == "pick_and_place" and plan["act"] == list(range(6, 25)) and plan["act_proposed"] == list(range(6, 15))
    assert all(plan[m] == [6, 7, 8, 9] for m in ("cvae_lstm", "cvae_lstm_proposed"))
    assert pool.plan_text(plan) == ("ACT at seeds 6-24; ACT (Proposed) at seeds 6-14; "
                                    "CVAE-LSTM, CVAE-LSTM (Proposed) at seeds 6-9")
    task, plan = pool.planned("pick_pool_eval", tmp_path)  # the same trainings: seeds 3-5 retrained
    assert task == "pick_and_place" and plan["act"] == list(range(3, 25)) and plan["act_proposed"] == list(range(3, 15))
    assert all(plan[m] == list(range(3, 10)) for m in ("cvae_lstm", "cvae_lstm_proposed"))


def _trainings(model, successes, seed0=0):
    return pd.DataFrame(dict(model=model, seed=range(seed0, seed0 + len(successes)), successes=successes, n=50))


def test_summary_pools_each_model_and_marks_what_waits(pool):
    allt = pd.concat([_trainings("act", [49, 49, 48, 50, 49, 49]),
                      _trainings("cvae_lstm", [10, 40, 20, 30, 25, 35, 15])], ignore_index=True)
    plan = {"cvae_lstm": [6, 7, 8, 9], "cvae_lstm_proposed": [6, 7, 8, 9]}
    missing = {"act": 0, "act_proposed": 0, "cvae_lstm": 3, "cvae_lstm_proposed": 4}
    t = pool.summary("wiping", allt, plan, missing).set_index("model")
    assert list(t.index) == ["act", "cvae_lstm"]  # paper.MODELS' order; models without trainings left out
    act, lstm = t.loc["act"], t.loc["cvae_lstm"]
    tsrs = [98, 98, 96, 100, 98, 98]
    lo, hi = metrics.t_interval(tsrs)
    assert act.pooled_tsr == pytest.approx(98.0) and act.half_width == pytest.approx((hi - lo) / 2)
    assert act.known == "known to +-10 points" and act.target == "reaches 95%" and act.complete
    assert lstm.known == "not yet" and lstm.target == "falls short" and not lstm.complete
    assert lstm.trainings_for_half == metrics.trainings_for_halfwidth(lstm.sd_pts, 10.0)
    assert lstm.mean_0_2 == pytest.approx(70 / 3) and lstm.mean_3_5 == pytest.approx(30.0)
    assert lstm.mean_new == pytest.approx(15.0)  # seed 6 only
    md = pool.render("wiping_pool", "wiping", t.reset_index(), plan, missing)
    assert "7 of the 8 jobs" in md and "| CVAE-LSTM | 7 |" in md and "not yet (waits)" in md
    assert "| ACT | 6 | 49 / 49 / 48 / 50 / 49 / 49 | 98.0 [" in md and "reaches 95% |" in md
    # On pick-and-place the target is 90%, and more than ten trainings take t975 beyond its table.
    many = _trainings("act", [40, 45] * 10 + [42] * 5)
    t = pool.summary("pick_and_place", many, {"act": list(range(6, 25))}, dict.fromkeys(missing, 0))
    r = t.iloc[0]
    assert r.half_width == pytest.approx(metrics.t975(24) * r.sd_pts / 5) and r.target == "falls short"


def test_an_evaluation_pool_sets_each_training_beside_its_development_starts(pool):
    allt = _trainings("cvae_lstm", [30, 20, 40, 25])
    dev = _trainings("cvae_lstm", [25, 20, 30])  # seed 3 has no development-start rollout here
    plan = {"cvae_lstm": [3]}
    t = pool.summary("wiping", allt, plan, {m: 0 for m in ("act", "act_proposed", "cvae_lstm", "cvae_lstm_proposed")}, dev)
    r = t.iloc[0]
    assert list(t.columns) == pool.EVAL_COLUMNS and r.dev_successes == "25 20 30"
    assert r.eval_minus_dev == pytest.approx(2 * (5 + 0 + 10) / 3)  # points, over the trainings with both
    md = pool.render("wiping_pool_eval", "wiping", t, plan, {"cvae_lstm": 1})
    assert "(50 evaluation starts each)" in md and "1 of the 1 jobs" in md and "| 25 / 20 / 30 | +10.0 |" in md
    assert "CVAE-LSTM at seed 3," in md


def test_the_committed_seeds_evaluation_starts_are_seed_spreads(pool, tmp_path):
    tables = tmp_path / "tables"
    tables.mkdir()
    pd.DataFrame(dict(task=["wiping", "pick_and_place"], model="act", seeds="0 1 2", n_starts=50,
                      successes=["48 43 46", "1 2 3"])).to_csv(tables / "seed_spread.csv", index=False)
    got = pool.committed_eval(tables, "wiping")
    assert got.to_dict("list") == dict(model=["act"] * 3, seed=[0, 1, 2], successes=[48, 43, 46], n=[50] * 3)
    (tables / "seed_spread.csv").unlink()
    with pytest.raises(pool.StageError, match="seed_spread"):
        pool.committed_eval(tables, "wiping")


def test_a_retrained_job_is_checked_start_by_start_against_its_first_training(pool, tmp_path):
    """pick_b1_retrain's jobs against noise_confirm's of the same name: outcomes and lengths per start."""
    src = ROOT / "results/cpu/pilots/noise_confirm/b1_here/pick_and_place_act_seed3/rollouts/pick_and_place/act/rollouts.csv"
    if not src.exists():
        pytest.skip("no committed noise_confirm b1_here rollouts")
    where = "b1_here/pick_and_place_act_seed3/rollouts/pick_and_place/act"
    first, again = tmp_path / "pilots/noise_confirm" / where, tmp_path / "pilots/pick_b1_retrain" / where
    for d in (first, again):
        d.mkdir(parents=True)
    df = pd.read_csv(src)
    df.to_csv(first / "rollouts.csv", index=False)
    df.to_csv(again / "rollouts.csv", index=False)
    rep = pool.repeats(tmp_path, "pick_b1_retrain", "noise_confirm")
    assert len(rep) == 1 and rep.iloc[0].same_outcomes and rep.iloc[0].same_lengths
    assert "1 of its 1 finished jobs repeat" in pool.repeats_text("pick_pool_eval", rep)
    i = df.index[df["kind"] == "starts"][0]  # one episode ends a step later: same outcomes, not the same lengths
    df.loc[i, "duration_s"] += 0.04
    df.to_csv(again / "rollouts.csv", index=False)
    rep = pool.repeats(tmp_path, "pick_b1_retrain", "noise_confirm")
    assert rep.iloc[0].same_outcomes and not rep.iloc[0].same_lengths
    df.loc[i, "success"] = not bool(df.loc[i, "success"])  # and one outcome flips
    df.to_csv(again / "rollouts.csv", index=False)
    rep = pool.repeats(tmp_path, "pick_b1_retrain", "noise_confirm")
    r = rep.iloc[0]
    assert not r.same_outcomes and r.successes == r.successes_first + (1 if df.loc[i, "success"] else -1)
    assert f"differ: ACT seed 3 ({r.successes_first} -> {r.successes})" in pool.repeats_text("pick_pool_eval", rep)


@pytest.mark.parametrize("experiment", ["wiping_pool", "pick_pool", "wiping_pool_eval", "pick_pool_eval"])
def test_the_committed_table_is_what_its_jobs_make(pool, experiment):
    """Rebuilt from the committed job records (rollouts.csv) and study tables, byte for byte."""
    run = ROOT / "results" / "cpu"
    if not (run / "tables" / f"{experiment}.md").exists():
        pytest.skip(f"no committed {experiment} table")
    rows, md, *_ = pool.build(run, experiment)
    assert md == (run / "tables" / f"{experiment}.md").read_text()
    assert rows.to_csv(index=False) == (run / "tables" / f"{experiment}.csv").read_text()
