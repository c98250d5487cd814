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

from common import operator as op
from common import paper, robot, tasks
from common.chunking import TemporalEnsembler
from common.sim import Record, Simulator, Unstable

# Rollout length: the longest demonstration is about 19 s (slow wiping, slow pick-and-place).
HORIZON_S = {"wiping": 20.0, "pick_and_place": 21.0}
# Pick-and-place is over once the block has been let go; the rollout ends this long after.
AFTER_RELEASE_S = 1.5


@dataclass
class RolloutSpec:
    """One rollout: z_cmd (constant, or a schedule of (time_s, z) switches), weighting, seed."""
    name: str
    kind: str  # 'grid' | 'chunking'
    axis: int  # 1..3 for grid settings, 0 for the all-zero setting and for chunking trials
    z: tuple  # initial z_cmd
    weighting: str
    seed: int
    schedule: tuple = ()  # ((t_switch_s, (z1, z2, z3)), ...)
    trial: int = 0

    def z_at(self, t: float) -> np.ndarray:
        z = np.asarray(self.z, float)
        for t_switch, z_new in self.schedule:
            if t >= t_switch:
                z = np.asarray(z_new, float)
        return z

    def schedule_text(self) -> str:
        if not self.schedule:
            return ""
        parts = [f"0s:{_fmt(self.z)}"] + [f"{t:g}s:{_fmt(z)}" for t, z in self.schedule]
        return " -> ".join(parts)


def _fmt(z) -> str:
    return "(" + ",".join(f"{v:g}" for v in z) + ")"


def grid_specs(model_name: str, seed0: int) -> list:
    """The paper's z_cmd grid: one coordinate at +-1, +-2, the others 0, plus all-zero (Results)."""
    axes = paper.GRID_AXES["proposed" if model_name.endswith("_proposed") else "baseline"]
    specs = [RolloutSpec("grid_zero", "grid", 0, (0.0, 0.0, 0.0), paper.DEFAULT_WEIGHTING, seed0)]
    for a in axes:
        for v in paper.Z_LEVELS:
            if v == 0.0:
                continue
            z = [0.0, 0.0, 0.0]
            z[a] = v
            specs.append(RolloutSpec(f"grid_z{a + 1}_{v:+g}", "grid", a + 1, tuple(z),
                                     paper.DEFAULT_WEIGHTING, seed0 + len(specs)))
    return specs


# Online directive changes for the action-chunking table (DESIGN.md: z_cmd changed during the
# run): slow -> fast, fast -> slow, weak -> strong, strong -> weak, and neutral -> fast+strong ->
# neutral. Coordinates: z1 = physical, z2 = temporal on wiping (Experimental Setup).
SWITCH_T1_S, SWITCH_T2_S = 7.0, 13.0
SWITCH_SCHEDULES = (
    ((0.0, -1.0, 0.0), ((SWITCH_T1_S, (0.0, 1.0, 0.0)),)),
    ((0.0, 1.0, 0.0), ((SWITCH_T1_S, (0.0, -1.0, 0.0)),)),
    ((-1.0, 0.0, 0.0), ((SWITCH_T1_S, (1.0, 0.0, 0.0)),)),
    ((1.0, 0.0, 0.0), ((SWITCH_T1_S, (-1.0, 0.0, 0.0)),)),
    ((0.0, 0.0, 0.0), ((SWITCH_T1_S, (1.0, 1.0, 0.0)), (SWITCH_T2_S, (0.0, 0.0, 0.0)))),
)


def chunking_specs(seed0: int, n_trials: int = paper.CHUNKING_TRIALS) -> list:
    specs = []
    for w in paper.WEIGHTINGS:
        for k in range(n_trials):
            z0, sched = SWITCH_SCHEDULES[k % len(SWITCH_SCHEDULES)]
            specs.append(RolloutSpec(f"chunking_{w}_{k}", "chunking", 0, z0, w, seed0 + 100 + k,
                                     schedule=sched, trial=k))
    return specs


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


def initial_conditions(task: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Start pose and object position of a rollout, drawn from the rollout's own seed."""
    var = op.Variation.draw(np.random.default_rng([seed, 7]))
    base = np.array(robot.BOARD_CENTER if task == "wiping" else robot.PICK_XY, float)
    return op.HOME_Q + var.start_dq, base + np.asarray(var.object_dxy)


def run_batch(task: str, policy, specs: list, horizon_s: float | None = None,
              progress=None) -> list:
    """Run rollouts in lockstep with one policy call per 40 ms; returns one result dict each."""
    horizon_s = horizon_s or HORIZON_S[task]
    envs = []
    for spec in specs:
        sim = Simulator(task, with_leader=False)
        q0, obj = initial_conditions(task, spec.seed)
        sim.reset(q0, obj)
        envs.append(_Env(spec, sim))
    ensemblers = {}
    for w in sorted({e.spec.weighting for e in envs}):
        idx = [i for i, e in enumerate(envs) if e.spec.weighting == w]
        ensemblers[w] = (idx, TemporalEnsembler(w, window=policy.window, batch=len(idx)))
    n_learn = int(round(horizon_s / paper.LEARNING_PERIOD_S))
    for step in range(n_learn):
        t = step * paper.LEARNING_PERIOD_S
        active = [e for e in envs if not e.done]
        if not active:
            break
        states = np.zeros((len(envs), paper.STATE_DIM))
        zs = np.zeros((len(envs), paper.LATENT_DIM))
        for i, e in enumerate(envs):
            if not e.done:
                e.sim.record(e.rec, t)
                states[i] = e.rec.state[-1]
            zs[i] = e.spec.z_at(t)
        chunks = policy.predict(states, zs)  # (B, W, 24): one batched call for every env
        cmds = np.zeros((len(envs), paper.STATE_DIM))
        for w, (idx, ens) in ensemblers.items():
            cmds[idx] = ens.step(chunks[idx])  # eq. (WAC)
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
                if e.release_t is not None and t - e.release_t >= AFTER_RELEASE_S:
                    e.done = True
        if progress is not None:
            progress.update(1)
    return [_result(task, e) for e in envs]


def _result(task: str, e: _Env) -> dict:
    ep = e.rec.arrays()
    n = len(ep["time_s"])
    ep["command"] = np.asarray(e.commands, np.float32).reshape(-1, paper.STATE_DIM)[:n]
    ep["z_cmd"] = np.asarray(e.zs, np.float32).reshape(-1, paper.LATENT_DIM)[:n]
    ep["unstable"] = e.unstable
    reason = tasks.check(task, ep) if n > 1 else "simulation unstable"
    feats = tasks.features(task, ep) if n > 1 else {d: np.nan for d in paper.DIRECTIVES[task]}
    return {"spec": e.spec, "episode": ep, "failure_reason": reason, "features": feats,
            "duration_s": float(ep["time_s"][-1]) if n else 0.0}
