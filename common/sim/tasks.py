"""Success checks (TSR) and directive features (MDE) of both tasks, shared by demos and rollouts.

Appendix "Task Success Rate": wiping succeeds when the robot grasps the eraser from its initial
pose and wipes back and forth on the board; it fails if the eraser is not grasped, dropped,
lifted off the board, or the motion stops. Pick-and-place succeeds when the block is grasped
and placed onto a designated area; it fails if the block is missed, the gripper opens mid-air,
the gripper does not open, or the motion stops.

Appendix "Evaluation Metrics Details" fixes the features: wiping temporal = time to complete three
wiping cycles; wiping physical = per-cycle minimum of tau4, averaged over three cycles;
pick-and-place temporal = time from motion start to placing; spatial = final angle of the joint
that carries the placement. Everything here reads the episode arrays recorded by common.sim.simulator
(`state`, `time_s`, `held`, `contact`, `object_pos`), never the simulator itself.
"""

from __future__ import annotations

import numpy as np

from common import paper
from common.sim import robot

# Columns of the state s = [q, dq, tau] (docs/DESIGN.md: joints 1..7, then the gripper as 8).
_N = paper.N_JOINTS
Q1 = 0  # the base joint's angle
Q_ARM = slice(0, _N - 1)  # the arm joints' angles q1..q7
Q8 = _N - 1  # the finger angle
DQ_ARM = slice(_N, 2 * _N - 1)  # the arm joints' velocities dq1..dq7
TAU_ARM = slice(2 * _N, 3 * _N - 1)  # the arm joints' torques tau1..tau7
TAU4 = 2 * _N + 3  # the elbow torque tau4 (column 19)
TAU8 = 3 * _N - 1  # the finger torque
WIPE_HYSTERESIS_RAD = 0.04  # a half-cycle counts when q1 swings this far past the centre
# "Lifting the eraser off the whiteboard" (Appendix, TSR). Choice: lifted = the held eraser rises
# more than LIFT_HEIGHT_M above the board, or loses contact for longer than LIFT_TOLERANCE_S. The
# first cpu run used "no contact for more than 0.2 s"; it failed rollouts whose eraser hovered
# 0.1-2.5 mm over the board for 0.3-0.5 s while the force controller modulated the pressing, which
# no observer of a real robot would call lifting. (A minimum contact fraction is no good rule
# either: the weak/fast demos themselves bounce, 0.2 mm high, 22% of the time.)
LIFT_HEIGHT_M = 0.005
LIFT_TOLERANCE_S = 1.0
MOTION_START_RAD_S = 0.05  # joint speed that marks the start of the motion
MIDAIR_HEIGHT_M = 0.02  # block bottom above the table at release = opened mid-air
# Choice: "joint 2" in the paper is read as Dynamixel ID 2, which is the CRANE-X7's base joint
# (IDs run 2..9 for joints 1..7 and the hand), and its angles (2.8..3.5 rad) as raw servo angles,
# i.e. q1 + pi. This reading reproduces the paper's spatial reference line almost exactly.
SPATIAL_OFFSET_RAD = np.pi


def half_cycle_crossings(t: np.ndarray, x: np.ndarray, hysteresis: float) -> np.ndarray:
    """Times at which x crosses the middle of its range ((max + min) / 2, robust to a lopsided
    stroke count where the mean is not), counting a crossing only after a swing past +-hysteresis."""
    if len(x) < 3:
        return np.zeros(0)
    c = 0.5 * (x.max() + x.min())
    side = 0
    times = []
    last_mid = None
    for k in range(1, len(x)):
        a, b = x[k - 1] - c, x[k] - c
        if a <= 0 < b or b <= 0 < a:
            last_mid = t[k - 1] + (t[k] - t[k - 1]) * (a / (a - b))
        if b > hysteresis and side != 1:
            if side == -1 and last_mid is not None:
                times.append(last_mid)
            side = 1
        elif b < -hysteresis and side != -1:
            if side == 1 and last_mid is not None:
                times.append(last_mid)
            side = -1
    return np.asarray(times)


def wiping_phase(ep: dict) -> np.ndarray:
    """Sample indices from the first grasp on (the eraser rests on the board when grasped)."""
    held = np.asarray(ep["held"], bool)
    if not held.any():
        return np.zeros(0, int)
    return np.arange(int(np.argmax(held)), len(held))


