"""Simulation loops: a bilateral demonstration (whatever pushes the leader -> leader <-> follower)
and the follower tracking commanded states (autonomous rollouts). Both record at the learning rate
(every 20th 2 ms step) the follower state s = [q, dq, tau_res] and what the success checks need.

The simulator does not know who drives it: a demonstration takes a `Push`, the torque on the
leader's joints at time t (common/sim/scripted_operator.py builds one from its plan and runs the
demonstrations, run_demo)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from common.sim import robot
from common.sim.bilateral import Controller, Gains
from common.paper import CONTROL_PERIOD_S, DOWNSAMPLE

HUMAN_UPDATE_STEPS = 5  # the operator's hand updates its push every 10 ms (human bandwidth)
UNSTABLE_QVEL = 60.0  # rad/s; beyond this (or NaN) the simulation has gone unstable
# MuJoCo resets the state itself on NaN/inf controls, positions, velocities or accelerations and
# counts a warning; any of these also marks the rollout unstable.
BAD_STATE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
             mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL)
# What drives the leader in a bilateral demonstration: the torque (8,) on the leader's joints at
# time t (s), asked for every HUMAN_UPDATE_STEPS steps and applied until the next ask.
Push = Callable[[float], np.ndarray]


class Unstable(Exception):
    """The simulation diverged."""


@dataclass
class Record:
    """What one episode records at 25 Hz (T samples)."""
    time_s: list
    state: list  # follower [q(8), dq(8), tau(8)]
    leader: list  # leader [q, dq, tau] (collection only)
    object_pos: list
    held: list
    contact: list  # held object touching the board (wiping) or the table (pick-and-place)
    hand_pos: list
    grasp_gap: list  # object grasp point - hand grasp site, in the hand's frame (x = jaw axis)

    @staticmethod
    def empty() -> "Record":
        return Record([], [], [], [], [], [], [], [])

    def arrays(self) -> dict:
        out = {
            "time_s": np.asarray(self.time_s, np.float64),
            "state": np.asarray(self.state, np.float32).reshape(-1, 24),
            "object_pos": np.asarray(self.object_pos, np.float32).reshape(-1, 3),
            "held": np.asarray(self.held, bool),
            "contact": np.asarray(self.contact, bool),
            "hand_pos": np.asarray(self.hand_pos, np.float32).reshape(-1, 3),
            "grasp_gap": np.asarray(self.grasp_gap, np.float32).reshape(-1, 3),
        }
        if self.leader:
            out["leader_state"] = np.asarray(self.leader, np.float32).reshape(-1, 24)
        return out


class Simulator:
    """One task scene with the follower (and the leader for bilateral collection)."""

    def __init__(self, task: str, with_leader: bool, gains: Gains = Gains()):
        self.task = task
        self.scene = robot.build_scene(task, with_leader)
        self.m, self.d = self.scene.model, self.scene.data
        self.gains = gains
        self.grasp = robot.Grasp(self.scene)
        self.n = 8 * self.scene.n_arms
        self.qadr, self.dadr = self.scene.qadr, self.scene.dadr
        # The arms come first in the tree, so their joints are qpos[:n] and qvel[:n]: slices
        # instead of index arrays keep the 2 ms loop cheap.
        assert (self.qadr == np.arange(self.n)).all() and (self.dadr == np.arange(self.n)).all()
        # Views of the arms' slices of MjData, made once (MjData's buffers never move): the
        # 2 ms loop then does no attribute lookups or slicing.
        self.q_arms, self.dq_arms = self.d.qpos[:self.n], self.d.qvel[:self.n]
        self.bias_arms, self.ctrl_arms = self.d.qfrc_bias[:self.n], self.d.ctrl[:self.n]
        self.leader_push = self.d.qfrc_applied[8:16] if self.n == 16 else None  # operator -> leader
        self.jn = self._nominal_inertia()
        self.ctrl = Controller(self.jn, gains, self.scene.n_arms)
        self.contact_geom = self.scene.board_geom if task == "wiping" else self.m.geom("table").id
        self.object_body = self.m.body("object").id
        self.step_count = 0

    def _nominal_inertia(self) -> np.ndarray:
        """J_n: the diagonal of the joint-space inertia at the home pose (with armature)."""
        self.d.qpos[self.qadr] = np.tile(robot.HOME_Q, self.scene.n_arms)
        mujoco.mj_forward(self.m, self.d)
        full = np.zeros((self.m.nv, self.m.nv))
        mujoco.mj_fullM(self.m, self.d, full)
        return np.diag(full)[self.dadr].copy()

    def reset(self, q_follower: np.ndarray, object_xy: np.ndarray) -> None:
        m, d = self.m, self.d
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = np.tile(q_follower, self.scene.n_arms)
        oq = self.scene.obj_qadr
        d.qpos[oq:oq + 2] = object_xy
        d.qpos[oq + 2] = m.qpos0[oq + 2]
        self.grasp.reset()
        mujoco.mj_forward(m, d)
        self.ctrl.reset(np.zeros(self.n), d.qfrc_bias[: self.n].copy())
        self.step_count = 0

    # ---- measurements -------------------------------------------------------------------------
    def object_contact(self) -> bool:
        """Is the object touching the board (wiping) or the table (pick-and-place)?"""
        pairs = self.d.contact.geom[: self.d.ncon]
        obj, other = self.scene.object_geom, self.contact_geom
        return bool((((pairs[:, 0] == obj) & (pairs[:, 1] == other))
                     | ((pairs[:, 0] == other) & (pairs[:, 1] == obj))).any())

    def record(self, rec: Record, t: float) -> None:
        d, n = self.d, self.n
        q, dq, tau = d.qpos[:n], d.qvel[:n], self.ctrl.tau_res
        rec.time_s.append(t)
        rec.state.append(np.concatenate([q[:8], dq[:8], tau[:8]]))
        if n == 16:
            rec.leader.append(np.concatenate([q[8:], dq[8:], tau[8:]]))
        rec.object_pos.append(d.xpos[self.object_body].copy())
        rec.held.append(self.grasp.held)
        rec.contact.append(self.object_contact())
        hand = d.site_xpos[self.scene.grasp_site]
        rec.hand_pos.append(hand.copy())
        rot = d.site_xmat[self.scene.grasp_site].reshape(3, 3)
        rec.grasp_gap.append(rot.T @ (d.site_xpos[self.scene.object_site] - hand))

    # ---- one 2 ms control step ----------------------------------------------------------------
    def _step(self, cmd: np.ndarray | None) -> None:
        q = self.q_arms
        self.ctrl_arms[:] = self.ctrl.step(q, self.dq_arms, self.bias_arms, cmd)
        self.grasp.update(q[7])
        mujoco.mj_step(self.m, self.d)
        self.step_count += 1
        if self.step_count % DOWNSAMPLE == 0:
            d = self.d
            if not (np.abs(d.qvel).max() < UNSTABLE_QVEL) or any(d.warning[w].number for w in BAD_STATE):
                raise Unstable(f"simulation unstable at t={self.step_count * CONTROL_PERIOD_S:.2f}s")

    def step_bilateral(self, tau_human: np.ndarray | None = None) -> None:
        """One 2 ms step of the 4-channel pair; tau_human, when given, is the operator's new
        torque on the leader's joints (it stays applied until the next one)."""
        if tau_human is not None:
            self.leader_push[:] = tau_human
        self._step(None)

    def step_follow(self, cmd: np.ndarray) -> None:
        """One 2 ms step of the follower tracking a commanded state cmd = [q, dq, tau] (24,)."""
        self._step(cmd)


def hand_position(sim: Simulator, q: np.ndarray) -> np.ndarray:
    """Forward kinematics of the follower's grasp point for joint angles q (restores nothing)."""
    sim.d.qpos[sim.qadr[:8]] = q
    mujoco.mj_kinematics(sim.m, sim.d)
    return sim.d.site_xpos[sim.scene.grasp_site].copy()


def run_bilateral(sim: Simulator, push: Push, duration_s: float,
                  on_record: Callable[[], None] | None = None) -> tuple[Record, str]:
    """Run the bilateral pair from its current state for duration_s with the leader pushed by
    push(t); returns the record and why it stopped early ('' if it ran through: Unstable ends
    it). on_record, when given, is called after each recorded sample (the driver logs its own)."""
    rec, error = Record.empty(), ""
    n_steps = int(round(duration_s / CONTROL_PERIOD_S))
    try:
        for k in range(n_steps):
            t = k * CONTROL_PERIOD_S
            if k % DOWNSAMPLE == 0:
                sim.record(rec, t)
                if on_record is not None:
                    on_record()
            sim.step_bilateral(push(t) if k % HUMAN_UPDATE_STEPS == 0 else None)
    except Unstable as err:
        error = str(err)
    return rec, error
