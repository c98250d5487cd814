"""The scripted operator: a task plan in Cartesian space that a simulated hand pushes the leader along.

The operator acts only on the leader, as a person does: a Cartesian spring-damper pulls the
leader's grasp point along the plan, another keeps the hand pointing down, a weak joint spring
keeps the elbow posture, and while wiping the operator pushes down on the leader with the
pressing force of the physical level. The follower's force on the board comes out of the
bilateral coupling. Directive levels (0, 0.5, 1) set the wiping period and pressing force, or
the pick-and-place speed and placement area; each demonstration draws its own timing,
amplitude, force and start-pose variations from the generator it is given.

How a person demonstrates beyond the plan (Habits, issue 23; values and reasons in common/paper.py
CHOICES["operator_habits"]): a settle, in which the hand comes to rest over the object for a
random dwell before the finger closes and before it opens; corrective noise on the hand's target,
which the operator's arm then corrects, fading to zero near contact so that grasps and placements
stay clean; phase durations that vary independently of each other, and hesitations before a
free-space phase. All are off in Habits() (the clean scripted operator of the committed runs);
01_collect.py collects with PERSON_HABITS unless its flags say otherwise.

Calibration: the level -> period/force/time maps below were set so that the reference trials
reproduce the paper's reference lines (common/paper.py REFERENCE_LINES) within about 15%.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from common.sim import robot
from common.sim.simulator import Simulator, hand_position, run_bilateral

HOME_Q = robot.HOME_Q  # demonstrations start here (plus Variation.start_dq)

# Wiping: period of one back-and-forth cycle (s) for temporal levels slow/moderate/fast, and the
# downward pressing force (N) for physical levels weak/moderate/strong. Linear in the level.
WIPE_PERIOD_S = (4.2, 1.95)  # level 0 -> level 1; three cycles: 12.6 s .. 5.9 s (calibrated)
PRESS_FORCE_N = (6.0, 12.7)  # level 0 -> level 1 (calibrated to the physical reference line)
WIPE_AMPLITUDE_M = 0.09
WIPE_CYCLES = 3.6  # a little over three so that three full cycles can be measured
# Pick-and-place: time from motion start to placing for temporal levels slow -> fast (s).
PLACE_TIME_S = (17.7, 9.7)
# The object's start position varies by up to this much (m) along x and y around its nominal
# place, in demos and rollouts alike, as when a person puts it down by hand. The proprioceptive
# policy cannot see it (common/paper.py CHOICES["object_offset"]); the rollouts also run one
# matched set at zero offset to show what it costs (04_rollout.py, tables/offset_cost.md).
OBJECT_OFFSET_M = 0.01

GRASP_HEIGHT_ERASER = robot.BOARD_TOP + 2 * robot.ERASER_HALF[2]
GRASP_HEIGHT_BLOCK = 2 * robot.BLOCK_HALF[2] - 0.015
APPROACH_HEIGHT = 0.10
CARRY_HEIGHT = 0.12


def _lerp(lo_hi: tuple[float, float], level: float) -> float:
    return lo_hi[0] + (lo_hi[1] - lo_hi[0]) * level


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)


@dataclass
class Segment:
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    gripper: float  # finger angle target during the segment
    press_n: float = 0.0  # downward pushing force (N)
    wipe: tuple | None = None  # (amplitude, period, cycles) for a lateral sine around p0


@dataclass
class Plan:
    """A piecewise task plan for the operator's hand (follower coordinates)."""
    segments: list = field(default_factory=list)
    duration_s: float = 0.0
    levels: tuple = (0.5, 0.5)
    # Times (t0, t1) in which the hand is at or near contact (grasping, placing, wiping): the
    # corrective noise is zero there and fades in over Habits.noise_fade_s around them.
    quiet: list = field(default_factory=list)
    _current: int = 0  # index of the segment the last query fell in

    def add(self, duration: float, p1, gripper: float, **kw) -> None:
        t0 = self.duration_s
        p0 = self.segments[-1].p1 if self.segments else np.asarray(p1, float)
        self.segments.append(Segment(t0, t0 + duration, np.asarray(p0, float), np.asarray(p1, float),
                                     gripper, **kw))
        self.duration_s = t0 + duration

    def hold(self, duration: float, gripper: float) -> None:
        """Stay where the last segment ended (a settle or a hesitation)."""
        if duration > 0:
            self.add(duration, self.segments[-1].p1, gripper)

    def quiet_from(self, t0: float, t1: float | None = None) -> None:
        """Mark [t0, t1] (t1 = the plan's end) as contact, where no corrective noise acts."""
        self.quiet.append((t0, np.inf if t1 is None else t1))

    def noise_scale(self, t: float, fade_s: float) -> float:
        """1 far from contact, 0 inside a quiet interval, linear over fade_s between."""
        gap = min((max(t0 - t, t - t1, 0.0) for t0, t1 in self.quiet), default=np.inf)
        return 1.0 if fade_s <= 0 else float(min(gap / fade_s, 1.0))

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(target position, target velocity, gripper target, pressing force) at time t."""
        seg = self.segments[-1]
        for s in self.segments[self._current:]:  # time only moves forward: resume the search
            if t < s.t1:
                seg = s
                break
            self._current += 1
        else:
            self._current = len(self.segments) - 1
        if seg.wipe is not None:
            amp, period, _ = seg.wipe
            tau = t - seg.t0
            # Ramp the amplitude in over half a cycle so the hand starts at rest.
            ramp = min(tau / (0.5 * period), 1.0)
            w = 2 * np.pi / period
            p = seg.p0.copy()
            p[1] += amp * ramp * np.sin(w * tau)
            v = np.zeros(3)
            v[1] = amp * ramp * w * np.cos(w * tau)
            press = seg.press_n * min(tau / 0.3, 1.0)
            return p, v, seg.gripper, press
        dur = seg.t1 - seg.t0
        s = (t - seg.t0) / dur
        a = min_jerk(s)
        p = seg.p0 + (seg.p1 - seg.p0) * a
        eps = 1e-3
        v = (seg.p1 - seg.p0) * (min_jerk(s + eps / dur) - a) / eps if 0 <= s < 1 else np.zeros(3)
        return p, v, seg.gripper, seg.press_n


# A demonstration's natural variability: the standard deviations of its overall timing, amplitude
# and force factors (each drawn around 1).
TIMING_SD, AMPLITUDE_SD, FORCE_SD = 0.03, 0.06, 0.04


@dataclass
class Variation:
    """Natural variability of one demonstration."""
    timing: float = 1.0  # multiplies durations
    amplitude: float = 1.0
    force: float = 1.0
    object_dxy: tuple = (0.0, 0.0)
    start_dq: np.ndarray = field(default_factory=lambda: np.zeros(8))

    @staticmethod
    def draw(rng: np.random.Generator) -> "Variation":
        return Variation(timing=float(rng.normal(1.0, TIMING_SD)), amplitude=float(rng.normal(1.0, AMPLITUDE_SD)),
                         force=float(rng.normal(1.0, FORCE_SD)),
                         object_dxy=tuple(rng.uniform(-OBJECT_OFFSET_M, OBJECT_OFFSET_M, size=2)),
                         start_dq=np.concatenate([rng.uniform(-0.03, 0.03, size=7), [0.0]]))


@dataclass(frozen=True)
class Habits:
    """How the simulated person demonstrates beyond the plan; Habits() is the clean scripted
    operator (every habit off). The values a person shows, and why, are in
    common/paper.py CHOICES["operator_habits"] (PERSON_HABITS)."""
    settle_s: tuple = (0.0, 0.0)
    """dwell (s, uniform in [lo, hi]) with the hand at rest over the object before the finger
    closes and before it opens"""
    noise_m: float = 0.0
    """std (m) of the corrective noise on the hand's target, per axis"""
    noise_tau_s: float = 0.5
    """correlation time (s) of that noise (an Ornstein-Uhlenbeck process)"""
    noise_fade_s: float = 1.0
    """the noise fades to zero over this time before contact and back in after it"""
    phase_jitter: float = 0.0
    """std of each phase's own log duration factor (the phases then share the level's time)"""
    hesitation_p: float = 0.0
    """probability of a hesitation before each free-space phase (reach, carry)"""
    hesitation_s: tuple = (0.2, 0.6)
    """duration (s, uniform) of a hesitation"""

    @property
    def any(self) -> bool:
        return bool(self.settle_s[1] > 0 or self.noise_m > 0 or self.phase_jitter > 0
                    or self.hesitation_p > 0)


