"""The grasp model (common/sim/robot.py Grasp): what the closing jaws of the CRANE-X7 hand take.

The object is placed by hand relative to the hand's grasp site (no physics in between), and the
finger angle is driven directly, so each test checks the geometric rule alone; the last test runs
a recorded pick-and-place demo through the rollout loop under the rule (the oracle)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from common import paper
from common.io import load_script
from common.sim import scripted_operator as op, robot, tasks
from common.evaluate import rollout
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Simulator

SITE_H = robot.GRASP_SITE_Z - robot.FINGER_PIVOT[1]  # the grasp site's height above the pivots


@pytest.fixture
def hand():
    sim = Simulator("pick_and_place", with_leader=False)
    sim.reset(op.HOME_Q, np.array(robot.PICK_XY))
    return sim


def place(sim, offset) -> float:
    """Put the block's grasp point at `offset` (m, hand frame) from the grasp site, aligned with
    the hand; returns the block's half-width along the jaw axis."""
    m, d, sc = sim.m, sim.d, sim.scene
    mujoco.mj_forward(m, d)
    rot = d.site_xmat[sc.grasp_site].reshape(3, 3)
    target = d.site_xpos[sc.grasp_site] + rot @ np.asarray(offset, float)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, rot.flatten())
    oq = sc.obj_qadr
    d.qpos[oq + 3:oq + 7] = quat
    d.qpos[oq:oq + 3] = target - rot @ m.site_pos[sc.object_site]
    mujoco.mj_forward(m, d)
    gap, half = sim.grasp.relative()
    assert np.allclose(gap, offset, atol=1e-9)
    return half


def drive(sim, angles) -> list[bool]:
    """Move the finger through `angles` (rad); `held` after each."""
    out = []
    for a in angles:
        sim.grasp.update(float(a))
        out.append(sim.grasp.held)
    return out


CLOSE = np.linspace(robot.GRIPPER_OPEN, robot.GRIPPER_CLOSED, 200)


def test_finger_size_follows_the_published_inertia():
    lengths, widths = [], []
    for mass, ixx, iyy, izz, com_z in robot.FINGER_INERTIA:
        # Frame rpy (90 deg, 0, 0): ixx about the thickness axis, iyy about the length axis,
        # izz about the width axis; a uniform box of sides a (thick), b (wide), c (long).
        k = 12 / mass
        total = k * (ixx + iyy + izz) / 2
        lengths += [np.sqrt(total - k * iyy), 2 * com_z]
        widths.append(np.sqrt(total - k * izz))
    assert robot.FINGER_LENGTH == pytest.approx(np.mean(lengths), abs=1e-3)
    assert robot.FINGER_WIDTH == pytest.approx(np.mean(widths), abs=1e-3)
    # The jaws' tips meet at the finger's lower limit.
    assert robot.jaw_half_gap(robot.GRIPPER_RANGE[0], robot.FINGER_LENGTH) == pytest.approx(0.0, abs=1e-12)


def test_an_object_inside_the_swept_jaws_is_taken_and_centred(hand):
    half = place(hand, (0.015, 0.01, 0.0))  # 15 mm off-centre along the jaws, 10 mm across
    held = drive(hand, CLOSE)
    assert held[-1]
    # Taken only once the jaws have closed to the block's width (both touch it) ...
    k = held.index(True)
    assert robot.jaw_half_gap(CLOSE[k], SITE_H) <= half < robot.jaw_half_gap(CLOSE[k - 1], SITE_H)
    # ... and welded at the jaws' centre: the weld's target moves the block 15 mm along the jaw.
    d, w = hand.d, hand.scene.weld
    rot_h = d.xmat[hand.grasp.hand].reshape(3, 3)
    now = rot_h.T @ (d.xpos[hand.grasp.obj] - d.xpos[hand.grasp.hand])
    assert hand.m.eq_data[w, 3] - now[0] == pytest.approx(-0.015, abs=1e-9)
    assert np.allclose(hand.m.eq_data[w, 4:6], now[1:], atol=1e-9)
    assert d.eq_active[w]


