"""The operator's habits (issue 23): a settle before the finger moves, corrective noise that is
zero near contact, phase durations of their own that keep the level's time, and a clean operator
(Habits()) that is the scripted operator of the committed runs, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from common.sim import robot, tasks
from common.sim import scripted_operator as op
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Simulator

LEVELS = (0.5, 0.5)
START = np.array([0.2, 0.0, 0.2])
BLOCK = np.array([0.30, 0.05])


def _segments_at(plan, x, gripper):
    """Segments that stay at x with the given finger target (holds and the finger's own moves)."""
    return [s for s in plan.segments if np.allclose(s.p0, x) and np.allclose(s.p1, x)
            and s.gripper == gripper]


def test_settle_holds_still_before_closing_and_opening():
    """Hand-checkable plan: a settle of 0.4 s before closing and 0.3 s before opening, at rest
    with the finger unchanged, and the time to placing still the level's."""
    var = op.Variation()
    draws = op.Draws(settle_close=0.4, settle_open=0.3)
    plan = op.pick_and_place_plan(*LEVELS, var, START, BLOCK, draws)
    clean = op.pick_and_place_plan(*LEVELS, var, START, BLOCK)
    grasp = np.array([*BLOCK, op.GRASP_HEIGHT_BLOCK])
    holds = [s for s in _segments_at(plan, grasp, robot.GRIPPER_OPEN)]
    assert [round(s.t1 - s.t0, 6) for s in holds] == [0.4]
    # the settle comes right before the closing segment, at the same place
    i = plan.segments.index(holds[0])
    assert plan.segments[i + 1].gripper == robot.GRIPPER_CLOSED
    down = plan.segments[-2].p0
    before_open = [s for s in _segments_at(plan, down, robot.GRIPPER_CLOSED) if s.t1 - s.t0 == pytest.approx(0.3)]
    assert len(before_open) == 1 and plan.segments[plan.segments.index(before_open[0]) + 1].gripper == robot.GRIPPER_OPEN
    # the level sets the time to placing (the start of opening): the settles are inside it
    def t_open(p):
        closed = [i for i, s in enumerate(p.segments) if s.gripper == robot.GRIPPER_CLOSED]
        return p.segments[closed[-1] + 1].t0
    assert t_open(plan) == pytest.approx(t_open(clean), abs=1e-9)


def test_clean_operator_has_no_settle():
    plan = op.pick_and_place_plan(*LEVELS, op.Variation(), START, BLOCK)
    grasp = np.array([*BLOCK, op.GRASP_HEIGHT_BLOCK])
    assert _segments_at(plan, grasp, robot.GRIPPER_OPEN) == []


def test_phase_factors_share_the_levels_time():
    var = op.Variation()
    draws = op.Draws(phase_factors=np.array([2.0, 0.5, 1.0, 1.0, 1.5, 1.0]))
    plan = op.pick_and_place_plan(*LEVELS, var, START, BLOCK, draws)
    clean = op.pick_and_place_plan(*LEVELS, var, START, BLOCK)
    d = lambda p: np.array([s.t1 - s.t0 for s in p.segments[1:7]])  # noqa: E731
    assert d(plan).sum() == pytest.approx(d(clean).sum())
    assert d(plan)[0] / d(plan)[1] == pytest.approx(4 * d(clean)[0] / d(clean)[1])


def test_noise_scale_is_zero_in_contact_and_fades():
    plan = op.Plan()
    plan.quiet_from(5.0, 6.0)
    plan.quiet_from(10.0)
    assert plan.noise_scale(5.5, 1.0) == 0.0 and plan.noise_scale(12.0, 1.0) == 0.0
    assert plan.noise_scale(4.5, 1.0) == pytest.approx(0.5)
    assert plan.noise_scale(6.25, 1.0) == pytest.approx(0.25)
    assert plan.noise_scale(2.0, 1.0) == 1.0


@pytest.fixture(scope="module")
def person_demo():
    sim = Simulator("pick_and_place", with_leader=True)
    habits = op.PERSON_HABITS
    return run_demo(sim, LEVELS, np.random.default_rng([0, 0, 3]), habits)


def test_person_demo_noise_zero_near_contact_and_present_elsewhere(person_demo):
    ep = person_demo
    noise = np.linalg.norm(ep["target_noise"], axis=1)
    assert noise.max() > 0.005  # the hand is perturbed by centimetres in free space ...
    close = tasks.grasp_attempts(ep)[0]["t_s"]
    near = np.abs(ep["time_s"] - close) < 0.3
    assert near.any() and noise[near].max() == 0.0  # ... and not at all around the grasp
    assert noise[ep["contact"] & ~ep["held"]][-5:].max() == 0.0  # nor once the block is placed
    assert tasks.check("pick_and_place", ep) == ""


def test_person_demo_hand_rests_before_closing(person_demo):
    """The dwell is present: the hand moves slower in the settle before the finger closes than the
    clean operator's does in the same place."""
    ep = person_demo
    settle = float(ep["habit_draws"][0])
    assert 0.2 <= settle <= 0.6
    close = tasks.grasp_attempts(ep)[0]["t_s"]
    speed = np.linalg.norm(np.diff(ep["hand_pos"], axis=0), axis=1) / np.diff(ep["time_s"])
    window = (ep["time_s"][1:] > close - 0.6) & (ep["time_s"][1:] < close - 0.2)
    clean = run_demo(Simulator("pick_and_place", with_leader=True), LEVELS, np.random.default_rng([0, 0, 3]))
    close_c = tasks.grasp_attempts(clean)[0]["t_s"]
    speed_c = np.linalg.norm(np.diff(clean["hand_pos"], axis=0), axis=1) / np.diff(clean["time_s"])
    window_c = (clean["time_s"][1:] > close_c - 0.6) & (clean["time_s"][1:] < close_c - 0.2)
    assert speed[window].mean() < speed_c[window_c].mean()


def test_clean_operator_is_the_scripted_one_and_draws_nothing_more():
    """Habits() changes nothing: the same episode as before the habits existed (no extra draws),
    and the same Variation (so every rollout's initial conditions) with habits on."""
    sim = Simulator("pick_and_place", with_leader=True)
    a = run_demo(sim, LEVELS, np.random.default_rng([0, 0, 1]))
    b = run_demo(sim, LEVELS, np.random.default_rng([0, 0, 1]), op.Habits())
    assert np.array_equal(a["state"], b["state"]) and not a["target_noise"].any()
    rng = np.random.default_rng([0, 0, 1])
    v1 = op.Variation.draw(rng)
    op.Draws.draw(op.PERSON_HABITS, rng)
    v2 = op.Variation.draw(np.random.default_rng([0, 0, 1]))
    assert v1.timing == v2.timing and np.array_equal(v1.start_dq, v2.start_dq)


def test_habit_switched_off_keeps_the_others_draws():
    on = op.Draws.draw(op.PERSON_HABITS, np.random.default_rng(5))
    no_settle = op.Habits(noise_m=0.01, phase_jitter=0.15, hesitation_p=0.25)
    off = op.Draws.draw(no_settle, np.random.default_rng(5))
    assert off.settle_close == 0.0 and off.hesitate == on.hesitate
    assert np.array_equal(off.phase_factors, on.phase_factors)
