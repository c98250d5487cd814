"""The ceiling of closed-loop imitation here: a replay "policy" that returns recorded demos.

For each of the 9 level combinations of a task, the oracle's chunk at learning step t is the
recorded follower states t .. t+W-1 of one successful demo of that combination (aligned by time,
blind to the state and to the object, like the proprioceptive policies). It runs through the same
rollout loop, ensembler (1/log(i+1)), position/force controller and success checks as the models,
from three kinds of start:
  demo start   the demo's own start pose and object position (nothing differs from the demo: this
               must pass ~100%, else the simulator or the checks are wrong);
  nominal      the object at its nominal place and the home pose (what the demo's own +-1 cm
               object offset costs a replay that cannot see the object);
  rollout k    the initial conditions of the models' matched set k (common/evaluate/rollout.py grid_specs).

Inputs:  DIR/data/<task>/demos/episode_*.npz (01_collect.py)
Outputs: DIR/oracle/<task>/oracle.csv   one row per oracle rollout (levels, start, success, offsets,
                                        the first grasp attempt's hand-object offset)
         DIR/tables/oracle.{md,csv}     TSR per task and start
         DIR/tables/oracle_state_gap.md the replays' follower state against the demos', in training
                                        stds (what the controller alone changes in the policy's input)
Usage:   .venv/bin/python scripts/oracle.py --run-dir results/cpu [--task wiping]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.sim import robot, scripted_operator as op, tasks  # noqa: E402
from common.sim.demos import episode_paths  # noqa: E402
from common.evaluate import metrics, rollout, tables  # noqa: E402
from common.sim.bilateral import leader_as_command  # noqa: E402
from common.learn.dataset import dataset_path, load_dataset  # noqa: E402
from common.io import StageError, check_at_least, run_stage, write_csv, write_text  # noqa: E402

EVAL_SEED0 = rollout.EVAL_SEED0  # the models' matched sets of initial conditions
# A replay whose chunks are the demo's *leader* states (with the leader's torque negated): the
# command the 4-channel law gave the follower during the demo, the target of Bi-ACT and of the
# authors' earlier work; our models (docs/DESIGN.md) predict the follower's own states instead.
LEADER_START = "demo start, leader as command"


class OraclePolicy:
    """Chunk t of env i = demo i's recorded states t .. t+W-1 (the last state repeated)."""
    window = paper.WINDOW

    def __init__(self, demo_states: list[np.ndarray]):
        self.future = [np.concatenate([s, np.repeat(s[-1:], self.window, axis=0)]) for s in demo_states]
        self.t = 0

    def predict(self, states, z):
        t, self.t = self.t, self.t + 1
        chunks = []
        for f in self.future:
            k = min(t, len(f) - self.window)
            chunks.append(f[k:k + self.window])
        return np.stack(chunks)


def pick_demos(run_dir: Path, task: str) -> dict[tuple, dict]:
    """The first successful demo of each level combination."""
    task_dir = run_dir / "data" / task
    files = episode_paths(task_dir)
    if not files:
        raise StageError(f"no demos in {task_dir / 'demos'} (run 01_collect.py first)")
    out = {}
    for path in files:
        with np.load(path) as d:
            levels = tuple(float(v) for v in d["levels"])
            if levels in out or not bool(d["success"]):
                continue
            out[levels] = {"path": path.name, "state": d["state"].astype(np.float64),
                           "time_s": d["time_s"].astype(np.float64), "held": d["held"],
                           "grasp_gap": d["grasp_gap"],
                           # The leader as the command (Bi-ACT's target): [q_l, dq_l, -tau_l],
                           # what the 4-channel law gave the follower in the demo.
                           "leader_command": leader_as_command(d["leader_state"]).astype(np.float64),
                           "q0": d["state"][0, :8].astype(np.float64),
                           "object_xy": d["object_pos"][0, :2].astype(np.float64)}
    return out


def oracle_task(run_dir: Path, task: str, n_sets: int) -> pd.DataFrame:
    demos = pick_demos(run_dir, task)
    base = robot.nominal_object_xy(task)
    own = lambda d: (d["q0"], d["object_xy"])  # noqa: E731
    starts = {"demo start": own, LEADER_START: own,
              "nominal": lambda d: (op.HOME_Q.astype(float), base)}
    for k in range(n_sets):
        starts[f"rollout set {k}"] = lambda d, k=k: rollout.initial_conditions(task, EVAL_SEED0 + k)
    specs, inits, meta = [], [], []
    for name, start in starts.items():
        for levels, d in sorted(demos.items()):
            specs.append(rollout.RolloutSpec(f"oracle_{levels}", "grid", 0, (0.0, 0.0, 0.0),
                                             paper.DEFAULT_WEIGHTING, 0))
            q0, obj = start(d)
            inits.append((q0, obj))
            meta.append((name, levels, d))
    t0 = time.perf_counter()
    commands = [d["leader_command"] if name == LEADER_START else d["state"] for name, _, d in meta]
    results = rollout.run_batch(task, OraclePolicy(commands), specs, starts=inits)
    std = state_std(run_dir, task, [d["state"] for d in demos.values()])
    rows = []
    for (name, levels, d), (q0, obj), r in zip(meta, inits, results):
        rel = 1000 * (np.asarray(obj) - d["object_xy"])
        first = tasks.first_grasp_attempt(r["episode"])
        rows.append({"task": task, "start": name, "level_1": levels[0], "level_2": levels[1],
                     "demo": d["path"], "success": not r["failure_reason"],
                     "failure_reason": r["failure_reason"],
                     "object_vs_demo_dx_mm": round(float(rel[0]), 2),
                     "object_vs_demo_dy_mm": round(float(rel[1]), 2),
                     "object_vs_demo_mm": round(float(np.hypot(*rel)), 2),
                     "grasp_jaw_mm": first["jaw_mm"],
                     "grasp_across_mm": first["across_mm"],
                     "grasp_along_hand_mm": first["along_hand_mm"],
                     "grasp_taken": first["taken"],
                     **(state_gap(d, r["episode"], std) if name in (
                         "demo start", LEADER_START) else {})})
    print(f"oracle {task}: {len(rows)} rollouts in {time.perf_counter() - t0:.0f} s")
    return pd.DataFrame(rows)