@pytest.mark.parametrize("axis, edge", [
    (0, robot.jaw_half_gap(robot.GRIPPER_OPEN, SITE_H)),  # jaw axis: the open jaw's inner face
    (1, robot.FINGER_WIDTH / 2),  # across: the fingers' side edge
])
def test_the_region_ends_where_the_hand_does(hand, axis, edge):
    half = robot.BLOCK_HALF[0]
    limit = edge - half if axis == 0 else edge  # the block's far side, or its grasp point
    for inside, delta in ((True, -0.001), (False, 0.001)):
        hand.grasp.reset()
        offset = [0.0, 0.0, 0.0]
        offset[axis] = limit + delta
        place(hand, offset)
        assert drive(hand, CLOSE)[-1] == inside, (axis, limit + delta)


def test_beyond_the_fingertips_nothing_is_taken(hand):
    tip = robot.FINGER_LENGTH - SITE_H  # the fingertips, measured from the grasp site
    for inside, delta in ((True, -0.001), (False, 0.001)):
        hand.grasp.reset()
        place(hand, (0.0, 0.0, tip + delta))
        assert drive(hand, CLOSE)[-1] == inside


def test_a_closed_hand_takes_nothing(hand):
    place(hand, (0.0, 0.0, 0.0))  # centred between the (closed) jaws
    jitter = robot.GRIPPER_CLOSED + 0.02 * np.sin(np.arange(400) / 7.0)
    assert not any(drive(hand, np.concatenate([[0.3], jitter, np.linspace(0.3, 0.0, 50)])))


def test_opening_releases_and_reopening_early_lets_go(hand):
    half = place(hand, (0.0, 0.0, 0.0))
    assert drive(hand, CLOSE)[-1]
    release = np.arcsin((half - robot.JAW_FACE_X) / SITE_H)
    assert drive(hand, [release - 0.01])[-1]  # still narrower than the block
    assert not drive(hand, [release + 0.01])[-1]
    assert hand.d.eq_active[hand.scene.weld] == 0
    # Closing until one jaw touches a 15 mm off-centre block, then opening again: not taken.
    hand.grasp.reset()
    half = place(hand, (0.015, 0.0, 0.0))
    touch = np.arcsin((0.015 + half - robot.JAW_FACE_X) / SITE_H)
    both = np.arcsin((half - robot.JAW_FACE_X) / SITE_H)
    part = np.linspace(robot.GRIPPER_OPEN, (touch + both) / 2, 100)
    assert not any(drive(hand, np.concatenate([part, part[::-1], CLOSE[CLOSE > touch + 0.05]])))


def test_the_oracle_passes_a_short_pick_and_place_rollout():
    oracle = load_script("scripts/oracle.py", "oracle")
    demo = run_demo(Simulator("pick_and_place", with_leader=True), (1.0, 0.5),
                    np.random.default_rng([0, 0, 5]))
    assert tasks.check("pick_and_place", demo) == ""
    start = (demo["state"][0, :8].astype(float), demo["object_pos"][0, :2].astype(float))
    spec = rollout.RolloutSpec("oracle", "grid", 0, (0.0, 0.0, 0.0), paper.DEFAULT_WEIGHTING, 0)
    (res,) = rollout.run_batch("pick_and_place", oracle.OraclePolicy([demo["state"].astype(float)]),
                               [spec], starts=[start])
    assert res["failure_reason"] == ""
    first = tasks.first_grasp_attempt(res["episode"])
    assert first["taken"] and abs(first["jaw_mm"]) < 10  # taken by the hand's first closing
    # Over the approach, the replay's follower stays within a few % of a std of the demo's joint
    # angles; its finger torque differs more (the controller, not the 4-channel law, drives it).
    std = oracle.state_std(Path("/nonexistent"), "pick_and_place", [demo["state"]])
    gap = oracle.state_gap(demo, res["episode"], std)
    assert gap["gap_q_arm"] < 0.1 and gap["gap_q8"] < 0.1
    assert gap["gap_tau8"] > gap["gap_q_arm"]
