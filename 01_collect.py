"""Stage 1: demonstrations and reference trials by simulated 4-channel bilateral teleoperation.

A scripted operator drives the leader CRANE-X7 through the task plan at the directive levels of
each demonstration; the follower, coupled by the 4-channel law (common/sim/bilateral.py), does the
task in the MuJoCo scene (common/sim/robot.py). The follower's state s = [q, dq, tau] is controlled
at 2 ms and stored every 20th step (25 Hz), as in the paper's Appendix "Robot Control
Configuration". Every episode is judged by the task's success check (common/sim/tasks.py); failed
demos are kept on disk with their reason but not used for training.

Inputs:  none (the scene, the operator and the seed).
Outputs, for each task under DIR (default results/<profile>):
  DIR/data/<task>/meta.json                             what made the data (config, seed, counts)
  DIR/data/<task>/demos/episode_NNNN.npz                all 3x3 level combinations, N per combination
  DIR/data/<task>/reference/<directive>/episode_NNNN.npz  4 trials per level per directive type
  DIR/data/<task>/reference/features.csv                the reference trials' features
  DIR/data/<task>/scene.png, levels.png, tracking.json  a snapshot, one demo per level, tracking
Each task's folder is written under a temporary name and renamed when complete.

A person instead of the script: `--operator person` hands the other flags to scripts/demonstrate.py
(a person at the leader in the MuJoCo viewer, or a timed key script; docs/DEMONSTRATE.md), whose
takes are numbered after the demos already in DIR/data/<task>/demos/.

Usage:  python 01_collect.py [--profile cpu] [--run-dir DIR] [--task wiping] [--overwrite]
        python 01_collect.py --operator person --task wiping [--run-dir DIR] [--keys SCRIPT]
"""

from __future__ import annotations

import itertools
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

# Headless frames and snapshots: mujoco picks its GL backend once, when first imported (through
# common.sim below), so a default set later would not count. A person's live viewer
# (--operator person without --keys or --headless) needs GLFW, mujoco's default, instead.
_argv = " ".join(sys.argv[1:])
if not (("--operator person" in _argv or "--operator=person" in _argv)
        and not any(flag in sys.argv for flag in ("--keys", "--headless"))
        and not any(a.startswith("--keys=") for a in sys.argv)):
    os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pandas as pd
from tqdm import tqdm

from common import cli, paper
from common.io import (PROFILES, StageError, array_kernels, check_at_least, check_choice, cpu_name,
                       default_run_dir, ensure_writable_dir, folder_in_place, load_script, pyplot,
                       run_stage, save_figure, write_csv, write_json, write_npz)
from common.sim import scripted_operator as op, tasks
from common.sim.demos import episode_file
from common.sim.scripted_operator import run_demo
from common.sim.simulator import Simulator

# Demonstrations per 3x3 level combination. The paper does not give its demo count; 4 per
# combination (36 per task, about 12k windows) is what the cpu training budget can use, and the
# paper profile keeps it so both train on the same data.
DEMOS_PER_COMBINATION = {"smoke": 1, "cpu": 4, "paper": 4}
REFERENCE_PER_LEVEL = {"smoke": 1, "cpu": paper.REFERENCE_TRIALS_PER_LEVEL,
                       "paper": paper.REFERENCE_TRIALS_PER_LEVEL}
SMOKE_COMBINATIONS = ((0.0, 0.0), (1.0, 1.0))
OPERATORS = ("script", "person")  # --operator: the scripted operator, or a person (scripts/demonstrate.py)


@dataclass
class Config:
    profile: str = "cpu"
    """smoke | cpu | paper (docs/DESIGN.md, "Profiles")"""
    run_dir: Path | None = None
    """run directory; default results/<profile>"""
    tasks: tuple = paper.TASKS
    """tasks to collect"""
    seed: int = 0
    """collection seed; episode k of kind c draws from default_rng([seed, c, k])"""
    overwrite: bool = False
    """replace an existing task folder"""
    demos_per_combination: int = 0
    """demonstrations per 3x3 level combination (0 = the profile's: smoke 1, cpu and paper 4)"""
    settle_s: tuple[float, ...] = op.PERSON_HABITS.settle_s
    """operator habit: dwell range LO HI (s) at rest over the object before the finger closes and
    before it opens (give the flag with no values for none; common/paper.py CHOICES["operator_habits"])"""
    noise_m: float = op.PERSON_HABITS.noise_m
    """operator habit: std (m) of the corrective noise on the hand's target (fades out near contact; 0 = none)"""
    phase_jitter: float = op.PERSON_HABITS.phase_jitter
    """operator habit: std of each phase's own log duration factor (0 = none)"""
    hesitation_p: float = op.PERSON_HABITS.hesitation_p
    """operator habit: probability of a hesitation (0.2-0.6 s) before the reach and the carry (0 = none)"""

    def __post_init__(self):
        check_choice("profile", self.profile, PROFILES)
        check_at_least(self, 0, "seed", "demos_per_combination", "noise_m", "phase_jitter")
        for t in self.tasks:
            check_choice("task", t, paper.TASKS)
        if self.settle_s and (len(self.settle_s) != 2 or not 0 <= self.settle_s[0] <= self.settle_s[1]):
            raise StageError(f"--settle-s takes LO HI with 0 <= LO <= HI, got {list(self.settle_s)}")
        if not 0 <= self.hesitation_p <= 1:
            raise StageError(f"--hesitation-p must be in [0, 1], got {self.hesitation_p}")
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))

    def habits(self) -> op.Habits:
        """The operator's habits these flags ask for (op.Habits() when none is given)."""
        return op.Habits(settle_s=tuple(self.settle_s) or (0.0, 0.0), noise_m=self.noise_m,
                         phase_jitter=self.phase_jitter, hesitation_p=self.hesitation_p)