# State channels the policy reads, for the replay's state gap (columns of s = [q, dq, tau]).
GAP_CHANNELS = {"q arm": tasks.Q_ARM, "q8": [tasks.Q8], "dq arm": tasks.DQ_ARM,
                "tau arm": tasks.TAU_ARM, "tau8": [tasks.TAU8]}


def state_std(run_dir: Path, task: str, demo_states: list[np.ndarray]) -> np.ndarray:
    """The normalisation std the models were trained with (02_label.py), or the demos' own."""
    path = dataset_path(run_dir, task)
    if path.exists():
        return load_dataset(path).std.astype(np.float64)
    return np.concatenate(demo_states).std(axis=0) + 1e-9


def state_gap(demo: dict, ep: dict, std: np.ndarray) -> dict:
    """RMS of (replayed - recorded) follower state per channel group, in training stds (what the
    policy's input differs by although the command is the demo itself), over the approach: from
    the start until the demo's fingers close."""
    close = tasks.first_grasp_attempt(demo)
    t = np.asarray(demo["time_s"])
    n = min(len(ep["state"]), int(np.searchsorted(t, close["t_s"])) if np.isfinite(close["t_s"]) else len(t))
    gap = (np.asarray(ep["state"][:n]) - demo["state"][:n]) / std
    return {f"gap_{k.replace(' ', '_')}": round(float(np.sqrt((gap[:, c] ** 2).mean())), 4)
            for k, c in GAP_CHANNELS.items()}


def gap_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    rows = []
    replays = frame[frame["start"].isin(["demo start", LEADER_START])]
    for (task, start), g in replays.groupby(["task", "start"], sort=False):
        command = "leader's states" if start == LEADER_START else "follower's states (ours)"
        rows.append([task, command, str(len(g))] + [f"{g['gap_' + k.replace(' ', '_')].median():.3f}"
                                                    for k in GAP_CHANNELS])
    footer = (f"Generated by scripts/oracle.py from {run_dir}: the replays from each demo's own "
              "start, the command being the demo's recorded follower states (what our models "
              "predict) or its leader states with the leader's torque negated (what the 4-channel "
              "law gave the follower); the plant and the controller alone make the difference; RMS of (measured - recorded) state over the "
              "approach (start to the demo's closing), per channel group, in the training "
              "normalisation's std (1 = one std of the training data), median over the replays.")
    return tables.markdown("What a perfect replay hands the policy: the follower's state against "
                           "the demo's, in training stds", ["task", "command", "replays"] + list(GAP_CHANNELS),
                           rows, footer)


def summary(frame: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (task, start), g in frame.groupby(["task", "start"], sort=False):
        k, n, pct = metrics.tsr(g["success"])
        rows.append({"task": task, "start": start, "k": k, "n": n, "tsr": pct,
                     "mean_object_vs_demo_mm": float(g["object_vs_demo_mm"].mean()),
                     "failures": "; ".join(f"{c}x {r}" for r, c in
                                           g.loc[~g["success"], "failure_reason"].value_counts().items())})
    return pd.DataFrame(rows)


def markdown(summ: pd.DataFrame, run_dir: Path) -> str:
    rows = [[r.task, r.start, tables.tsr_text(r.k, r.n), f"{r.mean_object_vs_demo_mm:.1f}",
             r.failures or "-"] for r in summ.itertuples()]
    head = ["task", "start", "TSR", "object offset from the demo's (mean, mm)", "failures"]
    footer = (f"Generated by scripts/oracle.py from {run_dir}/data: one successful demo per "
              "level combination (9 per task), its recorded follower states returned as the chunks "
              "(time-aligned, blind to the state), weighting 1/log(i+1), the models' controller and "
              "success checks. 'demo start': the demo's own pose and object position ('leader as "
              "command': the chunks are the demo's leader states, torque negated, instead); 'nominal': "
              "home pose, object at its nominal place; 'rollout set k': the models' matched "
              "initial conditions k.")
    return tables.markdown("Oracle: recorded demos replayed through the rollout loop (the ceiling "
                           "of a blind, perfect imitator)", head, rows, footer)


def main(args) -> None:
    check_at_least(args, 0, "sets")
    run_dir = Path(args.run_dir)
    task_list = [args.task] if args.task else list(paper.TASKS)
    frames = []
    for task in task_list:
        f = oracle_task(run_dir, task, args.sets)
        write_csv(run_dir / "oracle" / task / "oracle.csv", f)
        frames.append(f)
    every = pd.concat(frames)
    summ = summary(every)
    write_csv(run_dir / "tables" / "oracle.csv", summ)
    md = markdown(summ, run_dir)
    write_text(run_dir / "tables" / "oracle.md", md)
    write_text(run_dir / "tables" / "oracle_state_gap.md", gap_markdown(every, run_dir))
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--task", choices=paper.TASKS, default=None)
    ap.add_argument("--sets", type=int, default=rollout.INIT_SETS,
                    help="matched sets of the models' initial conditions to replay from")
    run_stage(lambda: main(ap.parse_args()))
