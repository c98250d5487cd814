"""Closed-loop online motion generation (Section "Online Inference", Appendix "Robot Control
Configuration"): the model stands in for the leader.

Every 20 control steps (40 ms) the policy receives the measured follower state s_t and z_cmd
and predicts A_t (W = 50 states); the temporal ensembler (eq. (WAC)) turns the past predictions
into the command s_{t+1}; the follower's position/force controller tracks that command's
(q, dq, tau) at 2 ms. Many rollouts run in lockstep so that each 40 ms needs one batched policy
call across environments (`run_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common import paper
from common.learn.chunking import TemporalEnsembler
from common.sim import robot, scripted_operator as op, tasks
from common.sim.simulator import Record, Simulator, Unstable

# Rollout length. Choice: long enough for the slowest commanded setting to finish three wiping
# cycles (the slow demos need ~15.5 s with the grasp; z_cmd = +-2 extrapolates beyond the slow
# level) or to place the block; a rollout ends earlier once its task is over (below), so the
# horizon costs only the rollouts that need it. A motion that stops is a stall (tasks.py).
HORIZON_S = {"wiping": 30.0, "pick_and_place": 30.0}
# Pick-and-place is over once the block has been let go; the rollout ends this long after.
AFTER_RELEASE_S = 1.5
# A wiping rollout is over this long after its third wiping cycle (a chunking trial not before
# SWITCH_WINDOW_S after its last switch).
AFTER_CYCLES_S = 1.0
# Matched initial conditions (object offset, start pose): K sets per grid setting. Set 0 is the
# paper's table (one rollout per setting); the robustness row pools sets 0..K-1, and every MDE
# cell's interval is a bootstrap over the K sets (common/evaluate/results.py). Choice: K = 8, the fewest the
# verdicts issue accepts; a collapsed latent makes the settings of one set near-copies, so the set,
# not the rollout, is the independent unit, and 3 sets left one bad start deciding a cell.
INIT_SETS = 8
# Independent starts at neutral z (0, 0, 0), one rollout each, besides the grid: the task success
# rate of a model with its interval (tables/starts.csv). Choice: 50, LeRobot's default number of
# evaluation episodes; they cost about 0.4 s each here. Their seeds follow STARTS_SEED_OFFSET.
N_STARTS = 50
STARTS_SEED_OFFSET = 1000
# Two sets of independent starts (paper.CHOICES "start_splits"). The evaluation starts (first seed
# EVAL_SEED0 + STARTS_SEED_OFFSET) are the ones every committed table reads; no choice is made on
# them. The development starts (DEV_SEED0 + STARTS_SEED_OFFSET on) are where every pilot and every
# choice is judged (scripts/weights_arms.py); no committed table of the pipeline reads them.
EVAL_SEED0 = 10_000  # 04_rollout.py's first evaluation seed: grid sets, chunking trials, starts
DEV_SEED0 = 70_000
START_SPLITS = {"eval": EVAL_SEED0, "dev": DEV_SEED0}
START_SPLIT_WORDS = {"eval": "evaluation", "dev": "development"}  # the splits in words, for tables and errors
# Online-switch trials per weighting. The paper ran 5 (paper.CHUNKING_TRIALS); choice: 10, so that
# a TSR cell and the counts of trials reaching the switch rest on more than a handful, each with a
# no-switch control (the same trial with z_cmd held at its first value) to judge "followed" against.
CHUNKING_TRIALS = 10
# The ensembled command reaches the controller on a grid of COMMAND_QUANTUM raw units (rad, rad/s,
# N m; paper.CHOICES["eval_numerics"]): 150 times finer than what the CRANE-X7's Dynamixels
# resolve (4096 counts a turn, 1.5e-3 rad), and coarse enough that the float64 decoder's
# CPU-dependent last bits (about 1e-15) round to the same command, so that everything after the
# decoder, which is CPU-independent, sees the same numbers on every CPU.
COMMAND_QUANTUM = 1e-5


def quantize_command(cmd: np.ndarray) -> np.ndarray:
    """The command on the COMMAND_QUANTUM grid (the nearest multiple; NaN and inf stay)."""
    return np.round(np.asarray(cmd, np.float64) / COMMAND_QUANTUM) * COMMAND_QUANTUM


# What a rollout's outcome depends on besides the weights, the start and the code: the evaluation
# numerics above. 04_rollout.py (info.json) and scripts/weights_arms.py (its development-start
# rows) record them, and a rerun redoes records made under other numerics instead of mixing them
# in. A record without the field counts as LEGACY_NUMERICS (float32, as every record before commit
# acf2fbc); the float64 records committed before the field existed are redone once, to the same bytes.
LEGACY_NUMERICS = "float32 decoder, no command grid"


def eval_numerics() -> str:
    """The evaluation numerics in force, as recorded beside rollout records."""
    from common.learn.models import EVAL_DTYPE  # torch: imported only where a record is written
    return f"{str(EVAL_DTYPE).removeprefix('torch.')} decoder, command grid {COMMAND_QUANTUM:g}"


# How the finger's commanded angle reaches the controller (issue 23; a deviation from the paper,
# CHOICES["finger_latch"]): "model", as predicted (the paper), or "latch", a two-state switch with
# hysteresis applied alike to all four models: the finger is commanded fully open or fully
# closed, and changes state only once the predicted angle has travelled two thirds of the way
# from the one to the other (close below FINGER_CLOSE_BELOW, open above FINGER_OPEN_ABOVE).
FINGER_MODES = ("model", "latch")
_SPAN = robot.GRIPPER_OPEN - robot.GRIPPER_CLOSED
FINGER_CLOSE_BELOW = robot.GRIPPER_OPEN - 2 * _SPAN / 3  # 0.367 rad
FINGER_OPEN_ABOVE = robot.GRIPPER_CLOSED + 2 * _SPAN / 3  # 0.683 rad


class FingerLatch:
    """The "latch" finger mode for a batch of rollouts: open at the start, each its own state."""

    def __init__(self, n: int):
        self.closed = np.zeros(n, bool)

    def apply(self, cmds: np.ndarray, active: np.ndarray | None = None) -> None:
        """Replace the commanded finger angle (and its velocity) of cmds (B, 24) in place."""
        q8 = cmds[:, 7]
        closed = np.where(self.closed, q8 < FINGER_OPEN_ABOVE, q8 < FINGER_CLOSE_BELOW)
        self.closed = closed if active is None else np.where(active, closed, self.closed)
        cmds[:, 7] = np.where(self.closed, robot.GRIPPER_CLOSED, robot.GRIPPER_OPEN)
        cmds[:, 15] = 0.0


@dataclass
class RolloutSpec:
    """One rollout: z_cmd (constant, or a schedule of (time_s, z) switches), weighting, seed.

    `seed` draws the initial conditions (initial_conditions); every grid setting of one matched set
    shares it. A chunking trial's switch times count from its grasp (`switch_from_grasp`)."""
    name: str
    kind: str  # 'grid' | 'chunking'
    axis: int  # 1..3 for grid settings, 0 for the all-zero setting and for chunking trials
    z: tuple  # initial z_cmd
    weighting: str
    seed: int
    schedule: tuple = ()  # ((t_switch_s, (z1, z2, z3)), ...)
    trial: int = 0
    init_set: int = 0  # which matched set of initial conditions (grid)
    exp_m: float = paper.EXP_WEIGHT_M  # m of exp(-m i) (used by weighting 'exp' only)
    switch_from_grasp: bool = False  # schedule times count from the grasp, not from t = 0
    zero_offset: bool = False  # the object at its nominal place (start pose as drawn from seed)
    hold_z: bool = False  # a no-switch control: the schedule's times are kept, z_cmd is not changed

    def z_at(self, t: float, t0: float | None = 0.0) -> np.ndarray:
        """z_cmd at time t; schedule times are offsets from t0 (no switch while t0 is None)."""
        z = np.asarray(self.z, float)
        if t0 is None or self.hold_z:
            return z
        for t_switch, z_new in self.schedule:
            if t >= t0 + t_switch:
                z = np.asarray(z_new, float)
        return z

    def schedule_text(self) -> str:
        if not self.schedule:
            return ""
        ref = "grasp+" if self.switch_from_grasp else ""
        parts = [f"0s:{_fmt(self.z)}"] + [f"{ref}{t:g}s:{_fmt(z)}" for t, z in self.schedule]
        return " -> ".join(parts)