def plan_episodes(cfg: Config, task: str) -> list:
    """(kind, subdir, levels, seed key) for every demo and reference trial of a task."""
    combos = SMOKE_COMBINATIONS if cfg.profile == "smoke" else tuple(
        itertools.product(paper.WEAK_LABEL_LEVELS, repeat=2))
    jobs = []
    n_demos = cfg.demos_per_combination or DEMOS_PER_COMBINATION[cfg.profile]
    for k, (levels, rep) in enumerate(itertools.product(combos, range(n_demos))):
        jobs.append(("demo", "demos", levels, (cfg.seed, 0, k)))
    for di, name in enumerate(paper.DIRECTIVES[task]):
        for k, (lv, rep) in enumerate(itertools.product(paper.WEAK_LABEL_LEVELS,
                                                        range(REFERENCE_PER_LEVEL[cfg.profile]))):
            levels = [0.5, 0.5]
            levels[di] = lv
            jobs.append((name, f"reference/{name}", tuple(levels), (cfg.seed, 1 + di, k)))
    return jobs


def tracking_figures(eps: list) -> dict:
    """Leader-follower joint error over all demos, and |tau_l + tau_f| while in contact."""
    err = np.concatenate([np.abs(e["state"][:, :7] - e["leader_state"][:, :7]) for e in eps])
    react = np.concatenate([np.abs(e["state"][e["contact"] & e["held"], 16:23]
                                   + e["leader_state"][e["contact"] & e["held"], 16:23]) for e in eps])
    press = np.concatenate([np.abs(e["state"][e["contact"] & e["held"], 16:23]) for e in eps])
    return {"joint_error_rad_mean": float(err.mean()), "joint_error_rad_p99": float(np.quantile(err, 0.99)),
            "joint_error_rad_max": float(err.max()),
            "action_reaction_nm_mean": float(react.mean()) if len(react) else None,
            "action_reaction_nm_p99": float(np.quantile(react, 0.99)) if len(react) else None,
            "follower_torque_nm_mean_in_contact": float(press.mean()) if len(press) else None}


def plot_levels(task: str, eps: list, path: Path) -> None:
    """One demo per level of each directive: tau4 and the task coordinate over time."""
    plt = pyplot()
    names = paper.DIRECTIVES[task]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex="col")
    for di, name in enumerate(names):
        for lv, color in zip(paper.WEAK_LABEL_LEVELS, ("tab:blue", "tab:orange", "tab:red")):
            ep = next((e for e in eps if e["directive"][0, di] == lv and e["directive"][0, 1 - di] == 0.5
                       and e["success"]), None) or next((e for e in eps if e["directive"][0, di] == lv), None)
            if ep is None:
                continue
            label = paper.LEVEL_NAMES[name][int(lv * 2)]
            axes[0, di].plot(ep["time_s"], ep["state"][:, tasks.TAU4], color=color, label=label)
            axes[1, di].plot(ep["time_s"], ep["state"][:, tasks.Q1], color=color, label=label)
        axes[0, di].set_title(f"{name} directive")
        axes[0, di].set_ylabel("tau4 (N m)")
        axes[1, di].set_ylabel("q1 (rad): wiping / placing coordinate")
        axes[1, di].set_xlabel("time (s)")
        axes[0, di].legend(fontsize=8)
    fig.suptitle(f"{task}: one demonstration per level")
    save_figure(path, fig)


