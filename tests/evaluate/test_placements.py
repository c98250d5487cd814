"""scripts/placements.py: where the block ended, against the three placement areas, on synthetic
places and a synthetic tree of job records (traces and demos)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.io import StageError, load_script  # noqa: E402
from common.sim import robot  # noqa: E402


def _script():
    return load_script(ROOT / "scripts" / "placements.py", "placements")


def _on_arc(deg: float, radius: float = robot.PLACE_RADIUS) -> np.ndarray:
    return np.array([radius * np.cos(np.radians(deg)), radius * np.sin(np.radians(deg)), 0.0])


def test_a_place_is_an_area_between_areas_beyond_them_or_off_their_arc():
    w = _script().where
    for level in (0.0, 0.5, 1.0):
        p = w(robot.place_xy(level))
        assert p["inside"] and p["place"] == f"area {level:g}" and p["cheb_mm"] == pytest.approx(0.0, abs=1e-9)
        assert p["radius_mm"] == pytest.approx(1000 * robot.PLACE_RADIUS)
    assert w(robot.place_xy(0.0))["azimuth_deg"] == pytest.approx(np.degrees(robot.PLACE_ANGLE))
    corner = np.asarray(robot.place_xy(0.5)) + 0.99 * robot.PLACE_AREA_HALF
    assert w(corner)["inside"]  # the area is a square: its corner is inside
    p = w(_on_arc(10.0))  # between the middle area and area 0 (20.6 deg)
    assert not p["inside"] and p["place"] == "between areas" and p["nearest_level"] in (0.0, 0.5)
    assert p["cheb_mm"] > 1000 * robot.PLACE_AREA_HALF
    assert w(_on_arc(-10.0))["place"] == "between areas"
    assert w(_on_arc(35.0))["place"] == "beyond the areas" and w(_on_arc(-35.0))["place"] == "beyond the areas"
    assert w(robot.PICK_XY)["place"] == "off the areas' arc"  # a block never carried: at the pick place
    assert w(_on_arc(10.0, robot.PLACE_RADIUS + 2 * robot.PLACE_AREA_HALF))["place"] == "off the areas' arc"


def _job(run_dir: Path, seed: int, places: list, demos: list | None = None) -> Path:
    job = run_dir / "paper" / f"pick_and_place_act_seed{seed}"
    d = job / "rollouts" / "pick_and_place" / "act"
    (d / "traces").mkdir(parents=True)
    rows = []
    for i, (xy, ok, reason) in enumerate(places):
        obj = np.zeros((5, 3))
        obj[-1] = xy
        np.savez(d / "traces" / f"start_{i}.npz", object_pos=obj)
        rows.append(dict(kind="starts", z1=0.0, z2=0.0, z3=0.0, weighting="invlog", seed=71000 + i, success=ok,
                         failure_reason=reason, feature_temporal=1.0, feature_spatial=1.0,
                         trace=f"traces/start_{i}.npz"))
    pd.DataFrame(rows).to_csv(d / "rollouts.csv", index=False)
    demo_dir = job / "data" / "pick_and_place" / "demos"
    demo_dir.mkdir(parents=True)
    for i, xy in enumerate(demos or []):
        obj = np.zeros((5, 3))
        obj[-1] = xy
        np.savez(demo_dir / f"episode_{i:04d}.npz", object_pos=obj, success=True)
    return d


def test_jobs_rows_summary_and_a_missing_trace(tmp_path):
    mod = _script()
    demos = [np.r_[robot.place_xy(lv), 0.0] for lv in (0.0, 0.5, 1.0)]
    _job(tmp_path, 0, [(np.r_[robot.place_xy(0.5), 0.0], True, ""),
                       (_on_arc(10.0), False, "block not placed in an area"),
                       (np.r_[robot.PICK_XY, 0.0], False, "block missed")], demos)
    d1 = _job(tmp_path, 1, [(_on_arc(-11.0), False, "block not placed in an area"),
                            (np.r_[robot.place_xy(0.0), 0.0], True, "")], demos)
    df = pd.DataFrame(mod.job_rows("paper_protocol", tmp_path), columns=mod.COLUMNS)
    assert len(df) == 5 + 3  # the demos once per case, not once per job
    summ = mod.summary(df)
    roll = summ[summ["source"] == "rollout"].iloc[0]
    assert (roll["n"], roll["n_area_0"], roll["n_area_half"], roll["n_area_1"]) == (5, 1, 1, 0)
    assert (roll["n_between"], roll["n_beyond"], roll["n_off_arc"], roll["n_not_placed"]) == (2, 0, 1, 2)
    assert roll["between_abs_az_min"] == pytest.approx(10.0) and roll["between_abs_az_max"] == pytest.approx(11.0)
    demo = summ[summ["source"] == "demo"].iloc[0]
    assert (demo["n"], demo["n_area_0"], demo["n_area_half"], demo["n_area_1"], demo["n_between"]) == (3, 1, 1, 1, 0)
    text = mod.markdown(summ)
    assert "| paper_protocol | paper | ACT | rollout | 0 1 | 5 | 1 | 1 | 0 | 2 | 0 | 1 | 2 | 10.0-11.0 |" in text
    tr = mod.per_training(df).set_index("seed")
    assert list(tr.index) == [0, 1] and tr.loc[0, "successes"] == 1 and tr.loc[0, "on_arc"] == 2  # the miss is off
    assert tr.loc[0, "n_between"] == 1 and tr.loc[0, "az_median"] == pytest.approx(5.0)  # 0 and 10 deg
    assert tr.loc[1, "az_median"] == pytest.approx((-11.0 + 20.6) / 2, abs=0.1)
    assert "| paper_protocol | paper | ACT | 0 | 1/3 | 2 | 1 | +5.0 [+2.5, +7.5] |" in mod.markdown(summ, mod.per_training(df))
    (d1 / "traces" / "start_0.npz").unlink()
    with pytest.raises(StageError, match="trace is missing"):
        mod.job_rows("paper_protocol", tmp_path)


def test_committed_table_is_what_the_script_makes_of_the_jobs_where_they_ran(tmp_path):
    """results/cpu/tables/placements.md equals the script's output on the pilots' jobs, where their
    traces are on this machine (they are not committed; elsewhere this is skipped)."""
    mod = _script()
    try:
        rows = [r for e in mod.EXPERIMENTS for r in mod.job_rows(e)]
    except StageError as err:
        pytest.skip(f"the pilots' traces are not here: {err}")
    if not rows:
        pytest.skip("no pilot job ran here")
    df = pd.DataFrame(rows, columns=mod.COLUMNS)
    committed = ROOT / "results" / "cpu" / "tables"
    summ, trainings = mod.summary(df), mod.per_training(df)
    assert mod.markdown(summ, trainings) == (committed / "placements.md").read_text()
    pd.testing.assert_frame_equal(trainings, pd.read_csv(committed / "placements_trainings.csv"), check_dtype=False)
    pd.testing.assert_frame_equal(summ, pd.read_csv(committed / "placements_summary.csv"), check_dtype=False)
    pd.testing.assert_frame_equal(df.reset_index(drop=True), pd.read_csv(committed / "placements.csv", keep_default_na=False),
                                  check_dtype=False)


def test_weighting_reading_compares_none_with_invlog_and_waits_for_enough_blocks():
    mod = _script()

    def rows(none_on_arc, none_between):
        return [dict(weighting="invlog", n=300, on_arc=286, between=67, share=67 / 286),
                dict(weighting="none", n=300, on_arc=none_on_arc, between=none_between,
                     share=none_between / none_on_arc if none_on_arc else np.nan)]

    assert mod.weighting_reading(rows(200, 20)).startswith("holds")  # 10% against 23.4%: 0.43 of it
    assert mod.weighting_reading(rows(200, 40)).startswith("does not hold")  # 0.85 of it
    assert mod.weighting_reading(rows(200, 30)).startswith("not settled")  # 0.64: between the two
    assert mod.weighting_reading(rows(99, 0)).startswith("not settled: under none only 99")
    assert mod.weighting_reading(rows(200, 20)[:1]) == ""  # none not rolled out yet


def test_weighting_rows_pair_each_weighting_with_its_trainings():
    mod = _script()
    summ = pd.DataFrame([dict(experiment=e, case=c, source="rollout", seeds="0 1", n=4, n_on_arc=a, n_between=b)
                         for e, c, a, b in (("paper_protocol", "paper", 4, 1), ("placement_weighting", "none", 2, 0))])
    trainings = pd.DataFrame([dict(experiment=e, case=c, seed=s, successes=k)
                              for e, c, s, k in (("paper_protocol", "paper", 0, 1), ("paper_protocol", "paper", 1, 2),
                                                 ("placement_weighting", "none", 0, 0), ("placement_weighting", "none", 1, 1))])
    got = mod.weighting_rows(summ, trainings)
    assert [(r["weighting"], r["successes"], r["on_arc"], r["between"]) for r in got] == [("invlog", 3, 4, 1),
                                                                                        ("none", 1, 2, 0)]
    assert got[0]["share"] == pytest.approx(0.25)


def test_committed_tables_follow_from_the_committed_places_in_any_clone():
    """Without the traces (a clone): the committed summary, per-training table and markdown are what
    the script makes of the committed placements.csv; every row's place is what `where` says of the
    position its azimuth and radius give back; and every rollout row's outcome is its job's
    committed rollouts.csv row on the same start."""
    mod = _script()
    committed = ROOT / "results" / "cpu" / "tables"
    df = pd.read_csv(committed / "placements.csv", keep_default_na=False)
    assert list(df.columns) == mod.COLUMNS and len(df) > 1000
    summ, trainings = mod.summary(df), mod.per_training(df)
    assert mod.markdown(summ, trainings) == (committed / "placements.md").read_text()
    pd.testing.assert_frame_equal(summ, pd.read_csv(committed / "placements_summary.csv"), check_dtype=False)
    pd.testing.assert_frame_equal(trainings, pd.read_csv(committed / "placements_trainings.csv"), check_dtype=False)

    az, radius = np.radians(df["azimuth_deg"].to_numpy()), df["radius_mm"].to_numpy() / 1000.0
    again = pd.DataFrame([mod.where(xy) for xy in np.c_[radius * np.cos(az), radius * np.sin(az)]])
    for col in ("nearest_level", "inside", "place"):
        assert (again[col].to_numpy() == df[col].to_numpy()).all(), col
    np.testing.assert_allclose(again["cheb_mm"], df["cheb_mm"], atol=1e-6)

    rolled = df[df["source"] == "rollout"]
    checked = 0
    for experiment in mod.EXPERIMENTS:
        for job, rec in mod.start_records(experiment):
            p = job.params
            mine = rolled[(rolled["experiment"] == experiment) & (rolled["case"] == p["case"])
                          & (rolled["model"] == p["model"]) & (rolled["seed"] == int(p["seed"]))]
            rec = rec.set_index("seed")
            assert len(mine) == len(rec) > 0, (experiment, job.job_dir)
            assert (rec.loc[mine["start"], "success"].to_numpy() == mine["success"].to_numpy()).all()
            reasons = rec.loc[mine["start"], "failure_reason"].fillna("").to_numpy()
            assert (reasons == mine["failure_reason"].to_numpy()).all()
            checked += len(mine)
    assert checked == len(rolled)