def _fmt(z) -> str:
    return "(" + ",".join(f"{v:g}" for v in z) + ")"


def grid_specs(model_name: str, seed0: int, n_sets: int = INIT_SETS,
               zero_offset_set: bool = True) -> list:
    """The paper's z_cmd grid: one coordinate at +-1, +-2, the others 0, plus all-zero (Results).

    Every setting of matched set k starts from the same initial conditions (seed seed0 + k), so
    z_cmd is the only difference between the settings of a set. zero_offset_set: set 0 once more
    with the object at its nominal place (same start pose), to show what the offset costs."""
    axes = paper.GRID_AXES["proposed" if model_name.endswith("_proposed") else "baseline"]
    sets = [(k, False) for k in range(n_sets)] + ([(0, True)] if zero_offset_set else [])
    specs = []
    for k, zero in sets:
        tag = ("" if k == 0 else f"_set{k}") + ("_zero_offset" if zero else "")
        specs.append(RolloutSpec(f"grid_zero{tag}", "grid", 0, (0.0, 0.0, 0.0),
                                 paper.DEFAULT_WEIGHTING, seed0 + k, init_set=k, zero_offset=zero))
        for a in axes:
            for v in paper.Z_LEVELS:
                if v == 0.0:
                    continue
                z = [0.0, 0.0, 0.0]
                z[a] = v
                specs.append(RolloutSpec(f"grid_z{a + 1}_{v:+g}{tag}", "grid", a + 1, tuple(z),
                                         paper.DEFAULT_WEIGHTING, seed0 + k, init_set=k,
                                         zero_offset=zero))
    return specs


