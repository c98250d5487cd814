"""Acceleration control with disturbance and reaction-force observers, and the 4-channel law.

Every robot (leader or follower) is under acceleration control: its motor torque is
`tau_m = J_n * ddq_ref + tau_dis_hat`, where the disturbance observer (DOB) estimates everything
that is not the nominal inertia `J_n` times the acceleration, and the reaction-force observer
(RFOB) estimates the torque the robot exerts on its environment, `tau_res` (the DOB's estimate
minus the modelled gravity, Coriolis and friction). Both observers use the pseudo-derivative form
with a first-order low-pass filter of cutoff `g` (rad/s), so no acceleration is measured.

The 4-channel bilateral law (docs/DESIGN.md, "Four-channel bilateral control") couples the two:
`ddq_ref = Kp/2 (q_other - q) + Kd/2 (dq_other - dq)` and
`tau_m = J_n ddq_ref - Kf/2 (tau_res_other + tau_res) + tau_dis_hat`,
which drives `q_l - q_f -> 0` and `tau_l + tau_f -> 0`. In autonomous operation the model's
predicted state `(q, dq, tau)` takes the leader's place: `q_other = q_cmd`, `tau_res_other = -tau_cmd`.
All joint arrays are stacked follower first (joints 1..8), then leader (joints 1..8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.paper import CONTROL_PERIOD_S
from common.sim.robot import EFFORTS, FINGER_FRICTION, JOINT_FRICTION


@dataclass(frozen=True)
class Gains:
    """Gains of the 4-channel controller (the same in collection and in autonomous rollouts)."""
    kp: float = 900.0  # position gain, 1/s^2 (applied as Kp/2 per the 4-channel law)
    kd: float = 60.0  # velocity gain, 1/s
    kf: float = 1.0  # force gain (dimensionless)
    g_dob: float = 150.0  # DOB cutoff, rad/s
    g_rfob: float = 150.0  # RFOB cutoff, rad/s


FRICTION = np.array([JOINT_FRICTION] * 7 + [FINGER_FRICTION])
# The friction model F tanh(dq / v) that the RFOB subtracts (and so the 4-channel force channel
# adds back to the motors), per joint. It must not exceed the plant's real friction at any speed,
# else the pair is over-compensated: net negative damping, and the finger runs to its limits
# against the operator's grip (paper.CHOICES["finger_friction"]). Arm joints: v = 0.02 rad/s.
# Finger: identified like a real joint's, from a constant-torque creep test of the plant's finger
# (tests/sim/test_sim.py): it creeps at dq = tau / 2.39 N m s/rad below 0.8 N m, so the model's slope
# at rest, F / v, is set just under that: v = 0.35 rad/s (2.29 N m s/rad, 96% of the plant's).
ARM_FRICTION_VEL = 0.02  # rad/s
FINGER_FRICTION_VEL = 0.35  # rad/s
FRICTION_VEL = np.array([ARM_FRICTION_VEL] * 7 + [FINGER_FRICTION_VEL])
SWAP = np.r_[8:16, 0:8]  # follower <-> leader


def leader_as_command(leader_state: np.ndarray) -> np.ndarray:
    """A recorded leader state [q, dq, tau_res] (T, 24) as the follower's command [q, dq, tau]:
    the follower law reads tau_res_other = -tau_cmd, so the leader's torque enters negated."""
    leader_state = np.asarray(leader_state)
    return np.concatenate([leader_state[:, :16], -leader_state[:, 16:]], axis=1)


def _block(buffer: str, k: int) -> property:
    """Block k (of n joints) of one of the Controller's step buffers, as a property."""
    def get(self):
        return getattr(self, buffer)[k * self.n:(k + 1) * self.n]

    def put(self, value):
        getattr(self, buffer)[k * self.n:(k + 1) * self.n] = value
    return property(get, put)


