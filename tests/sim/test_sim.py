"""The simulated CRANE-X7, the 4-channel controller and the demo loop (issue 2).

- the scene compiles for both tasks, with and without the leader, and carries the published
  CRANE-X7 numbers (docs/DESIGN.md, "The robot"), checked against the table written out here;
- Controller.step (the compiled matrix) equals Controller.law plus friction model and clipping;
- a bilateral demo tracks: leader-follower joint error small, tau_l + tau_f ~ 0 while pressing;
- replaying a demo's follower states as commands (no leader) redoes the task and passes its check;
- same seed -> identical episode, different seed -> different;
- the finger at the maker's friction (0.8 N m): the controller's friction model is identified
  against the plant's, and the finger holds the operator's open and closed targets in a demo.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from common.sim import robot, scripted_operator as op, tasks
from common.sim.bilateral import FINGER_FRICTION_VEL, FRICTION, FRICTION_VEL, Controller, Gains
from common.paper import CONTROL_PERIOD_S, DOWNSAMPLE
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Record, Simulator, Unstable

DEG = np.pi / 180.0
# docs/DESIGN.md's table, typed in independently of common/sim/robot.py:
# offset z (m), axis, range (deg), effort (N m), child link mass (kg). Joint 4's lower limit is the
# maker's ROS 2 value in radians (-2.775; the table's -161 deg is a rounding of it).
DESIGN_TABLE = [
    (0.041, (0, 0, 1), (-157, 157), 10.0, 0.253),
    (0.064, (0, -1, 0), (-90, 90), 10.0, 0.136),
    (0.065, (0, 0, 1), (-157, 157), 4.0, 0.321),
    (0.185, (0, -1, 0), (-2.775 / DEG, 0), 4.0, 0.222),
    (0.121, (0, 0, 1), (-157, 157), 4.0, 0.207),
    (0.129, (0, -1, 0), (-90, 90), 4.0, 0.140),
    (0.019, (0, 0, 1), (-167, 167), 4.0, 0.121),
]
GRIPPER_RANGE_DEG = (-5, 90)
BASE_MASS, FINGER_MASS, JAW_MASS = 0.388, 0.0158, 0.0139

# Bounds, each a little above what was measured (seed [0, 0, 1]) when the test was written.
JOINT_ERROR_MAX_RAD = 0.02  # measured max 0.006 (fast, strong wiping)
ACTION_REACTION_RATIO = 0.25  # sum_j |tau_l + tau_f| / sum_j |tau_f| in contact; measured 0.09-0.12
REPLAY_ERROR_MAX_RAD = 0.05  # measured max 0.028 (q1, fast wiping, 40 ms zero-order hold)
# The finger while the operator holds it open or closed (seed [0, 0, 1], 0.8 N m, model 0.35
# rad/s): measured max |q8 - target| 0.0002 rad open, 0.0027 closed, dq8 RMS 0.0032 rad/s. The
# earlier 0.1 N m with a 0.02 rad/s model wandered +-0.031 rad (a stick-slip cycle, dq8 RMS 0.12);
# 0.8 N m with the 0.02 rad/s model ran off by 0.3-0.57 rad (paper.CHOICES["finger_friction"]).
FINGER_HOLD_MAX_RAD = 0.01
FINGER_HOLD_DQ_RMS = 0.03
FINGER_LF_ERROR_MAX_RAD = 0.08  # leader-follower q8, measured max 0.049 (the fast closing)


@pytest.fixture(scope="module")
def demos():
    """A few bilateral demos, simulated once for the module (task, levels) -> episode."""
    out = {}
    for task, levels in (("wiping", (1.0, 1.0)), ("wiping", (0.0, 0.5)), ("pick_and_place", (1.0, 0.0))):
        sim = Simulator(task, with_leader=True)
        out[task, levels] = run_demo(sim, levels, np.random.default_rng([0, 0, 1]))
    return out


# ---- the model ---------------------------------------------------------------------------------
@pytest.mark.parametrize("task", ["wiping", "pick_and_place"])
@pytest.mark.parametrize("with_leader", [False, True])
def test_scene_compiles_and_steps(task, with_leader):
    scene = robot.build_scene(task, with_leader)
    m, d = scene.model, scene.data
    n_arms = 2 if with_leader else 1
    assert scene.n_arms == n_arms and m.nu == 8 * n_arms
    assert m.nq == 8 * n_arms + 7 and m.nv == 8 * n_arms + 6  # arms + the object's free joint
    assert (scene.board_geom >= 0) == (task == "wiping")
    for _ in range(50):
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all()


def test_unknown_task_is_rejected():
    with pytest.raises(ValueError):
        robot.build_scene("juggling")


@pytest.mark.parametrize("prefix", ["f_", "l_"])
def test_model_matches_published_numbers(prefix):
    m = robot.build_scene("wiping", with_leader=True).model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)  # q = 0: every joint frame sits straight above the previous one
    mount = d.xpos[m.body(f"{prefix}base").id] - np.array([0, 0, robot.MOUNT_HEIGHT])
    z = 0.0
    for k, (dz, axis, (lo, hi), effort, mass) in enumerate(DESIGN_TABLE):
        j = m.joint(f"{prefix}joint{k + 1}")
        body = m.body(f"{prefix}link{k + 1}").id
        z += dz
        np.testing.assert_allclose(d.xpos[body] - mount, [0, 0, z], atol=1e-9, err_msg=f"joint {k + 1} offset")
        np.testing.assert_allclose(m.jnt_axis[j.id], axis, err_msg=f"joint {k + 1} axis")
        np.testing.assert_allclose(m.jnt_range[j.id], np.array([lo, hi]) * DEG, atol=1e-9)
        assert m.jnt_limited[j.id]
        np.testing.assert_allclose(m.actuator(f"{prefix}joint{k + 1}").ctrlrange, [-effort, effort])
        np.testing.assert_allclose(m.dof_frictionloss[m.jnt_dofadr[j.id]], 0.2)
        expected = mass + (JAW_MASS if k == 6 else 0.0)  # the fixed jaw rides on the hand
        assert m.body_mass[body] == pytest.approx(expected, abs=1e-9)
        np.testing.assert_allclose(m.body_quat[body], [1, 0, 0, 0])  # zero rotation
    finger = m.body(f"{prefix}finger").id
    np.testing.assert_allclose(m.body_pos[finger], [-0.012, 0, 0.024], atol=1e-9)
    assert m.body_mass[finger] == pytest.approx(FINGER_MASS)
    assert m.body_mass[m.body(f"{prefix}base").id] == pytest.approx(BASE_MASS)
    g = m.joint(f"{prefix}gripper").id
    np.testing.assert_allclose(m.jnt_range[g], np.array(GRIPPER_RANGE_DEG) * DEG, atol=1e-9)
    np.testing.assert_allclose(m.actuator(f"{prefix}gripper").ctrlrange, [-4.0, 4.0])
    np.testing.assert_allclose(m.dof_frictionloss[m.jnt_dofadr[g]], 0.8)  # crane_x7_description
    np.testing.assert_allclose(robot.EFFORTS, [t[3] for t in DESIGN_TABLE] + [4.0])
    assert (m.actuator_ctrllimited[:]).all()


def test_upper_arm_and_forearm_are_025_m():
    """docs/DESIGN.md: upper arm and forearm each 0.25 m (joint 2 -> 4 and joint 4 -> 6), measured on
    the compiled model in a bent pose (the joints' anchors in the world)."""
    scene = robot.build_scene("wiping")
    m, d = scene.model, scene.data
    d.qpos[scene.qadr[:8]] = [0.3, -0.6, 0.4, -1.2, 0.5, -0.7, 0.2, 0.5]
    mujoco.mj_kinematics(m, d)
    anchor = {k: d.xanchor[m.joint(f"f_joint{k}").id] for k in (2, 4, 6)}
    assert np.linalg.norm(anchor[4] - anchor[2]) == pytest.approx(0.25, abs=1e-9)
    assert np.linalg.norm(anchor[6] - anchor[4]) == pytest.approx(0.25, abs=1e-9)


# ---- the controller ------------------------------------------------------------------------------
@pytest.mark.parametrize("n_arms", [2, 1])
def test_controller_step_equals_law(n_arms):
    rng = np.random.default_rng(7)
    n = 8 * n_arms
    ctrl = Controller(rng.uniform(0.01, 0.1, n), Gains(), n_arms)
    for trial in range(20):
        q, dq, bias = rng.normal(0, 1, n), rng.normal(0, 0.5, n), rng.normal(0, 2, n)
        if trial % 4 == 0:
            dq[:3] = 0.0  # tanh friction model at zero speed
        cmd = rng.normal(0, 1, 24) if n_arms == 1 else None
        ctrl.y_dob, ctrl.b_f, ctrl.tau_m = rng.normal(0, 3, n), rng.normal(0, 3, n), rng.normal(0, 3, n)
        y0, b0, m0 = ctrl.y_dob.copy(), ctrl.b_f.copy(), ctrl.tau_m.copy()
        y, b, tau_res, u = ctrl.law(q, dq, y0, b0, m0, ctrl.model_torque(dq, bias), cmd)
        u_step = ctrl.step(q, dq, bias, cmd)
        np.testing.assert_allclose(ctrl.y_dob, y, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.b_f, b, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.tau_res, tau_res, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(u_step, np.clip(u, -ctrl.effort, ctrl.effort), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(ctrl.tau_m, u_step)
        assert (np.abs(u_step) <= ctrl.effort + 1e-12).all()
    big = ctrl.step(np.full(n, 5.0), np.zeros(n), np.zeros(n), np.zeros(24) if n_arms == 1 else None)
    assert (np.abs(big) <= ctrl.effort).all()


def test_controller_model_torque_is_bias_plus_smoothed_coulomb():
    ctrl = Controller(np.full(16, 0.05), Gains(), 2)
    dq = np.r_[np.full(8, 20.0), np.full(8, -20.0)]  # saturated on every joint (finger: v = 0.35)
    np.testing.assert_allclose(ctrl.model_torque(dq, np.zeros(16)), np.sign(dq) * ctrl.friction, rtol=1e-6)
    dq = np.tile(np.linspace(-0.5, 0.5, 8), 2)
    np.testing.assert_allclose(ctrl.model_torque(dq, np.zeros(16)),
                               ctrl.friction * np.tanh(dq / np.tile(FRICTION_VEL, 2)), rtol=1e-12)
    np.testing.assert_allclose(ctrl.model_torque(np.zeros(16), np.ones(16)), np.ones(16))


def test_four_channel_law_is_symmetric_and_quiet_at_rest():
    """Swapping leader and follower swaps the outputs; at rest with the model torque applied,
    the reaction estimate is 0 and the motor torque is the model torque."""
    rng = np.random.default_rng(3)
    ctrl = Controller(np.full(16, 0.05), Gains(), 2)
    x = [rng.normal(0, 1, 16) for _ in range(6)]
    swap = np.r_[8:16, 0:8]
    out = ctrl.law(*x, None)
    out_sw = ctrl.law(*[v[swap] for v in x], None)
    for a, b in zip(out, out_sw):
        np.testing.assert_allclose(a[swap], b, atol=1e-12)
    bias, q = rng.normal(0, 1, 16), np.tile(rng.normal(0, 1, 8), 2)
    ctrl.reset(np.zeros(16), bias)
    u = ctrl.step(q, np.zeros(16), bias)
    np.testing.assert_allclose(ctrl.tau_res, 0, atol=1e-12)
    np.testing.assert_allclose(u, np.clip(bias, -ctrl.effort, ctrl.effort), atol=1e-12)


def test_finger_friction_model_is_identified_against_the_plant():
    """A creep test of the plant's finger, as one would identify a servo's friction: a constant
    torque below the friction (arm joints pinned, no gravity) makes it creep at a steady speed.
    MuJoCo's soft frictionloss gives a viscous slope (N m s/rad) up to 0.8 N m; the controller's
    model F tanh(dq / v) has slope F / v at rest and lies under its tangent, so with F / v at or a
    little below the plant's slope the model never exceeds the plant's friction (no negative
    damping), and with it no more than 10% below, the model compensates most of it."""
    scene = robot.build_scene("pick_and_place")
    m, d = scene.model, scene.data
    m.opt.gravity[:] = 0
    j = m.jnt_dofadr[m.joint("f_gripper").id]
    f_max = m.dof_frictionloss[j]
    assert FRICTION[7] == f_max == robot.FINGER_FRICTION == 0.8
    speeds, forces = [], []
    for frac in (0.25, 0.5, 0.75):
        mujoco.mj_resetData(m, d)
        d.qpos[:8] = op.HOME_Q
        d.qpos[7] = 0.2
        for _ in range(250):
            d.qfrc_applied[j] = frac * f_max
            mujoco.mj_step(m, d)
            d.qpos[:7], d.qvel[:7] = op.HOME_Q[:7], 0.0
        speeds.append(d.qvel[j])
        forces.append(-d.qfrc_constraint[j])
    np.testing.assert_allclose(forces, np.array([0.25, 0.5, 0.75]) * f_max, rtol=0.01)
    slope = np.polyfit(speeds, forces, 1)[0]  # measured 2.39 N m s/rad
    model_slope = FRICTION[7] / FINGER_FRICTION_VEL
    assert 0.9 * slope <= model_slope <= slope, (slope, model_slope)
    dq = np.linspace(0.0, 2.0, 201)
    plant = np.minimum(f_max, slope * dq)
    assert (FRICTION[7] * np.tanh(dq / FINGER_FRICTION_VEL) <= plant + 1e-9).all()


# ---- bilateral tracking --------------------------------------------------------------------------
@pytest.mark.parametrize("key", [("wiping", (1.0, 1.0)), ("wiping", (0.0, 0.5)), ("pick_and_place", (1.0, 0.0))])
def test_demo_tracks_leader(demos, key):
    ep = demos[key]
    task = key[0]
    assert ep["unstable"] == "" and tasks.check(task, ep) == ""
    s, lead = ep["state"], ep["leader_state"]
    assert s.shape == lead.shape == (len(ep["time_s"]), 24)
    np.testing.assert_allclose(np.diff(ep["time_s"]), DOWNSAMPLE * CONTROL_PERIOD_S, atol=1e-9)
    err = np.abs(s[:, :7] - lead[:, :7])
    assert err.max() < JOINT_ERROR_MAX_RAD, f"leader-follower error {err.max(axis=0)}"


@pytest.mark.parametrize("key", [("wiping", (1.0, 1.0)), ("pick_and_place", (1.0, 0.0))])
def test_finger_holds_its_target_at_the_makers_friction(demos, key):
    """At 0.8 N m the finger pair holds the operator's grip: open before the closing, closed
    while the object is held (from 1.5 s after it is taken to just before it is let go), without
    a stick-slip cycle; the follower's finger follows the leader's throughout."""
    ep = demos[key]
    assert tasks.check(key[0], ep) == ""
    t, q_f, q_l, dq_f = ep["time_s"], ep["state"][:, 7], ep["leader_state"][:, 7], ep["state"][:, 15]
    held = ep["held"].astype(bool)
    close = t[np.argmax(q_l < robot.GRIPPER_OPEN - 0.1)]
    first, last = t[np.argmax(held)], t[len(held) - 1 - np.argmax(held[::-1])]
    open_hold = (t > 0.5) & (t < close - 0.1)
    closed_hold = held & (t > first + 1.5) & (t < last - 0.1)
    assert open_hold.sum() > 25 and closed_hold.sum() > 50
    assert np.abs(q_f[open_hold] - robot.GRIPPER_OPEN).max() < FINGER_HOLD_MAX_RAD
    assert np.abs(q_f[closed_hold] - robot.GRIPPER_CLOSED).max() < FINGER_HOLD_MAX_RAD
    assert np.sqrt(np.mean(dq_f[open_hold | closed_hold] ** 2)) < FINGER_HOLD_DQ_RMS
    assert np.abs(q_f - q_l).max() < FINGER_LF_ERROR_MAX_RAD


@pytest.mark.parametrize("key", [("wiping", (1.0, 1.0)), ("wiping", (0.0, 0.5))])
def test_action_reaction_while_pressing(demos, key):
    ep = demos[key]
    press = ep["contact"] & ep["held"]
    assert press.sum() > 100  # the eraser is on the board most of the demo
    tau_f, tau_l = ep["state"][press, 16:23], ep["leader_state"][press, 16:23]
    assert tau_f[:, 3].mean() < -0.5  # the follower's elbow carries the pressing force
    ratio = np.abs(tau_l + tau_f).sum(axis=1) / np.abs(tau_f).sum(axis=1)
    assert ratio.mean() < ACTION_REACTION_RATIO, f"mean |tau_l + tau_f| / |tau_f| = {ratio.mean():.3f}"
    # joint 4 on its own, and the leader feels the board as the opposite torque
    assert np.abs(tau_l[:, 3] + tau_f[:, 3]).mean() < 0.15 * np.abs(tau_f[:, 3]).mean()
    assert np.corrcoef(tau_l[:, 3], tau_f[:, 3])[0, 1] < -0.9


# ---- follower tracking commanded states (autonomous mode) ------------------------------------------
def replay(task: str, ep: dict) -> dict:
    """Replay a demo's 25 Hz follower states as commands, each held for 20 steps of 2 ms."""
    sim = Simulator(task, with_leader=False)
    states = np.asarray(ep["state"], np.float64)
    sim.reset(states[0, :8], np.asarray(ep["object_pos"][0, :2], np.float64))
    rec, error = Record.empty(), ""
    try:
        for k, cmd in enumerate(states):
            sim.record(rec, k * DOWNSAMPLE * CONTROL_PERIOD_S)
            for _ in range(DOWNSAMPLE):
                sim.step_follow(cmd)
    except Unstable as err:
        error = str(err)
    out = rec.arrays()
    out["unstable"] = error
    return out


@pytest.mark.parametrize("key", [("wiping", (1.0, 1.0)), ("pick_and_place", (1.0, 0.0))])
def test_replayed_demo_succeeds(demos, key):
    task, ep = key[0], demos[key]
    out = replay(task, ep)
    assert tasks.check(task, out) == ""
    # the follower reaches each command by the next sample (40 ms zero-order hold)
    err = np.abs(out["state"][1:, :7] - ep["state"][:-1, :7])
    assert err.max() < REPLAY_ERROR_MAX_RAD, f"replay tracking error {err.max(axis=0)}"
    f_demo, f_replay = tasks.features(task, ep), tasks.features(task, out)
    assert f_replay["temporal"] == pytest.approx(f_demo["temporal"], abs=0.1)
    if task == "wiping":  # the force channel reproduces the pressing (measured within 0.03 N m)
        assert f_replay["physical"] == pytest.approx(f_demo["physical"], abs=0.15)
    else:
        assert f_replay["spatial"] == pytest.approx(f_demo["spatial"], abs=0.02)


# ---- determinism ---------------------------------------------------------------------------------
def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k]) for k in a if isinstance(a[k], np.ndarray)) and a["unstable"] == b["unstable"]


def test_same_seed_same_demo_different_seed_different():
    sim = Simulator("pick_and_place", with_leader=True)
    a = run_demo(sim, (1.0, 0.5), np.random.default_rng([0, 0, 5]))
    b = run_demo(sim, (1.0, 0.5), np.random.default_rng([0, 0, 6]))  # the same simulator, reused
    c = run_demo(Simulator("pick_and_place", with_leader=True), (1.0, 0.5), np.random.default_rng([0, 0, 5]))
    d = run_demo(sim, (1.0, 0.5), np.random.default_rng([0, 0, 5]))  # reset leaves nothing behind
    assert _same(a, c) and _same(a, d)
    assert not np.array_equal(a["variation"], b["variation"])
    assert a["state"].shape != b["state"].shape or not np.array_equal(a["state"], b["state"])