# Online directive changes for the action-chunking table (docs/DESIGN.md: z_cmd changed during the
# run): slow -> fast, fast -> slow, weak -> strong, strong -> weak, and neutral -> fast+strong ->
# neutral. Coordinates: z1 = physical, z2 = temporal on wiping (Experimental Setup).
# Choice: each trial starts with its first directive, grasps the eraser under it, and switches
# once wiping is under way: SWITCH_T1_S after the grasp (about one slow cycle), and back
# SWITCH_T2_S after the grasp in the fifth trial. A trial runs at least SWITCH_WINDOW_S past its
# last switch, which leaves room for several half-cycles at the new level (tasks.switch_response),
# and on until its three wiping cycles are done (or the horizon).
SWITCH_T1_S, SWITCH_T2_S = 5.0, 13.0
SWITCH_WINDOW_S = 8.0
SWITCH_SCHEDULES = (
    ((0.0, -1.0, 0.0), ((SWITCH_T1_S, (0.0, 1.0, 0.0)),)),
    ((0.0, 1.0, 0.0), ((SWITCH_T1_S, (0.0, -1.0, 0.0)),)),
    ((-1.0, 0.0, 0.0), ((SWITCH_T1_S, (1.0, 0.0, 0.0)),)),
    ((1.0, 0.0, 0.0), ((SWITCH_T1_S, (-1.0, 0.0, 0.0)),)),
    ((0.0, 0.0, 0.0), ((SWITCH_T1_S, (1.0, 1.0, 0.0)), (SWITCH_T2_S, (0.0, 0.0, 0.0)))),
)
# Sensitivity of the exp(-m i) column to m: m = 0.01 (ACT's) is nearly uniform over 49 chunks.
EXP_SENSITIVITY_M = 0.1


SWITCH_SCHEMES = [(w, paper.EXP_WEIGHT_M) for w in paper.WEIGHTINGS] + [("exp", EXP_SENSITIVITY_M)]


