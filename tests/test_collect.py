"""The collector (issue 2): directive levels order the paper's features, the success checks accept
a good demo and reject broken ones, and 01_collect.py's CLI and files follow docs/DESIGN.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from common.sim import robot, tasks
from common.io import load_script
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Simulator
from helpers import run_stage

ROOT = Path(__file__).resolve().parent.parent
# Levels 0 / 0.5 / 1: weak/moderate/strong, slow/moderate/fast, left/center/right.
LEVELS = (0.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def wiping():
    """Physical levels at fast temporal (short demos) and temporal levels at moderate force.
    Each demo draws its own variation, as the collector does."""
    sim = Simulator("wiping", with_leader=True)
    return {lv: run_demo(sim, lv, np.random.default_rng([0, 0, k])) for k, lv in enumerate(
        [(p, 1.0) for p in LEVELS] + [(0.5, t) for t in (0.0, 0.5)])}


@pytest.fixture(scope="module")
def pick():
    """Spatial levels at fast temporal, temporal levels at the centre area."""
    sim = Simulator("pick_and_place", with_leader=True)
    return {lv: run_demo(sim, lv, np.random.default_rng([0, 0, k])) for k, lv in enumerate(
        [(1.0, s) for s in LEVELS] + [(t, 0.5) for t in (0.0, 0.5)])}


# ---- the levels order the features the paper uses ----------------------------------------------
def test_wiping_physical_strong_presses_harder(wiping):
    phys = [tasks.features("wiping", wiping[p, 1.0])["physical"] for p in LEVELS]
    # per-cycle tau4 minimum: strong < moderate < weak, each step clearly apart (~0.5 N m)
    assert phys[2] < phys[1] - 0.2 and phys[1] < phys[0] - 0.2, phys


def test_wiping_temporal_fast_completes_sooner(wiping):
    temp = [tasks.features("wiping", wiping[0.5, t])["temporal"] for t in LEVELS[::-1]]  # fast first
    assert temp[0] < temp[1] - 1.0 and temp[1] < temp[2] - 1.0, temp


def test_pick_and_place_temporal_fast_places_sooner(pick):
    temp = [tasks.features("pick_and_place", pick[t, 0.5])["temporal"] for t in LEVELS[::-1]]
    assert temp[0] < temp[1] - 1.0 and temp[1] < temp[2] - 1.0, temp


def test_pick_and_place_three_distinct_placements(pick):
    spatial = [tasks.features("pick_and_place", pick[1.0, s])["spatial"] for s in LEVELS]
    # left (level 0) has the largest base angle, right (level 1) the smallest
    assert spatial[0] > spatial[1] + 0.2 and spatial[1] > spatial[2] + 0.2, spatial
    for s, ep in zip(LEVELS, (pick[1.0, s] for s in LEVELS)):
        assert tasks.placement_area(ep["object_pos"][-1, :2]) == s


# ---- success checks --------------------------------------------------------------------------------
def _copy(ep: dict) -> dict:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in ep.items()}


def _longest_gap_samples(ep: dict) -> int:
    first = int(np.argmax(ep["held"]))
    return tasks.longest_run(~np.asarray(ep["contact"][first:], bool))


def test_good_demos_pass(wiping, pick):
    for levels, ep in wiping.items():
        reason = tasks.check("wiping", ep)
        # Weak pressing at fast wiping lets the eraser hop: gaps of up to 5 samples (0.2 s) occur,
        # far below the lift tolerance.
        assert _longest_gap_samples(ep) <= 5, levels
        assert reason == "", (levels, reason)
    for ep in pick.values():
        assert tasks.check("pick_and_place", ep) == ""


def test_wiping_check_rejects_broken_demos(wiping):
    good = wiping[0.5, 0.5]
    n = len(good["time_s"])
    dropped = _copy(good)
    dropped["held"][n // 2:] = False
    assert tasks.check("wiping", dropped) == "eraser dropped"
    lifted = _copy(good)
    lifted["contact"][n // 2: n // 2 + 38] = False  # 1.5 s at 25 Hz
    assert tasks.check("wiping", lifted) == "eraser lifted off the board"
    raised = _copy(good)
    raised["object_pos"][n // 2, 2] += 0.01  # 1 cm above the board, for one sample
    assert tasks.check("wiping", raised) == "eraser lifted off the board"
    blip = _copy(good)
    blip["contact"][n // 2: n // 2 + 12] = False  # 0.48 s hovering: pressing lapsed, not a lift
    assert tasks.check("wiping", blip) == ""
    missed = _copy(good)
    missed["held"][:] = False
    assert tasks.check("wiping", missed) == "eraser not grasped"
    cut = {k: (v[: n // 3] if isinstance(v, np.ndarray) and v.ndim and len(v) == n else v)
           for k, v in good.items()}  # still wiping when the record ends: too slow, not a stall
    assert tasks.check("wiping", cut) == "three wiping cycles not finished within the horizon"
    stopped = _copy(good)  # the arm freezes at a third of the demo and stays there
    stopped["state"][n // 3:] = stopped["state"][n // 3]
    assert tasks.check("wiping", stopped) == "stopped before three wiping cycles"
    unstable = _copy(good)
    unstable["unstable"] = "simulation unstable at t=3.00s"
    assert tasks.check("wiping", unstable) == "simulation unstable"


def test_lift_tolerance_is_inclusive(wiping):
    """A contact gap of exactly LIFT_TOLERANCE_S (25 samples) is not 'longer than' it."""
    ep = _copy(wiping[0.5, 0.5])
    first = int(np.argmax(ep["held"]))
    ep["contact"][first:] = True
    ep["contact"][first + 40: first + 65] = False
    assert tasks.check("wiping", ep) == ""


def test_pick_and_place_check_rejects_broken_demos(pick):
    good = pick[1.0, 0.5]
    r = tasks.release_index(good)
    assert r is not None
    off = _copy(good)
    off["object_pos"][r:, :2] = (0.15, 0.0)  # between the pick point and the areas
    assert tasks.placement_area(off["object_pos"][-1, :2]) is None
    assert tasks.check("pick_and_place", off) == "block not placed in an area"
    missed = _copy(good)
    missed["held"][:] = False
    assert tasks.check("pick_and_place", missed) == "block missed"
    never_opened = _copy(good)
    never_opened["held"][r:] = True
    assert tasks.check("pick_and_place", never_opened) == "gripper did not open (stopped)"
    midair = _copy(good)
    midair["object_pos"][r, 2] += 0.05
    assert tasks.check("pick_and_place", midair) == "gripper opened mid-air"
    regrasp = _copy(good)
    regrasp["held"][-3:] = True
    assert tasks.check("pick_and_place", regrasp) == "block grasped again after placing"


def test_placement_areas():
    for s in LEVELS:
        assert tasks.placement_area(np.array(robot.place_xy(s))) == s
    assert tasks.placement_area(np.array(robot.PICK_XY)) is None


# ---- the 01_collect.py CLI (bad input: tests/test_cli.py) --------------------------------------
def test_cli_smoke_collection_writes_design_files(tmp_path):
    proc = run_stage("01_collect", "--profile", "smoke", "--task", "wiping", "--run-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    base = tmp_path / "data" / "wiping"
    assert not any(p.name.endswith(".partial") for p in (tmp_path / "data").iterdir())
    meta = json.loads((base / "meta.json").read_text())
    assert meta["directives"] == ["physical", "temporal"]
    assert meta["profile"] == "smoke" and meta["seed"] == 0
    assert f"numpy {np.__version__} (" in meta["machine"]  # the kernels the episodes' last bits depend on
    assert meta["control_period_s"] == pytest.approx(0.002) and meta["sample_period_s"] == pytest.approx(0.04)
    demos = sorted((base / "demos").glob("episode_*.npz"))
    assert demos and demos[0].name == "episode_0000.npz" and len(demos) == meta["n_demos"]
    with np.load(demos[0]) as z:
        state, time_s, directive = z["state"], z["time_s"], z["directive"]
        assert state.dtype == np.float32 and state.ndim == 2 and state.shape[1] == 24
        assert time_s.shape == (len(state),)
        np.testing.assert_allclose(np.diff(time_s), 0.04, atol=1e-9)
        assert directive.dtype == np.float32 and directive.shape == (len(state), 2)
        assert set(np.unique(directive)) <= {0.0, 0.5, 1.0}
        assert z["success"].dtype == np.bool_ and z["success"].shape == ()
        assert bool(z["success"])
    for name in ("physical", "temporal"):
        assert len(list((base / "reference" / name).glob("episode_*.npz"))) == 3  # one per level in smoke
    refs = pd.read_csv(base / "reference" / "features.csv")
    assert {"directive", "level", "success", "feature"} <= set(refs.columns)
    assert len(refs) == 6 and refs["success"].all()
    phys = refs[refs.directive == "physical"].sort_values("level")["feature"].to_numpy()
    assert (np.diff(phys) < 0).all()  # stronger -> more negative tau4
    temp = refs[refs.directive == "temporal"].sort_values("level")["feature"].to_numpy()
    assert (np.diff(temp) < 0).all()  # faster -> three cycles sooner


def test_demos_per_combination_sets_the_demo_count():
    root = Path(__file__).resolve().parent.parent
    collect = load_script(root / "01_collect.py", "collect_stage")
    default = collect.plan_episodes(collect.Config(), "wiping")
    more = collect.plan_episodes(collect.Config(demos_per_combination=6), "wiping")
    demos = lambda jobs: [j for j in jobs if j[0] == "demo"]  # noqa: E731
    assert len(demos(default)) == 9 * 4 and len(demos(more)) == 9 * 6
    # the reference trials do not change, and the demos' seed keys stay [seed, 0, k]
    assert [j for j in default if j[0] != "demo"] == [j for j in more if j[0] != "demo"]
    assert [j[3] for j in demos(more)] == [(0, 0, k) for k in range(54)]