# A person's habits, the candidate default of the study (values and reasons in common/paper.py
# CHOICES["operator_habits"]).
PERSON_HABITS = Habits(settle_s=(0.2, 0.6), noise_m=0.01, noise_tau_s=0.5, noise_fade_s=1.0,
                       phase_jitter=0.15, hesitation_p=0.25, hesitation_s=(0.2, 0.6))


@dataclass
class Draws:
    """One demonstration's draws of the habits (all zero for Habits())."""
    settle_close: float = 0.0
    settle_open: float = 0.0
    hesitate: tuple = (0.0, 0.0)  # before the reach, before the carry
    phase_factors: np.ndarray = field(default_factory=lambda: np.ones(6))

    @staticmethod
    def draw(habits: Habits, rng: np.random.Generator) -> "Draws":
        """Drawn after Variation.draw from the same generator, so a demo's Variation (and every
        rollout's initial conditions, drawn by Variation alone) is the same with habits or without."""
        if not habits.any:
            return Draws()
        # The same numbers are drawn whichever habits are on, so a habit switched off leaves the
        # others' draws (and the noise that follows them) as they were.
        settle = rng.uniform(*habits.settle_s, size=2)
        hesitating = rng.random(2) < habits.hesitation_p
        hes = np.where(hesitating, rng.uniform(*habits.hesitation_s, size=2), 0.0)
        factors = np.exp(rng.normal(0.0, habits.phase_jitter, size=6))
        return Draws(float(settle[0]), float(settle[1]), tuple(float(h) for h in hes), factors)