def chunking_specs(seed0: int, n_trials: int = CHUNKING_TRIALS, controls: bool = True) -> list:
    """n_trials per weighting (trial k shares its initial conditions across weightings; the
    schedules cycle through SWITCH_SCHEDULES), plus the exp(-m i) trials at m = EXP_SENSITIVITY_M,
    and (controls) each trial again with z_cmd held at its first value (kind 'chunking_control')."""
    specs = []
    for w, m in SWITCH_SCHEMES:
        tag = w if m == paper.EXP_WEIGHT_M else f"{w}_m{m:g}"
        for k in range(n_trials):
            z0, sched = SWITCH_SCHEDULES[k % len(SWITCH_SCHEDULES)]
            for control in ((False, True) if controls else (False,)):
                specs.append(RolloutSpec(f"chunking_{tag}_{k}" + ("_control" if control else ""),
                                         "chunking_control" if control else "chunking", 0, z0, w,
                                         seed0 + 100 + k, schedule=sched, trial=k, exp_m=m,
                                         switch_from_grasp=True, hold_z=control))
    return specs


def starts_specs(seed0: int, n: int = N_STARTS, weighting: str = paper.DEFAULT_WEIGHTING) -> list:
    """n independent starts at neutral z (each its own initial conditions), weighting invlog
    unless told (a diagnostic pilot's other weighting; every table's starts use invlog).
    seed0: START_SPLITS["eval"] (04_rollout's) or START_SPLITS["dev"] (the pilots')."""
    if weighting not in paper.WEIGHTINGS:
        raise ValueError(f"weighting must be one of {paper.WEIGHTINGS}, got {weighting!r}")
    return [RolloutSpec(f"start_{i}", "starts", 0, (0.0, 0.0, 0.0), weighting,
                        seed0 + STARTS_SEED_OFFSET + i, trial=i) for i in range(n)]


@dataclass
class _Env:
    spec: RolloutSpec
    sim: Simulator
    rec: Record = field(default_factory=Record.empty)
    commands: list = field(default_factory=list)
    zs: list = field(default_factory=list)
    unstable: str = ""
    done: bool = False
    release_t: float | None = None
    grasp_t: float | None = None  # first time the object is held
    end_t: float | None = None  # planned end (chunking: after the last switch)