def wiping_crossings(ep: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(t, s, half-cycle crossing times of q1) over the wiping phase (from the first grasp on);
    None when that phase is shorter than 10 samples. What every wiping measure reads."""
    idx = wiping_phase(ep)
    if len(idx) < 10:
        return None
    t, s = np.asarray(ep["time_s"])[idx], np.asarray(ep["state"])[idx]
    return t, s, half_cycle_crossings(t, s[:, Q1], WIPE_HYSTERESIS_RAD)


def wiping_features(ep: dict) -> dict:
    """{'physical': mean per-cycle tau4 minimum (N m), 'temporal': seconds for three cycles}."""
    out = {"physical": np.nan, "temporal": np.nan}
    phase = wiping_crossings(ep)
    n_half = 2 * paper.WIPING_CYCLES
    if phase is None or len(phase[2]) < n_half + 1:
        return out
    t, s, cross = phase
    out["temporal"] = float(cross[n_half] - cross[0])
    minima = []
    for k in range(paper.WIPING_CYCLES):
        sel = (t >= cross[2 * k]) & (t < cross[2 * k + 2])
        minima.append(s[sel, TAU4].min())
    out["physical"] = float(np.mean(minima))
    return out


def three_cycles_end(ep: dict) -> float | None:
    """Time at which the third wiping cycle after the grasp is complete, or None (not yet)."""
    phase = wiping_crossings(ep)
    n_half = 2 * paper.WIPING_CYCLES
    return float(phase[2][n_half]) if phase is not None and len(phase[2]) > n_half else None


# Choice: a wiping motion has stalled when q1 moves less than this over the last STALL_S seconds
# of the rollout (it stopped, as opposed to being too slow to finish within the horizon).
STALL_RANGE_RAD = 2 * WIPE_HYSTERESIS_RAD
STALL_S = 3.0


def stalled(ep: dict) -> bool:
    t, q1 = np.asarray(ep["time_s"]), np.asarray(ep["state"])[:, Q1]
    last = t >= t[-1] - STALL_S
    return bool(np.ptp(q1[last]) < STALL_RANGE_RAD)


def switch_response(ep: dict, t_switch: float, t_from: float, settle_s: float = 1.0,
                    t_to: float | None = None) -> dict:
    """Wiping half-period and tau4 minimum before and after an online z_cmd switch.

    Before: the samples in [t_from, t_switch]; after: those in [t_switch + settle_s, t_to]. Each
    window's half-cycle crossings of q1 come from that window's samples alone (its own midline),
    so a trial and its no-switch control, which share everything before the switch, get the same
    'before'. half_period = median time between successive crossings; tau4_min = mean over those
    half-cycles of each one's tau4 minimum (NaN where no half-cycle fits)."""
    out = {f"{w}_{k}": np.nan for w in ("pre", "post") for k in ("half_period_s", "tau4_min")}
    idx = wiping_phase(ep)
    if len(idx) < 10:
        return out
    t, s = np.asarray(ep["time_s"])[idx], np.asarray(ep["state"])[idx]
    t_to = float(np.asarray(ep["time_s"])[-1]) if t_to is None else t_to
    for w, lo, hi in (("pre", t_from, t_switch), ("post", t_switch + settle_s, t_to)):
        win = (t >= lo) & (t <= hi)
        c = half_cycle_crossings(t[win], s[win, Q1], WIPE_HYSTERESIS_RAD)
        if len(c) < 2:
            continue
        out[f"{w}_half_period_s"] = float(np.median(np.diff(c)))
        out[f"{w}_tau4_min"] = float(np.mean([s[(t >= a) & (t < b), TAU4].min()
                                              for a, b in zip(c[:-1], c[1:])]))
    return out


def wiping_check(ep: dict) -> str:
    """'' on success, else the failure reason."""
    if ep.get("unstable"):
        return "simulation unstable"
    held = np.asarray(ep["held"], bool)
    if not held.any():
        return "eraser not grasped"
    first = int(np.argmax(held))
    if not held[first:].all():
        return "eraser dropped"
    contact = np.asarray(ep["contact"], bool)[first:]
    dt = float(np.median(np.diff(ep["time_s"])))
    height = np.asarray(ep["object_pos"])[first:, 2] - (robot.BOARD_TOP + robot.ERASER_HALF[2])
    if height.max() > LIFT_HEIGHT_M or longest_run(~contact) > int(round(LIFT_TOLERANCE_S / dt)):
        return "eraser lifted off the board"
    if np.isnan(wiping_features(ep)["temporal"]):
        if stalled(ep):
            return "stopped before three wiping cycles"
        return "three wiping cycles not finished within the horizon"
    return ""


def longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for v in mask:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


def release_index(ep: dict) -> int | None:
    """First sample at which a held object is let go, or None."""
    held = np.asarray(ep["held"], bool)
    if not held.any():
        return None
    first = int(np.argmax(held))
    after = np.where(~held[first:])[0]
    return None if len(after) == 0 else first + int(after[0])


def pick_and_place_features(ep: dict) -> dict:
    """{'temporal': seconds from motion start to placing, 'spatial': q1 + pi at placing (rad)}."""
    out = {"temporal": np.nan, "spatial": np.nan}
    r = release_index(ep)
    if r is None:
        return out
    t, s = np.asarray(ep["time_s"]), np.asarray(ep["state"])
    moving = np.where(np.abs(s[:, DQ_ARM]).max(axis=1) > MOTION_START_RAD_S)[0]
    start = t[moving[0]] if len(moving) else t[0]
    out["temporal"] = float(t[r] - start)
    out["spatial"] = float(s[r, Q1] + SPATIAL_OFFSET_RAD)
    return out


def placement_area(xy: np.ndarray) -> float | None:
    """The spatial level (0, .5, 1) of the area that contains xy, or None."""
    for level in paper.WEAK_LABEL_LEVELS:
        cx, cy = robot.place_xy(level)
        if max(abs(xy[0] - cx), abs(xy[1] - cy)) <= robot.PLACE_AREA_HALF:
            return level
    return None


def pick_and_place_check(ep: dict) -> str:
    if ep.get("unstable"):
        return "simulation unstable"
    held = np.asarray(ep["held"], bool)
    if not held.any():
        return "block missed"
    r = release_index(ep)
    if r is None:
        return "gripper did not open (stopped)"
    obj = np.asarray(ep["object_pos"])
    if obj[r, 2] - robot.BLOCK_HALF[2] > MIDAIR_HEIGHT_M:
        return "gripper opened mid-air"
    if held[r:].any():
        return "block grasped again after placing"
    if placement_area(obj[-1, :2]) is None:
        return "block not placed in an area"
    return ""


def grasp_attempts(ep: dict, taken_within_s: float = 1.0) -> list[dict]:
    """Every time the finger closes (q8 falls through robot.GRASP_ATTEMPT_BELOW, where the open
    jaws are still wider than the object): when, the finger angle, the object's grasp point
    relative to the hand's grasp site in the hand's frame (mm; jaw = the axis the jaws close
    along, across = the other horizontal one, along_hand = out of the palm) and whether this
    closing took the object (held within `taken_within_s`, not held before)."""
    if "grasp_gap" not in ep:
        return []
    t, q8 = np.asarray(ep["time_s"]), np.asarray(ep["state"])[:, Q8]
    held, gap = np.asarray(ep["held"], bool), np.asarray(ep["grasp_gap"])
    below = q8 < robot.GRASP_ATTEMPT_BELOW
    out = []
    for k in np.flatnonzero(below[1:] & ~below[:-1]) + 1:
        window = (t >= t[k]) & (t <= t[k] + taken_within_s)
        out.append(dict(t_s=float(t[k]), q8=float(q8[k]), jaw_mm=1000 * float(gap[k, 0]),
                        across_mm=1000 * float(gap[k, 1]), along_hand_mm=1000 * float(gap[k, 2]),
                        taken=bool(held[window].any() and not held[k - 1])))
    return out


# What grasp_attempts reports for a hand that never closed.
NO_GRASP = dict(t_s=np.nan, q8=np.nan, jaw_mm=np.nan, across_mm=np.nan, along_hand_mm=np.nan,
                taken=False)


def first_grasp_attempt(ep: dict) -> dict:
    """grasp_attempts(ep)[0], or NO_GRASP when the hand never closed."""
    return (grasp_attempts(ep) or [NO_GRASP])[0]


def check(task: str, ep: dict) -> str:
    """The task's success check: '' on success, else why it failed."""
    return wiping_check(ep) if task == "wiping" else pick_and_place_check(ep)


def features(task: str, ep: dict) -> dict:
    """The task's directive features, keyed by directive name (NaN when not produced)."""
    return wiping_features(ep) if task == "wiping" else pick_and_place_features(ep)