def wiping_plan(physical: float, temporal: float, var: Variation, start_p: np.ndarray,
                eraser_xy: np.ndarray, draws: Draws = Draws()) -> Plan:
    plan = Plan(levels=(physical, temporal))
    above = np.array([eraser_xy[0], eraser_xy[1], APPROACH_HEIGHT])
    grasp = np.array([eraser_xy[0], eraser_xy[1], GRASP_HEIGHT_ERASER])
    k = var.timing
    f = draws.phase_factors
    plan.add(0.01, start_p, robot.GRIPPER_OPEN)
    plan.hold(draws.hesitate[0], robot.GRIPPER_OPEN)
    plan.add(1.2 * k * f[0], above, robot.GRIPPER_OPEN)
    plan.add(0.9 * k * f[1], grasp, robot.GRIPPER_OPEN)
    plan.quiet_from(plan.duration_s)  # on the eraser from here to the end: no noise
    plan.hold(draws.settle_close, robot.GRIPPER_OPEN)
    plan.add(0.5 * k, grasp, robot.GRIPPER_CLOSED)
    period = _lerp(WIPE_PERIOD_S, temporal) * k
    press = _lerp(PRESS_FORCE_N, physical) * var.force
    plan.add(WIPE_CYCLES * period + 0.25 * period, grasp, robot.GRIPPER_CLOSED, press_n=press,
             wipe=(WIPE_AMPLITUDE_M * var.amplitude, period, WIPE_CYCLES))
    return plan