def initial_conditions(task: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Start pose and object position of a rollout, drawn from the rollout's own seed."""
    var = op.Variation.draw(np.random.default_rng([seed, 7]))
    return op.HOME_Q + var.start_dq, robot.nominal_object_xy(task) + np.asarray(var.object_dxy)


def spec_start(task: str, spec: RolloutSpec) -> tuple[np.ndarray, np.ndarray]:
    """A rollout's start pose and object position (initial_conditions, or the nominal place)."""
    q0, obj = initial_conditions(task, spec.seed)
    return q0, (robot.nominal_object_xy(task) if spec.zero_offset else obj)


def object_offset(task: str, spec: RolloutSpec) -> np.ndarray:
    """The object's start offset (m, x and y) from its nominal place, for the rollout records."""
    return spec_start(task, spec)[1] - robot.nominal_object_xy(task)


class Lockstep:
    """The closed loop of run_batch, one learning step at a time: B rollouts in lockstep, one
    batched policy call per 40 ms, eq. (WAC), the finger mode, the 2 ms controller and the
    task-over rules. run_batch drives it to the horizon; scripts/steer.py drives one env live,
    with z_cmd from a person (`step(z=...)`) and `reset()` to start the scene again.

    starts: optional (q0, object_xy) per spec instead of initial_conditions(task, spec.seed).
    finger: FINGER_MODES. end_when_over: a rollout is done once its task is over (run_batch);
    False keeps it running until it goes unstable (a live session)."""

    def __init__(self, task: str, policy, specs: list, starts: list | None = None,
                 finger: str = "model", end_when_over: bool = True):
        if finger not in FINGER_MODES:
            raise ValueError(f"finger must be one of {FINGER_MODES}, got {finger!r}")
        self.task, self.policy, self.specs, self.starts = task, policy, specs, starts
        self.finger, self.end_when_over = finger, end_when_over
        self.sims = [Simulator(task, with_leader=False) for _ in specs]
        self.reset()

    def reset(self) -> None:
        """Every env back to its start: the scene, its record, the ensemblers, the finger."""
        task, specs, starts = self.task, self.specs, self.starts
        self.envs = []
        for i, (spec, sim) in enumerate(zip(specs, self.sims)):
            q0, obj = spec_start(task, spec) if starts is None else starts[i]
            sim.reset(q0, obj)
            self.envs.append(_Env(spec, sim))
        envs = self.envs
        self.ensemblers = {}
        for key in sorted({(e.spec.weighting, e.spec.exp_m) for e in envs}):
            idx = [i for i, e in enumerate(envs) if (e.spec.weighting, e.spec.exp_m) == key]
            self.ensemblers[key] = (idx, TemporalEnsembler(key[0], window=self.policy.window,
                                                           m=key[1], batch=len(idx)))
        self.latch = FingerLatch(len(envs)) if self.finger == "latch" else None
        self.n_steps = 0  # learning steps taken since the start

    @property
    def t(self) -> float:
        """The time of the next learning step (s)."""
        return self.n_steps * paper.LEARNING_PERIOD_S

    def step(self, z: np.ndarray | None = None) -> bool:
        """One learning step (40 ms) of every env still running; False (and nothing done) when
        none is. z: (B, 3) z_cmd for this step instead of each spec's own (z_at)."""
        envs, task, step = self.envs, self.task, self.n_steps
        t = step * paper.LEARNING_PERIOD_S
        active = [e for e in envs if not e.done]
        if not active:
            return False
        states = np.zeros((len(envs), paper.STATE_DIM))
        zs = np.zeros((len(envs), paper.LATENT_DIM))
        for i, e in enumerate(envs):
            if not e.done:
                e.sim.record(e.rec, t)
                states[i] = e.rec.state[-1]
                if e.grasp_t is None and e.rec.held[-1]:
                    e.grasp_t = t
                    if e.spec.switch_from_grasp and e.spec.schedule:
                        e.end_t = t + e.spec.schedule[-1][0] + SWITCH_WINDOW_S
            zs[i] = (e.spec.z_at(t, e.grasp_t if e.spec.switch_from_grasp else 0.0) if z is None
                     else z[i])
        chunks = self.policy.predict(states, zs)  # (B, W, 24): one batched call for every env
        cmds = np.zeros((len(envs), paper.STATE_DIM))
        for idx, ens in self.ensemblers.values():
            cmds[idx] = ens.step(chunks[idx])  # eq. (WAC)
        cmds = quantize_command(cmds)
        if self.latch is not None:
            self.latch.apply(cmds, np.array([not e.done for e in envs]))
        for i, e in enumerate(envs):
            if e.done:
                continue
            e.commands.append(cmds[i].copy())
            e.zs.append(zs[i].copy())
            try:
                for _ in range(paper.DOWNSAMPLE):
                    e.sim.step_follow(cmds[i])
            except Unstable as err:
                e.unstable, e.done = str(err), True
                continue
            if not np.all(np.isfinite(cmds[i])):
                e.unstable, e.done = "model produced a non-finite command", True
            if task == "pick_and_place":
                if e.release_t is None and e.rec.held and e.rec.held[-1] and not e.sim.grasp.held:
                    e.release_t = t
                if (self.end_when_over and e.release_t is not None
                        and t - e.release_t >= AFTER_RELEASE_S):
                    e.done = True
            elif self.end_when_over and e.grasp_t is not None and step % 25 == 0:
                # Wiping is over once three cycles are done (and, in a chunking trial, the
                # window after its last switch has passed); until then it runs to the horizon.
                e.done = (e.end_t is None or t >= e.end_t) and _wiping_finished(e, t)
        self.n_steps += 1
        return True

    def results(self) -> list:
        """One result dict per env (run_batch's)."""
        return [_result(self.task, e) for e in self.envs]


def run_batch(task: str, policy, specs: list, horizon_s: float | None = None,
              progress=None, starts: list | None = None, finger: str = "model") -> list:
    """Run rollouts in lockstep with one policy call per 40 ms; returns one result dict each.

    starts: optional (q0, object_xy) per spec instead of initial_conditions(task, spec.seed).
    finger: FINGER_MODES, how the predicted finger angle is commanded."""
    loop = Lockstep(task, policy, specs, starts=starts, finger=finger)
    horizon_s = horizon_s or HORIZON_S[task]
    for _ in range(int(round(horizon_s / paper.LEARNING_PERIOD_S))):
        if not loop.step():
            break
        if progress is not None:
            progress.update(1)
    return loop.results()


def _wiping_finished(e: _Env, t: float) -> bool:
    """Three wiping cycles completed at least AFTER_CYCLES_S ago (checked about once a second)."""
    ep = {"time_s": np.asarray(e.rec.time_s), "state": np.asarray(e.rec.state),
          "held": np.asarray(e.rec.held, bool)}
    end = tasks.three_cycles_end(ep)
    return end is not None and t - end >= AFTER_CYCLES_S


def z_commanded_at(ep: dict, t: float) -> np.ndarray:
    """The z_cmd the rollout recorded at its first sample at or after t (NaN past its end)."""
    zc, times = np.asarray(ep["z_cmd"]), np.asarray(ep["time_s"])[:len(ep["z_cmd"])]
    after = np.flatnonzero(times >= t)
    return zc[after[0]].astype(float) if len(after) else np.full(paper.LATENT_DIM, np.nan)


def command_oscillation(ep: dict, t0: float, t1: float | None = None) -> float:
    """RMS of the second difference of the commanded arm joint angles (rad, joints 1-7, one
    difference per 40 ms command) over commands issued in [t0, t1): how much the command shakes
    on top of its motion, RMS over the 7 joints and the commands. A smooth stroke A sin(w t)
    gives about A (w dt)^2 / sqrt(2) on its joint (0.3 mrad for a 4 s stroke of 0.3 rad); one
    joint alternating by +-e every command adds 4 e on it (tests/evaluate/test_metrics.py). NaN with fewer
    than 3 commands."""
    t, cmd = np.asarray(ep["time_s"]), np.asarray(ep["command"])[:, :7]
    n = min(len(t), len(cmd))
    sel = (t[:n] >= t0) & (t[:n] < (np.inf if t1 is None else t1))
    c = cmd[:n][sel]
    if len(c) < 3:
        return np.nan
    return float(np.sqrt(np.mean(np.diff(c, n=2, axis=0) ** 2)))


def command_jump(ep: dict, t_switch: float, span_s: float = 1.0) -> tuple[float, float]:
    """Largest step of the commanded arm joint angles (rad, max over joints 1-7) within span_s
    after the switch, and the same within span_s before it (what chunking should keep small)."""
    t, cmd = np.asarray(ep["time_s"]), np.asarray(ep["command"])[:, :7]
    n = min(len(t), len(cmd))
    if n < 2:
        return np.nan, np.nan
    step = np.abs(np.diff(cmd[:n], axis=0)).max(axis=1)  # step k: command k -> k + 1
    tk = t[1:n]  # the time at which command k + 1 is issued

    def peak(sel):
        return float(step[sel].max()) if sel.any() else np.nan
    return (peak((tk >= t_switch) & (tk < t_switch + span_s)),
            peak((tk >= t_switch - span_s) & (tk < t_switch)))


def _result(task: str, e: _Env) -> dict:
    ep = e.rec.arrays()
    n = len(ep["time_s"])
    ep["command"] = np.asarray(e.commands, np.float32).reshape(-1, paper.STATE_DIM)[:n]
    ep["z_cmd"] = np.asarray(e.zs, np.float32).reshape(-1, paper.LATENT_DIM)[:n]
    ep["unstable"] = e.unstable
    reason = tasks.check(task, ep) if n > 1 else "simulation unstable"
    feats = tasks.features(task, ep) if n > 1 else {d: np.nan for d in paper.DIRECTIVES[task]}
    switches = []
    if e.spec.schedule:
        t0 = e.grasp_t if e.spec.switch_from_grasp else 0.0
        switches = [] if t0 is None else [t0 + ts for ts, _ in e.spec.schedule]
    return {"spec": e.spec, "episode": ep, "failure_reason": reason, "features": feats,
            "duration_s": float(ep["time_s"][-1]) if n else 0.0, "grasp_t": e.grasp_t,
            "switch_times": switches}