class Controller:
    """Acceleration control with DOB and RFOB under the 4-channel law (or, with `n_arms=1`, the
    follower tracking a commanded state), for 8 joints per arm.

    `law` is the readable statement of one control period. It is linear in its inputs, so the
    constructor evaluates it on the unit vectors once and `step` applies the resulting matrix:
    one matrix-vector product per 2 ms instead of some thirty small numpy calls (the collector's
    real-time factor depends on it). The only nonlinear parts, the RFOB's friction model and the
    effort limits, stay outside the matrix. tests/sim/test_sim.py checks `step` against `law`.
    """

    def __init__(self, nominal_inertia: np.ndarray, gains: Gains, n_arms: int,
                 dt: float = CONTROL_PERIOD_S):
        self.jn = np.asarray(nominal_inertia, dtype=float)
        self.gains, self.dt, self.n_arms = gains, dt, n_arms
        self.n = 8 * n_arms
        assert len(self.jn) == self.n and gains.g_dob == gains.g_rfob
        self.friction = np.tile(FRICTION, n_arms)
        self.inv_friction_vel = np.tile(1.0 / FRICTION_VEL, n_arms)
        self.effort = np.tile(EFFORTS, n_arms)
        self.neg_effort = -self.effort
        n_in = 6 * self.n + (24 if n_arms == 1 else 0)
        basis = np.eye(n_in)
        self.matrix = np.stack([np.concatenate(self.law(*self._split(col))) for col in basis], axis=1)
        # step() works in place on two preallocated vectors (no temporaries in the 2 ms loop):
        # x = [q, dq, y_dob, b_f, tau_m, model torque, (cmd)] is what the matrix multiplies, and
        # out = [y_dob', b_f', tau_res, tau_motor] what it returns. The controller's state
        # (y_dob, b_f, tau_m) lives in x and tau_res in out; the properties below are views.
        self._x = np.zeros(n_in)
        self._out = np.zeros(4 * self.n)
        self._tmp = np.zeros(self.n)
        self.reset(np.zeros(self.n))

    def _split(self, x: np.ndarray):
        n = self.n
        parts = [x[i * n:(i + 1) * n] for i in range(len(x) // n)]
        q, dq, y_dob, b_f, tau_m, bias_fric = parts[:6]
        cmd = np.concatenate(parts[6:]) if self.n_arms == 1 else None
        return q, dq, y_dob, b_f, tau_m, bias_fric, cmd

    def law(self, q, dq, y_dob, b_f, tau_m, bias_fric, cmd):
        """One control period. Returns (y_dob', b_f', tau_res, tau_motor before clipping).

        q, dq: measured joints; y_dob: the DOB's filter state; b_f: the low-passed model torque
        (gravity + Coriolis + friction); tau_m: last motor torque; bias_fric: model torque now;
        cmd: [q, dq, tau] of the commanded state (follower-only mode)."""
        g, a = self.gains, self.gains.g_dob * self.dt
        pd = g.g_dob * self.jn * dq  # pseudo-derivative: g J_n dq
        # DOB: tau_dis = LPF(tau_m - J_n ddq) = LPF(tau_m + g J_n dq) - g J_n dq
        y_dob = y_dob + a * (tau_m + pd - y_dob)
        tau_dis = y_dob - pd
        # RFOB (same cutoff): the disturbance minus the low-passed model torque = the torque the
        # robot exerts on its environment.
        b_f = b_f + a * (bias_fric - b_f)
        tau_res = tau_dis - b_f
        if self.n_arms == 2:  # 4-channel law: position tracking and action-reaction
            ddq_ref = 0.5 * g.kp * (q[SWAP] - q) + 0.5 * g.kd * (dq[SWAP] - dq)
            force = -0.5 * g.kf * (tau_res[SWAP] + tau_res)
        else:  # the model's predicted state in the leader's place: tau_res_other = -tau_cmd
            q_c, dq_c, tau_c = cmd[:8], cmd[8:16], cmd[16:24]
            ddq_ref = 0.5 * g.kp * (q_c - q) + 0.5 * g.kd * (dq_c - dq)
            force = 0.5 * g.kf * (tau_c - tau_res)
        tau_motor = self.jn * ddq_ref + force + tau_dis
        return y_dob, b_f, tau_res, tau_motor

    # The controller's state: views of the step's buffers (assigning copies in).
    y_dob = _block("_x", 2)
    b_f = _block("_x", 3)
    tau_m = _block("_x", 4)
    tau_res = _block("_out", 2)

    def reset(self, dq: np.ndarray, bias: np.ndarray | None = None) -> None:
        """Start at rest: disturbance = model torque, reaction = 0."""
        b = np.zeros(self.n) if bias is None else np.asarray(bias, float)
        self.y_dob = b + self.gains.g_dob * self.jn * dq
        self.b_f = b
        self.tau_m = b
        self.tau_res = 0.0

    def model_torque(self, dq: np.ndarray, bias: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Gravity + Coriolis (MuJoCo's qfrc_bias) plus a smoothed Coulomb friction model:
        bias + friction * tanh(dq / FRICTION_VEL), written into out when given."""
        t = np.multiply(dq, self.inv_friction_vel, out=self._tmp)
        np.tanh(t, out=t)
        np.multiply(self.friction, t, out=t)
        return np.add(bias, t, out=out)

    def step(self, q, dq, bias, cmd=None) -> np.ndarray:
        """Advance one period; returns the clipped motor torque (a view: copy it to keep it;
        tau_res is kept on self)."""
        n, x, out = self.n, self._x, self._out
        x[:n] = q
        x[n:2 * n] = dq
        self.model_torque(dq, bias, out=x[5 * n:6 * n])
        if cmd is not None:
            x[6 * n:] = cmd
        np.matmul(self.matrix, x, out=out)
        x[2 * n:4 * n] = out[:2 * n]  # y_dob, b_f for the next period
        u = out[3 * n:]
        np.minimum(u, self.effort, out=u)
        np.maximum(u, self.neg_effort, out=u)
        x[4 * n:5 * n] = u  # tau_m
        return u
