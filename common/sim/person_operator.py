"""A person at the leader: keys move a hand target, and the person's arm pulls the leader to it.

The person's arm is the scripted operator's (common/sim/scripted_operator.py Operator, HandGains):
the same Cartesian spring-damper on the leader's grasp point, the same spring that keeps the
hand pointing down, the same weak posture spring and the same grip law. Only the target differs:
the scripted operator's follows a Plan, this one (KeyTarget) follows the person's keys. Nothing
here pushes down by itself: to press, the person moves the target below the surface, and the arm
spring's stretch is the press (HandGains.k_pos = 400 N/m: 1 cm below = 4 N). The follower, coupled
by the 4-channel controller, stops on the board or the table, and so does the leader: the person
feels (and the overlay shows) the leader resist. KeyTarget.hold_at lets the viewer's mouse
perturbation of the leader's hand move the target with it (scripts/demonstrate.py).

Choices (common/paper.py CHOICES["person_operator"]): the jog speed, the length of one key press,
the workspace box the target stays in, and that the wrist key turns the posture spring's target of
joint 7.
"""

from __future__ import annotations

import numpy as np

from common.sim import robot
from common.sim.scripted_operator import HOME_Q, HandGains, Operator
from common.sim.simulator import Simulator

JOG_SPEED_M_S = 0.10  # the target's speed along an axis while a key is held
TAP_S = 0.2  # one key press of the live viewer moves the target as a key held this long (2 cm)
WRIST_SPEED_RAD_S = 1.0  # joint 7's posture target turns this fast while a wrist key is held
WRIST_LIMIT_RAD = 1.5
# The box the target stays in (follower coordinates, m): in front of the base, over the table,
# down to 3 cm under the board or table top (a 12 N press at the arm spring's 400 N/m).
WORKSPACE = (np.array([0.10, -0.35, -0.03]), np.array([0.45, 0.35, 0.30]))
# Jog directions in the robot's frame (x forward from the base, y to the robot's left, z up):
# the names the key script uses, and the axis and sign each moves.
JOGS = {"forward": (0, 1.0), "back": (0, -1.0), "left": (1, 1.0), "right": (1, -1.0),
        "up": (2, 1.0), "down": (2, -1.0)}


class KeyTarget:
    """The person's hand target (follower coordinates): a goal the keys move, and the target,
    which follows the goal at speed_m_s along each axis. What an Operator reads as its plan
    (at(t) -> position, velocity, gripper target, pressing force)."""

    def __init__(self, p0: np.ndarray, speed_m_s: float = JOG_SPEED_M_S):
        self.p = np.asarray(p0, float).copy()
        self.goal = self.p.copy()
        self.v = np.zeros(3)
        self.speed_m_s = speed_m_s
        self.gripper = robot.GRIPPER_OPEN
        self.wrist_rad, self.wrist_goal_rad = 0.0, 0.0
        self._t = 0.0

    def jog(self, name: str, seconds: float = TAP_S) -> None:
        """As if the key `name` (JOGS, or 'wrist+' / 'wrist-') were held for `seconds`: the goal
        moves speed * seconds and the target follows: presses on one axis add up (opposite ones
        cancel), moves on different axes run together."""
        if name in ("wrist+", "wrist-"):
            step = WRIST_SPEED_RAD_S * seconds * (1 if name == "wrist+" else -1)
            self.wrist_goal_rad = float(np.clip(self.wrist_goal_rad + step, -WRIST_LIMIT_RAD, WRIST_LIMIT_RAD))
            return
        axis, sign = JOGS[name]
        self.goal[axis] += sign * self.speed_m_s * seconds
        np.clip(self.goal, *WORKSPACE, out=self.goal)

    def toggle_grip(self) -> None:
        self.gripper = robot.GRIPPER_CLOSED if self.gripper == robot.GRIPPER_OPEN else robot.GRIPPER_OPEN

    def hold_at(self, p: np.ndarray) -> None:
        """Put the target and its goal at p (the hand, while the mouse moves it): no pull back."""
        self.p[:] = p
        np.clip(self.p, *WORKSPACE, out=self.p)
        self.goal[:] = self.p
        self.v[:] = 0.0

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(target position, target velocity, gripper target, pressing force = 0) at time t."""
        dt = t - self._t
        if dt > 0:
            step = np.clip(self.goal - self.p, -self.speed_m_s * dt, self.speed_m_s * dt)
            self.p += step
            self.v = step / dt
            w = np.clip(self.wrist_goal_rad - self.wrist_rad, -WRIST_SPEED_RAD_S * dt, WRIST_SPEED_RAD_S * dt)
            self.wrist_rad += float(w)
            self._t = t
        return self.p, self.v, self.gripper, 0.0

    @property
    def moving(self) -> bool:
        return bool(np.any(np.abs(self.goal - self.p) > 1e-9))


class PersonHand(Operator):
    """The scripted operator's arm (the same torque law, HandGains) pulling the leader to a
    KeyTarget; the wrist keys turn the posture spring's target of joint 7."""

    def __init__(self, sim: Simulator, target: KeyTarget, gains: HandGains = HandGains()):
        super().__init__(sim, target, gains)
        self.target = target

    def torque(self, t: float) -> np.ndarray:
        self.posture[6] = HOME_Q[6] + self.target.wrist_rad
        return super().torque(t)

    def leader_hand(self) -> np.ndarray:
        """The leader's grasp point in follower coordinates (m)."""
        return self.site_pos - self.offset

    def push_n(self) -> np.ndarray:
        """The arm spring's pull on the leader's hand now, without damping (N): the press the
        person gives, when the target is below the surface."""
        return self.g.k_pos * (self.target.p - self.leader_hand())