def pick_and_place_plan(temporal: float, spatial: float, var: Variation, start_p: np.ndarray,
                        block_xy: np.ndarray, draws: Draws = Draws()) -> Plan:
    plan = Plan(levels=(temporal, spatial))
    total = _lerp(PLACE_TIME_S, temporal) * var.timing
    px, py = robot.place_xy(spatial)
    # Fractions of the time to placing spent in each phase (reach, descend, close, lift, carry,
    # lower); the remainder of the episode opens the hand and retreats. The temporal level sets
    # the time to placing: settles and hesitations are part of it, and each phase's own factor
    # (Habits.phase_jitter) only shares that time out differently.
    frac = np.array([0.22, 0.12, 0.08, 0.10, 0.30, 0.18]) * draws.phase_factors
    pauses = draws.settle_close + draws.settle_open + sum(draws.hesitate)
    d = frac / frac.sum() * max(total - pauses, 0.5 * total)
    above = np.array([block_xy[0], block_xy[1], APPROACH_HEIGHT])
    grasp = np.array([block_xy[0], block_xy[1], GRASP_HEIGHT_BLOCK])
    lift = np.array([block_xy[0], block_xy[1], CARRY_HEIGHT])
    over = np.array([px, py, CARRY_HEIGHT])
    down = np.array([px, py, GRASP_HEIGHT_BLOCK + 0.002])
    plan.add(0.01, start_p, robot.GRIPPER_OPEN)
    plan.hold(draws.hesitate[0], robot.GRIPPER_OPEN)
    plan.add(d[0], above, robot.GRIPPER_OPEN)
    plan.add(d[1], grasp, robot.GRIPPER_OPEN)
    t_grasp = plan.duration_s
    plan.hold(draws.settle_close, robot.GRIPPER_OPEN)
    plan.add(d[2], grasp, robot.GRIPPER_CLOSED)
    plan.quiet_from(t_grasp, plan.duration_s)  # settling and closing on the block: no noise
    plan.add(d[3], lift, robot.GRIPPER_CLOSED)
    plan.hold(draws.hesitate[1], robot.GRIPPER_CLOSED)
    plan.add(d[4], over, robot.GRIPPER_CLOSED)
    plan.add(d[5], down, robot.GRIPPER_CLOSED)
    plan.quiet_from(plan.duration_s)  # placing, opening and the retreat: no noise
    plan.hold(draws.settle_open, robot.GRIPPER_CLOSED)
    plan.add(0.6, down, robot.GRIPPER_OPEN)
    plan.add(1.0, over, robot.GRIPPER_OPEN)
    return plan


@dataclass(frozen=True)
class HandGains:
    """The simulated operator's arm: stiffness and damping of the hand that holds the leader."""
    k_pos: float = 400.0  # N/m
    d_pos: float = 35.0  # N s/m
    k_rot: float = 3.0  # N m/rad, keeps the hand pointing down
    d_rot: float = 0.15
    k_posture: float = 0.6  # N m/rad, weak joint spring towards HOME_Q (redundancy)
    d_posture: float = 0.05
    k_grip: float = 2.0
    d_grip: float = 0.05


