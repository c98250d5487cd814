"""Benchmark of the collector's simulation (not a test): real-time factor and per-step cost split.

Prints, for both tasks, in one process on one thread (as 01_collect.py runs on the 2-core machine):
  * the real-time factor (simulated s / wall s) of run_demo with both arms and the full
    controller, over a few demos per task at different directive levels;
  * MuJoCo's own timers averaged over those demos (the physics' share of a step);
  * the cost of one 2 ms step split into its parts, each timed alone over many repetitions at a
    pressing / carrying pose: mj_step, Controller.step, Grasp.update, the rest of
    Simulator._step, the operator's torque (every 5th step) and the recording (every 20th);
  * with --profile, cProfile's top functions (by own time) of one demo per task.
The target is >= 40x real time (docs/DESIGN.md measured 44x with a simpler controller).

Usage: .venv/bin/python scripts/bench/bench_collect.py [--demos 3] [--profile]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"  # before numpy is imported

import argparse  # noqa: E402
import cProfile  # noqa: E402
import io  # noqa: E402
import pstats  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root
from common.sim import scripted_operator as op  # noqa: E402
from common.paper import CONTROL_PERIOD_S, DOWNSAMPLE  # noqa: E402
from common.sim.scripted_operator import run_demo  # noqa: E402
from common.sim.simulator import HUMAN_UPDATE_STEPS, Record, Simulator, hand_position  # noqa: E402

LEVELS = ((0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (0.0, 1.0), (1.0, 0.0))


TIMERS = ("STEP", "CONSTRAINT", "POSITION", "VELOCITY", "ADVANCE")


def real_time_factor(task: str, n_demos: int) -> tuple[float, float, float, dict]:
    """Simulated s, wall s, their ratio, and MuJoCo's own timers (mean us per mj_step call, over
    the whole demos: the cost of the physics alone, whatever the contacts of each phase)."""
    sim = Simulator(task, with_leader=True)
    sim_s = wall = 0.0
    timers = {name: [0.0, 0] for name in TIMERS}
    for k in range(n_demos):
        t0 = time.perf_counter()
        ep = run_demo(sim, LEVELS[k % len(LEVELS)], np.random.default_rng([0, 0, k]))
        wall += time.perf_counter() - t0
        sim_s += float(ep["time_s"][-1]) + DOWNSAMPLE * CONTROL_PERIOD_S
        for name in TIMERS:  # read before the next reset clears them
            tm = sim.d.timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{name}"))]
            timers[name][0] += tm.duration
            timers[name][1] += tm.number
    mean_us = {name: dur / max(num, 1) * 1e6 for name, (dur, num) in timers.items()}
    return sim_s, wall, sim_s / wall, mean_us


def _per_call_us(fn, reps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e6


def step_split(task: str, reps: int = 4000) -> dict:
    """Each part of one control step timed alone (microseconds per call), at a mid-task pose."""
    sim = Simulator(task, with_leader=True)
    levels = (0.5, 0.5)
    rng = np.random.default_rng([0, 0, 0])
    var = op.Variation.draw(rng)
    q0 = op.HOME_Q + var.start_dq
    base = np.array((0.30, 0.0) if task == "wiping" else (0.22, 0.0))
    start_p = hand_position(sim, q0)
    plan = (op.wiping_plan if task == "wiping" else op.pick_and_place_plan)(*levels, var, start_p, base)
    sim.reset(q0, base)
    hand = op.Operator(sim, plan)
    t_mid = 0.45 * plan.duration_s  # wiping: pressing on the board; pick-and-place: carrying
    tau_h = np.zeros(8)
    for k in range(int(t_mid / CONTROL_PERIOD_S)):
        if k % HUMAN_UPDATE_STEPS == 0:
            tau_h = hand.torque(k * CONTROL_PERIOD_S)
        sim.step_bilateral(tau_h)
    m, d, n = sim.m, sim.d, sim.n
    snap = mujoco.MjData(m)
    mujoco.mj_copyData(snap, m, d)
    ctrl_state = (sim.ctrl.y_dob.copy(), sim.ctrl.b_f.copy(), sim.ctrl.tau_m.copy())

    def restore():
        mujoco.mj_copyData(d, m, snap)
        sim.ctrl.y_dob, sim.ctrl.b_f, sim.ctrl.tau_m = (a.copy() for a in ctrl_state)

    out = {}
    restore()
    out["full step_bilateral"] = _per_call_us(lambda: sim.step_bilateral(tau_h), reps)
    restore()
    out["mj_step"] = _per_call_us(lambda: mujoco.mj_step(m, d), reps)
    restore()
    q, dq, bias = sim.q_arms, sim.dq_arms, sim.bias_arms
    out["Controller.step"] = _per_call_us(lambda: sim.ctrl.step(q, dq, bias), reps)
    x, y = sim.ctrl._x, sim.ctrl._out
    out["  of which model_torque (tanh)"] = _per_call_us(
        lambda: sim.ctrl.model_torque(dq, bias, out=x[5 * n:6 * n]), reps)
    out["  of which matmul(matrix, x)"] = _per_call_us(lambda: np.matmul(sim.ctrl.matrix, x, out=y), reps)
    out["Grasp.update"] = _per_call_us(lambda: sim.grasp.update(d.qpos[7]), reps)
    out["ctrl_arms[:] = u"] = _per_call_us(lambda: sim.ctrl_arms.__setitem__(slice(None), sim.ctrl.tau_m), reps)
    out["leader_push[:] = tau_h"] = _per_call_us(lambda: sim.leader_push.__setitem__(slice(None), tau_h), reps)
    out["Operator.torque (per call)"] = _per_call_us(lambda: hand.torque(t_mid), reps // 4)
    out["Operator.torque / 5 (per step)"] = out["Operator.torque (per call)"] / HUMAN_UPDATE_STEPS
    rec = Record.empty()
    out["Simulator.record (per call)"] = _per_call_us(lambda: sim.record(rec, 0.0), reps // 4)
    out["Simulator.record / 20 (per step)"] = out["Simulator.record (per call)"] / DOWNSAMPLE
    out["plan.at (per call)"] = _per_call_us(lambda: plan.at(t_mid), reps)
    return out


def profile(task: str, top: int) -> str:
    sim = Simulator(task, with_leader=True)
    prof = cProfile.Profile()
    prof.enable()
    run_demo(sim, (0.5, 0.5), np.random.default_rng([0, 0, 0]))
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(top)
    return buf.getvalue()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--demos", type=int, default=3, help="demos per task for the real-time factor")
    p.add_argument("--profile", action="store_true", help="also print cProfile's top functions")
    p.add_argument("--top", type=int, default=20)
    a = p.parse_args()
    print(f"numpy {np.__version__}, mujoco {mujoco.__version__}, one thread")
    for task in ("wiping", "pick_and_place"):
        sim_s, wall, rtf, mj_us = real_time_factor(task, a.demos)
        steps_per_s = sim_s / CONTROL_PERIOD_S / wall
        print(f"\n{task}: {a.demos} demos, {sim_s:.1f} s simulated in {wall:.2f} s wall -> "
              f"{rtf:.1f}x real time ({steps_per_s / 1e3:.1f}k steps/s, {1e6 / steps_per_s:.1f} us/step)")
        print(f"  MuJoCo's timers over these demos, per mj_step: step {mj_us['STEP']:.1f} us "
              f"(constraint solver {mj_us['CONSTRAINT']:.1f}, position {mj_us['POSITION']:.1f}, "
              f"velocity {mj_us['VELOCITY']:.1f}, integration {mj_us['ADVANCE']:.1f}); the physics alone "
              f"caps the real-time factor at {CONTROL_PERIOD_S * 1e6 / mj_us['STEP']:.0f}x")
        print("  each part alone, repeated from one mid-task state (mj_step here can differ from the "
              "demo average above):")
        for name, us in step_split(task).items():
            print(f"  {name:34s} {us:7.2f} us")
    if a.profile:
        for task in ("wiping", "pick_and_place"):
            print(f"\n==== cProfile, one {task} demo (cProfile's overhead inflates Python calls) ====")
            print(profile(task, a.top))


if __name__ == "__main__":
    main()
