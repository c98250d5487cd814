"""scripts/success_readings.py: pick-and-place success under the committed reading (inside an
area) and under the paper's listed failures alone counts the right rollouts, finds every training
the files hold, judges the two criteria per model, and equals the committed table."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.io import StageError, load_script  # noqa: E402

PLACE = "block not placed in an area"


def _load():
    return load_script(ROOT / "scripts" / "success_readings.py", "success_readings")


def _rollouts(folder: Path, reasons_starts, reasons_grid=()) -> None:
    """A minimal rollouts.csv: '' is a success, anything else that failure."""
    rows = []
    for kind, reasons in (("starts", reasons_starts), ("grid", reasons_grid)):
        for i, r in enumerate(reasons):
            rows.append(dict(kind=kind, z1=0.0, z2=0.0, z3=0.0, weighting="invlog", success=r == "",
                             failure_reason=r, feature_temporal=np.nan, feature_spatial=np.nan,
                             init_set=i % 8, zero_offset=False))
    rows.append(dict(kind="grid", z1=0.0, z2=0.0, z3=0.0, weighting="invlog", success=False,
                     failure_reason=PLACE, feature_temporal=np.nan, feature_spatial=np.nan, init_set=0,
                     zero_offset=True))  # the zero-offset repeat: not a grid row of the table
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(folder / "rollouts.csv", index=False)


def test_counts_add_only_the_rollouts_whose_one_fault_was_the_place():
    sr = _load()
    df = pd.DataFrame(dict(success=[True, False, False, False, False],
                           failure_reason=[np.nan, PLACE, "block missed", "gripper opened mid-air", PLACE]))
    c = sr.counts(df)
    assert (c["n"], c["successes"], c["not_placed"], c["successes_listed"]) == (5, 1, 2, 3)
    assert c["tsr"] == pytest.approx(20.0) and c["tsr_listed"] == pytest.approx(60.0)


def test_rows_cover_every_seed_kind_and_the_protocol_jobs(tmp_path):
    sr = _load()
    run = tmp_path / "run"
    _rollouts(run / "rollouts" / "pick_and_place" / "act", ["", PLACE, "block missed", ""], [PLACE, ""])
    _rollouts(run / "seeds" / "seed1" / "rollouts" / "pick_and_place" / "act", [PLACE, PLACE, "", ""])
    _rollouts(run / "rollouts" / "wiping" / "act", ["eraser dropped"])  # another task: not read
    for s, reasons in ((0, ["", PLACE]), (1, ["", ""])):
        _rollouts(run / sr.PROTOCOL["act"] / f"pick_and_place_act_seed{s}" / "rollouts" / "pick_and_place" / "act", reasons)
    _rollouts(run / sr.PROTOCOL["act_proposed"] / "pick_and_place_act_proposed_seed2" / "rollouts" / "pick_and_place"
              / "act_proposed", [PLACE])
    demos = run / sr.DEMOS
    for s in (10, 2):  # seed 10 after seed 2: the seeds' order, not the names'
        _rollouts(demos / "person_hidden256" / f"pick_and_place_cvae_lstm_seed{s}" / "rollouts" / "pick_and_place"
                  / "cvae_lstm", [PLACE, "", "block missed"])
    _rollouts(demos / "person_hidden256" / "pick_and_place_act_seed0" / "rollouts" / "pick_and_place" / "act",
              [""])  # a model the case does not declare: not read
    _rollouts(demos / "person_no_noise" / "pick_and_place_act_seed0" / "rollouts" / "pick_and_place" / "act",
              [""])  # a case that is not a size: not read
    df = sr.training_rows(run)
    got = {(r.source, r.model, r.seed): (r.n, r.successes, r.successes_listed) for r in df.itertuples()}
    assert got == {("starts", "act", 0): (4, 2, 3), ("grid", "act", 0): (2, 1, 2),
                   ("starts", "act", 1): (4, 2, 4), ("protocol", "act", 0): (2, 1, 2),
                   ("protocol", "act", 1): (2, 2, 2), ("protocol", "act_proposed", 2): (1, 0, 1),
                   ("demos_hidden256", "cvae_lstm", 2): (3, 1, 2), ("demos_hidden256", "cvae_lstm", 10): (3, 1, 2)}
    assert list(df["source"]) == ["starts", "starts", "grid"] + ["protocol"] * 3 + ["demos_hidden256"] * 2
    assert list(df["seed"])[-2:] == [2, 10]
    with pytest.raises(StageError, match="no pick-and-place rollouts"):
        sr.training_rows(tmp_path / "empty")


def test_criteria_judge_range_and_level_under_each_reading():
    sr = _load()
    rows = [dict(source="starts", model="act", seed=s, n=50, successes=k, not_placed=p, successes_listed=k + p,
                 tsr=2.0 * k, tsr_listed=2.0 * (k + p))
            for s, (k, p) in enumerate([(44, 3), (39, 9), (31, 7)])]
    rows.append(dict(source="starts", model="cvae_lstm", seed=0, n=50, successes=10, not_placed=0,
                     successes_listed=10, tsr=20.0, tsr_listed=20.0))  # one training: no range
    c = sr.criteria(pd.DataFrame(rows))
    assert list(c["model"]) == ["act"]
    r = c.iloc[0]
    assert r["range"] == pytest.approx(26.0) and not r["within"] and not r["all_high"]
    assert r["range_listed"] == pytest.approx(20.0) and r["within_listed"]  # at the criterion: within
    assert not r["all_high_listed"]
    assert r["pooled_listed"] == pytest.approx(100.0 * 133 / 150)
    assert r["share3"] == 0.0 and r["share3_listed"] == 1.0  # of three trainings: their range
    six = pd.DataFrame([dict(source="protocol", model="act", seed=s, n=50, successes=k, not_placed=0,
                             successes_listed=k, tsr=2.0 * k, tsr_listed=2.0 * k)
                        for s, k in enumerate([36, 38, 45, 35, 27, 36])])
    assert sr.criteria(six).iloc[0]["share3"] == pytest.approx(0.65)  # tables/levers.md's protocol row
    one = sr.criteria(pd.DataFrame(rows[-1:]))  # a run of one seed (--seeds 1, smoke): no criteria, a table
    assert one.empty and "share3_listed" in one.columns
    assert "| --" in sr.markdown(pd.DataFrame(rows[-1:]), one)


def test_committed_table_is_what_the_script_makes_of_the_committed_rollouts(tmp_path):
    """results/cpu/tables/success_readings.{csv,md} from the committed rollouts.csv files."""
    sr = _load()
    run = ROOT / "results" / "cpu"
    df = sr.training_rows(run)
    out = tmp_path / "success_readings.csv"
    df.to_csv(out, index=False)
    assert out.read_text() == (run / "tables" / "success_readings.csv").read_text()
    assert sr.markdown(df, sr.criteria(df)) == (run / "tables" / "success_readings.md").read_text()