class Operator:
    """The simulated person's hand on the leader, following a Plan."""

    def __init__(self, sim: Simulator, plan: Plan, gains: HandGains = HandGains(),
                 habits: Habits = Habits(), rng: np.random.Generator | None = None):
        self.sim, self.plan, self.g = sim, plan, gains
        # Corrective noise (DART-style): an Ornstein-Uhlenbeck offset of the hand's target, drawn
        # from rng; the operator's arm pulls the leader to the perturbed target and, as the
        # offset decays or fades near contact, back onto the plan.
        self.habits = habits
        self.noise_rng = rng if habits.noise_m > 0 else None
        self.noise = np.zeros(3)
        self.noise_t = 0.0
        self.applied = np.zeros(3)  # the target offset the last torque() applied (m)
        m = sim.m
        self.site = m.site("l_grasp").id
        self.ldofs = sim.dadr[8:]
        self.offset = np.array([0.0, robot.LEADER_OFFSET_Y, 0.0])
        self.jacp = np.zeros((3, m.nv))
        self.jacr = np.zeros((3, m.nv))
        self.posture = HOME_Q[:7].copy()
        assert (self.ldofs == np.arange(8, 16)).all()  # leader dofs follow the follower's
        # Made once, used every 10 ms: buffers for the arm dofs' columns of the Jacobians
        # (Fortran-ordered, the layout jacp[:, dofs] gives, so the products round exactly as they
        # did), and views of the leader's joints and of its grasp site.
        self.arm_dofs = self.ldofs[:7].copy()
        self.jp, self.jr = np.zeros((3, 7), order="F"), np.zeros((3, 7), order="F")
        d = sim.d
        self.ql, self.dql = d.qpos[8:16], d.qvel[8:16]
        self.dql7 = self.dql[:7]
        self.site_pos, self.site_mat = d.site_xpos[self.site], d.site_xmat[self.site]
        self.rot_err = np.zeros(3)

    def torque(self, t: float) -> np.ndarray:
        g, jp, jr, ql, dql, dql7 = self.g, self.jp, self.jr, self.ql, self.dql, self.dql7
        p_d, v_d, grip_d, press = self.plan.at(t)
        if self.noise_rng is not None:
            self.applied = self.target_noise(t)
            p_d = p_d + self.applied
        mujoco.mj_jacSite(self.sim.m, self.sim.d, self.jacp, self.jacr, self.site)
        np.take(self.jacp, self.arm_dofs, axis=1, out=jp)  # (3, 7)
        np.take(self.jacr, self.arm_dofs, axis=1, out=jr)
        x = self.site_pos - self.offset
        v = jp @ dql7
        force = g.k_pos * (p_d - x) + g.d_pos * (v_d - v)
        force[2] -= press
        z_hand = self.site_mat[2::3]  # third column of the site's rotation matrix
        w = jr @ dql7
        rot_err = self.rot_err  # z_hand x (0, 0, -1)
        rot_err[0], rot_err[1] = -z_hand[1], z_hand[0]
        torque_rot = g.k_rot * rot_err - g.d_rot * w
        tau = np.empty(8)
        tau[:7] = jp.T @ force + jr.T @ torque_rot
        posture = self.posture
        posture[0] = np.arctan2(p_d[1], p_d[0])  # the base pan follows the target's direction
        tau[:7] += g.k_posture * (posture - ql[:7]) - g.d_posture * dql7
        tau[7] = g.k_grip * (grip_d - ql[7]) - g.d_grip * dql[7]
        return tau

    def target_noise(self, t: float) -> np.ndarray:
        """The corrective noise at time t (advanced exactly, whatever the step since the last
        call), times the plan's fade: zero in contact, full beyond noise_fade_s from it."""
        h = self.habits
        dt, self.noise_t = t - self.noise_t, t
        if dt > 0:
            a = np.exp(-dt / h.noise_tau_s)
            self.noise = a * self.noise + h.noise_m * np.sqrt(1 - a * a) * self.noise_rng.standard_normal(3)
        return self.noise * self.plan.noise_scale(t, h.noise_fade_s)


def run_demo(sim: Simulator, levels: tuple[float, float], rng: np.random.Generator,
             habits: Habits = Habits()) -> dict:
    """Simulate one bilateral demonstration at the given directive levels, by an operator with
    the given habits (Habits() = none: the clean scripted operator)."""
    var = Variation.draw(rng)
    draws = Draws.draw(habits, rng)
    q0 = HOME_Q + var.start_dq
    obj_xy = robot.nominal_object_xy(sim.task) + np.asarray(var.object_dxy)
    start_p = hand_position(sim, q0)
    if sim.task == "wiping":
        plan = wiping_plan(levels[0], levels[1], var, start_p, obj_xy, draws)
    else:
        plan = pick_and_place_plan(levels[0], levels[1], var, start_p, obj_xy, draws)
    sim.reset(q0, obj_xy)
    hand = Operator(sim, plan, habits=habits, rng=rng)
    noise_log = []
    rec, error = run_bilateral(sim, hand.torque, plan.duration_s,
                               on_record=lambda: noise_log.append(hand.applied.copy()))
    out = rec.arrays()
    out["directive"] = np.tile(np.asarray(levels, np.float32), (len(out["time_s"]), 1))
    out["unstable"] = error
    out["variation"] = np.array([var.timing, var.amplitude, var.force, *var.object_dxy])
    # The habits' draws: settle before closing / opening, hesitation before reach / carry (s).
    out["habit_draws"] = np.array([draws.settle_close, draws.settle_open, *draws.hesitate])
    # The hand's corrective-noise offset at each recorded step (m): zero near contact.
    out["target_noise"] = np.asarray(noise_log, np.float32).reshape(-1, 3)
    return out