def snapshot(task: str, ep: dict, path: Path) -> bool:
    """Render the scene at the episode's middle pose (EGL); returns False where GL is unavailable."""
    try:
        from common.sim.render import render_states
        render_states(task, ep, [len(ep["time_s"]) // 2], path)
        return True
    except Exception as err:  # no GL on this machine: the data are still complete
        print(f"warning: no scene snapshot ({type(err).__name__}: {err})", file=sys.stderr)
        return False


def collect_task(cfg: Config, task: str) -> dict:
    with folder_in_place(cfg.run_dir / "data" / task) as tmp:
        return _collect_into(cfg, task, tmp)


def _collect_into(cfg: Config, task: str, tmp: Path) -> dict:
    sim = Simulator(task, with_leader=True)
    jobs = plan_episodes(cfg, task)
    rows, demos, n_ok, sim_s = [], [], 0, 0.0
    counters: dict = {}
    habits = cfg.habits()
    t0 = time.perf_counter()
    for kind, sub, levels, key in tqdm(jobs, desc=f"collect {task}", unit="ep",
                                       disable=not sys.stderr.isatty()):
        ep = run_demo(sim, levels, np.random.default_rng(list(key)), habits)
        rec = episode_file(ep, task, levels, key)
        idx = counters.get(sub, 0)
        counters[sub] = idx + 1
        write_npz(tmp / sub / f"episode_{idx:04d}.npz", **rec)
        sim_s += float(ep["time_s"][-1])
        if kind == "demo":
            demos.append(rec)
            n_ok += bool(rec["success"])
            if not rec["success"]:
                print(f"  demo {idx:04d} {levels} failed: {rec['failure_reason']}", file=sys.stderr)
        else:
            rows.append({"directive": kind, "level": levels[paper.DIRECTIVES[task].index(kind)],
                         "trial": idx, "success": bool(rec["success"]),
                         "failure_reason": str(rec["failure_reason"]), "feature": float(rec[f"feature_{kind}"])})
    wall = time.perf_counter() - t0
    refs = pd.DataFrame(rows)
    write_csv(tmp / "reference" / "features.csv", refs)
    track = tracking_figures([d for d in demos if d["success"]] or demos)
    write_json(tmp / "tracking.json", track)
    plot_levels(task, demos, tmp / "levels.png")
    snapshot(task, demos[0], tmp / "scene.png")
    meta = {"stage": "01_collect", "task": task, "directives": list(paper.DIRECTIVES[task]),
            "control_period_s": paper.CONTROL_PERIOD_S, "sample_period_s": paper.LEARNING_PERIOD_S,
            "seed": cfg.seed, "profile": cfg.profile, "config": {k: str(v) for k, v in asdict(cfg).items()},
            "n_demos": len(demos), "n_demo_success": n_ok, "n_reference": len(refs),
            "n_reference_success": int(refs["success"].sum()) if len(refs) else 0,
            "habits": asdict(habits), "finger_friction_nm": float(sim.m.dof_frictionloss[7]),
            "sim_seconds": sim_s, "wall_seconds": wall, "real_time_factor": sim_s / wall,
            "tracking": track, "machine": f"{cpu_name()}; {array_kernels()}"}
    write_json(tmp / "meta.json", meta)
    return meta


def main(cfg: Config) -> None:
    ensure_writable_dir(cfg.run_dir / "data")
    for task in cfg.tasks:
        final = cfg.run_dir / "data" / task
        if final.exists() and not cfg.overwrite:
            raise StageError(f"{final} already exists (use --overwrite to replace it)")
    for task in cfg.tasks:
        meta = collect_task(cfg, task)
        print(f"01_collect {task}: {meta['n_demos'] + meta['n_reference']} episodes, "
              f"demos {meta['n_demo_success']}/{meta['n_demos']} successful, reference "
              f"{meta['n_reference_success']}/{meta['n_reference']}, {meta['sim_seconds']:.0f} s simulated "
              f"in {meta['wall_seconds']:.1f} s ({meta['real_time_factor']:.0f}x real time) "
              f"-> {cfg.run_dir / 'data' / task}")


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n")[0] + "\n\n--operator script|person (default "
                     "script): person hands the other flags to scripts/demonstrate.py (its --help)",
                     choices={"profile": PROFILES, "tasks": paper.TASKS}, repeat={"tasks": "task"})


def split_operator(argv: list[str]) -> tuple[str, list[str]]:
    """The --operator flag's value ('script' when absent) and the other flags."""
    rest, operator, i = [], "script", 0
    while i < len(argv):
        if argv[i] == "--operator":
            if i + 1 == len(argv):
                raise StageError("--operator takes script or person")
            operator, i = argv[i + 1], i + 2
            continue
        if argv[i].startswith("--operator="):
            operator = argv[i].split("=", 1)[1]
        else:
            rest.append(argv[i])
        i += 1
    check_choice("operator", operator, OPERATORS)
    return operator, rest


def cli_main(argv: list[str]) -> None:
    operator, rest = split_operator(argv)
    if operator == "person":  # one process: scripts/demonstrate.py's own parser and main
        demonstrate = load_script(Path(__file__).resolve().parent / "scripts" / "demonstrate.py",
                                  "demonstrate")
        demonstrate.main(demonstrate.parse_args(rest))
    else:
        main(parse_args(rest))


if __name__ == "__main__":
    run_stage(lambda: cli_main(sys.argv[1:]))
