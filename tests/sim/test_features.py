"""The paper's features (Appendix "Evaluation Metrics Details") on hand-built signals whose answer
is known without the code: a wiping sine of known period and tau4 minima, and a pick-and-place
trace with a known motion start, release time and placement angle."""

from __future__ import annotations

import numpy as np
import pytest

from common import paper
from common.sim import tasks

DT = paper.LEARNING_PERIOD_S


def wiping_trace(period_s: float, dips=(-1.2, -1.4, -1.6), t_grasp: float = 1.0) -> dict:
    """q1 = 0.2 sin(2 pi (t - t_grasp) / P) from the grasp on (0 before); tau4 = -1 N m except one
    short dip per wiping cycle, cycle k = [t_grasp + P/2 + k P, t_grasp + 3P/2 + k P)."""
    t = np.arange(0.0, t_grasp + 5 * period_s, DT)
    state = np.zeros((len(t), paper.STATE_DIM))
    on = t >= t_grasp
    state[on, tasks.Q1] = 0.2 * np.sin(2 * np.pi * (t[on] - t_grasp) / period_s)
    state[:, tasks.TAU4] = -1.0
    for k, depth in enumerate(dips):
        mid = t_grasp + period_s + k * period_s  # the middle of cycle k
        state[np.abs(t - mid) < 1.5 * DT, tasks.TAU4] = depth
    return {"time_s": t, "state": state, "held": on}


@pytest.mark.parametrize("period_s", [2.0, 4.2])
def test_wiping_features_of_a_known_sine(period_s):
    f = tasks.wiping_features(wiping_trace(period_s))
    # three cycles = six half-cycles; the crossings are interpolated, so exact to well below DT
    assert f["temporal"] == pytest.approx(3 * period_s, abs=1e-6)
    assert f["physical"] == pytest.approx(np.mean([-1.2, -1.4, -1.6]))


def test_wiping_features_need_three_cycles():
    ep = wiping_trace(2.0)
    keep = ep["time_s"] < 1.0 + 2.0 * 2.5  # only two and a half cycles
    short = {k: v[keep] for k, v in ep.items()}
    assert np.isnan(tasks.wiping_features(short)["temporal"])


def test_three_cycles_end_is_the_seventh_crossing():
    assert tasks.three_cycles_end(wiping_trace(2.0)) == pytest.approx(1.0 + 1.0 + 3 * 2.0, abs=1e-6)


def test_pick_and_place_features_of_a_hand_built_trace():
    t = np.arange(0.0, 10.0, DT)
    state = np.zeros((len(t), paper.STATE_DIM))
    state[t >= 1.0, 8 + 1] = 0.3  # joint 2 starts moving at 1.0 s (|dq| > 0.05 rad/s)
    state[:, tasks.Q1] = np.where(t >= 4.0, 0.36, 0.0)  # the base turns to the left area
    held = (t >= 3.0) & (t < 6.0)  # grasped at 3 s, let go at 6 s
    f = tasks.pick_and_place_features({"time_s": t, "state": state, "held": held})
    assert f["temporal"] == pytest.approx(6.0 - 1.0, abs=1e-9)
    assert f["spatial"] == pytest.approx(0.36 + tasks.SPATIAL_OFFSET_RAD)


def test_switch_response_of_a_period_change():
    # 2.0 s period until 9 s, then 1.0 s: half-periods 1.0 -> 0.5 s
    t = np.arange(0.0, 20.0, DT)
    phase = np.where(t < 9.0, 2 * np.pi * (t - 1.0) / 2.0, 2 * np.pi * 4.0 + 2 * np.pi * (t - 9.0))
    state = np.zeros((len(t), paper.STATE_DIM))
    state[:, tasks.Q1] = np.where(t >= 1.0, 0.2 * np.sin(phase), 0.0)
    state[:, tasks.TAU4] = np.where(t < 9.0, -1.0, -1.5)
    out = tasks.switch_response({"time_s": t, "state": state, "held": t >= 1.0}, t_switch=9.0,
                                t_from=1.0)
    assert out["pre_half_period_s"] == pytest.approx(1.0, abs=1e-6)
    assert out["post_half_period_s"] == pytest.approx(0.5, abs=1e-6)
    assert out["pre_tau4_min"] == -1.0 and out["post_tau4_min"] == -1.5


def test_a_trial_and_its_control_share_their_pre_switch_features():
    """Two trials identical up to the switch (a switched trial and its no-switch control): the
    control keeps wiping as before, the switched one wipes faster around a shifted centre. What
    is measured before the switch must be the same for both."""
    t_grasp, t_switch = 1.0, 9.0
    control = wiping_trace(2.0, t_grasp=t_grasp)
    t = control["time_s"]
    switched = {k: v.copy() for k, v in control.items()}
    after = t > t_switch + 1e-9  # a rollout records the state at t_switch before the new z acts
    switched["state"][after, tasks.Q1] = 0.15 + 0.3 * np.sin(2 * np.pi * (t[after] - t_switch) / 1.0)
    switched["state"][after, tasks.TAU4] = -2.5
    pre = {}
    for name, ep in (("control", control), ("switched", switched)):
        out = tasks.switch_response(ep, t_switch=t_switch, t_from=t_grasp)
        pre[name] = (out["pre_half_period_s"], out["pre_tau4_min"])
    assert pre["switched"] == pre["control"]
    assert pre["control"][0] == pytest.approx(1.0, abs=1e-6)  # the 2 s period's half
