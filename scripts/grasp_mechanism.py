"""Where the grasp fails, and why: the hand and the finger around the first closing, in closed loop
against the demos, and how far the measured arm lags its command then, against the demos replayed
blind through the same loop (the oracle's replay, scripts/oracle.py).

For each model's independent starts (kind 'starts'; successes and failures apart) and each demo,
around the first closing (tasks.first_grasp_attempt: the measured finger angle falls through
robot.GRASP_ATTEMPT_BELOW), from 1 s before to 1 s after:
  - the hand's height above the object (hand grasp site z - object z, mm) and its speed (mm/s);
  - the finger: commanded (rollouts: the ensembled command's q8; demos: the leader's q8, the
    4-channel law's command) and measured angle.
The lag: the delay tau (0-400 ms, 4 ms steps on the 25 Hz samples, linearly interpolated) that
best aligns the measured arm joints with their command over the second before the closing,
min over tau of RMS(q_meas(t) - q_cmd(t - tau)); and the arm's command error at the closing,
max over joints |q_cmd - q_meas| (mrad). The same for the oracle's replays of the first successful
demo of each level combination from the demo's own start.

Inputs:  DIR/rollouts/<task>/<model>/{rollouts.csv, traces/*.npz} (04_rollout.py),
         DIR/data/<task>/demos/episode_*.npz (01_collect.py)
Outputs: DIR/tables/grasp_mechanism_<task>.png   one column per model: height, speed, finger
         DIR/tables/grasp_mechanism.{md,csv}      per model and the demos / oracle: closings, the
                                                  hand at the closing, the lag and the error
Usage:   .venv/bin/python scripts/grasp_mechanism.py --run-dir results/cpu [--task pick_and_place]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import rollout, tables  # noqa: E402
from common.io import StageError, load_script, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402
from common.sim import tasks  # noqa: E402
from common.sim.demos import episode_paths  # noqa: E402

ORDER = ("cvae_lstm", "cvae_lstm_proposed", "act", "act_proposed")
SPAN_S = 1.0  # the window: this long before and after the first closing
LAG_STEP_S = 0.004  # the lag search's resolution (s)
LAGS_S = np.arange(0.0, 0.4001, LAG_STEP_S)
ARM = slice(0, 7)


def _oracle():
    return load_script(ROOT / "scripts" / "oracle.py", "oracle_script")


def around_closing(t: np.ndarray, ep: dict, q8_cmd: np.ndarray) -> dict | None:
    """The window's curves of one episode, time from its first closing; None if it never closed."""
    t0 = tasks.first_grasp_attempt(ep)["t_s"]
    if not np.isfinite(t0):
        return None
    hand, obj = np.asarray(ep["hand_pos"], float), np.asarray(ep["object_pos"], float)
    speed = np.r_[0.0, np.linalg.norm(np.diff(hand, axis=0), axis=1) / np.diff(t)]
    sel = (t >= t0 - SPAN_S) & (t <= t0 + SPAN_S)
    k = int(np.argmin(np.abs(t - t0)))
    return dict(t=t[sel] - t0, height_mm=1000 * (hand[sel, 2] - obj[sel, 2]),
                speed_mm_s=1000 * speed[sel], q8_cmd=q8_cmd[sel],
                q8=np.asarray(ep["state"], float)[sel, 7], t_close=t0,
                height_at_close_mm=1000 * float(hand[k, 2] - obj[k, 2]),
                speed_at_close_mm_s=1000 * float(speed[k]))


def lag_and_error(t: np.ndarray, q_cmd: np.ndarray, q_meas: np.ndarray, t0: float) -> tuple[float, float]:
    """(lag s, max |error| at the closing, mrad) of the arm over the second before t0."""
    if not np.isfinite(t0):
        return float("nan"), float("nan")
    grid = np.arange(max(t[0] + LAGS_S[-1], t0 - SPAN_S), t0, 0.004)
    if len(grid) < 10:
        return float("nan"), float("nan")
    meas = np.stack([np.interp(grid, t, q_meas[:, j]) for j in range(q_meas.shape[1])], 1)
    rms = [np.sqrt(np.mean((meas - np.stack([np.interp(grid - lag, t, q_cmd[:, j])
                                             for j in range(q_cmd.shape[1])], 1)) ** 2))
           for lag in LAGS_S]
    k = int(np.argmin(np.abs(t - t0)))
    return float(LAGS_S[int(np.argmin(rms))]), 1000 * float(np.max(np.abs(q_cmd[k] - q_meas[k])))


def rollout_curves(run_dir: Path, task: str, model: str) -> list[dict]:
    folder = run_dir / "rollouts" / task / model
    if not (folder / "rollouts.csv").exists():
        return []
    frame = pd.read_csv(folder / "rollouts.csv", keep_default_na=False)
    out = []
    for r in frame[frame["kind"] == "starts"].itertuples():
        path = folder / r.trace
        if not path.exists():
            raise StageError(f"{path} missing: the traces are not committed; roll out again "
                             f"(04_rollout.py --overwrite --task {task} --model {model})")
        with np.load(path) as d:
            ep = {k: d[k] for k in d.files}
        t, cmd = ep["time_s"], np.asarray(ep["command"], float)
        n = min(len(t), len(cmd))  # the command of step i is what the follower tracks after t_i
        ep = {k: (v[:n] if np.ndim(v) and len(v) == len(t) else v) for k, v in ep.items()}
        c = around_closing(t[:n], ep, cmd[:n, 7])
        lag, err = lag_and_error(t[:n], cmd[:n, ARM], np.asarray(ep["state"], float)[:, ARM],
                                 c["t_close"] if c else float("nan"))
        out.append(dict(who=model, success=bool(r.success), reason=r.failure_reason, curves=c,
                        lag_s=lag, error_mrad=err, trace=path))
    return out


def demo_curves(run_dir: Path, task: str) -> list[dict]:
    out = []
    for path in episode_paths(run_dir / "data" / task):
        with np.load(path) as d:
            ep = {k: d[k] for k in d.files}
        t, lead = ep["time_s"], np.asarray(ep["leader_state"], float)
        c = around_closing(t, ep, lead[:, 7])
        lag, err = lag_and_error(t, lead[:, ARM], np.asarray(ep["state"], float)[:, ARM],
                                 c["t_close"] if c else float("nan"))
        out.append(dict(who="demos", success=bool(ep["success"]), reason="", curves=c, lag_s=lag,
                        error_mrad=err))
    return out


def oracle_lags(run_dir: Path, task: str) -> list[dict]:
    """The first successful demo of each level combination replayed blind from its own start."""
    oracle = _oracle()
    demos = oracle.pick_demos(run_dir, task)
    specs = [rollout.RolloutSpec(f"oracle_{k}", "grid", 0, (0.0, 0.0, 0.0), paper.DEFAULT_WEIGHTING, 0)
             for k in sorted(demos)]
    starts = [(demos[k]["q0"], demos[k]["object_xy"]) for k in sorted(demos)]
    res = rollout.run_batch(task, oracle.OraclePolicy([demos[k]["state"] for k in sorted(demos)]),
                            specs, starts=starts)
    out = []
    for r in res:
        ep = r["episode"]
        t, cmd = ep["time_s"], np.asarray(ep["command"], float)
        n = min(len(t), len(cmd))
        t0 = tasks.first_grasp_attempt(ep)["t_s"]
        lag, err = lag_and_error(t[:n], cmd[:n, ARM], np.asarray(ep["state"], float)[:n, ARM], t0)
        out.append(dict(who="oracle", success=not r["failure_reason"], reason=r["failure_reason"],
                        curves=None, lag_s=lag, error_mrad=err))
    return out


def summary(task: str, groups: dict[str, list[dict]]) -> pd.DataFrame:
    rows = []
    for who, eps in groups.items():
        for outcome in ("success", "failure"):
            sel = [e for e in eps if e["success"] == (outcome == "success")]
            closed = [e for e in sel if e["curves"] is not None]
            med = lambda v: float(np.nanmedian(v)) if len(v) and np.isfinite(v).any() else float("nan")  # noqa: E731
            rows.append(dict(task=task, who=who, outcome=outcome, n=len(sel),
                             closed=sum(e["curves"] is not None for e in sel) if who != "oracle"
                             else sum(np.isfinite(e["lag_s"]) for e in sel),
                             t_close_s=med([e["curves"]["t_close"] for e in closed]),
                             height_at_close_mm=med([e["curves"]["height_at_close_mm"] for e in closed]),
                             speed_at_close_mm_s=med([e["curves"]["speed_at_close_mm_s"] for e in closed]),
                             lag_ms=1000 * med(np.array([e["lag_s"] for e in sel])),
                             error_at_close_mrad=med(np.array([e["error_mrad"] for e in sel])),
                             reasons="; ".join(f"{v}x {k}" for k, v in pd.Series(
                                 [e["reason"] for e in sel if e["reason"]]).value_counts().items())))
    return pd.DataFrame(rows)


def figure(task: str, groups: dict[str, list[dict]], path: Path) -> None:
    plt = pyplot()
    models = [m for m in ORDER if m in groups]
    fig, axes = plt.subplots(3, len(models), figsize=(3.6 * len(models), 7.5), squeeze=False,
                             sharex=True)
    demos = [e["curves"] for e in groups["demos"] if e["curves"] is not None]
    for j, m in enumerate(models):
        col = axes[:, j]
        for c in demos:
            col[0].plot(c["t"], c["height_mm"], color="0.75", lw=0.6)
            col[1].plot(c["t"], c["speed_mm_s"], color="0.75", lw=0.6)
            col[2].plot(c["t"], c["q8"], color="0.75", lw=0.6)
        for e in groups[m]:
            c = e["curves"]
            if c is None:
                continue
            color = "tab:green" if e["success"] else "tab:red"
            col[0].plot(c["t"], c["height_mm"], color=color, lw=0.7, alpha=0.6)
            col[1].plot(c["t"], c["speed_mm_s"], color=color, lw=0.7, alpha=0.6)
            col[2].plot(c["t"], c["q8"], color=color, lw=0.7, alpha=0.6)
            col[2].plot(c["t"], c["q8_cmd"], color=color, lw=0.6, alpha=0.5, ls="--")
        n_ok = sum(e["success"] for e in groups[m])
        col[0].set_title(f"{paper.MODEL_LABELS[m]} ({n_ok}/{len(groups[m])} ok)", fontsize=9)
        col[2].set_xlabel("time from the first closing (s)")
        for ax in col:
            ax.axvline(0, color="k", lw=0.5)
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("hand above object (mm)")
    axes[1, 0].set_ylabel("hand speed (mm/s)")
    axes[2, 0].set_ylabel("finger q8 (rad)")
    fig.suptitle(f"{task}: successes (green), failures (red), demos (grey); finger: measured "
                 f"(solid), commanded (dashed)", fontsize=10)
    fig.tight_layout()
    save_figure(path, fig)


def markdown(frame: pd.DataFrame) -> str:
    head = ["task", "who", "outcome", "n", "closed", "closing at (s)", "hand above object (mm)",
            "hand speed (mm/s)", "arm lag (ms)", "arm error at closing (mrad)", "failures"]
    rows = [[r.task, paper.MODEL_LABELS.get(r.who, r.who), r.outcome, str(r.n), str(r.closed),
             tables.num(r.t_close_s), tables.num(r.height_at_close_mm, "{:.1f}"),
             tables.num(r.speed_at_close_mm_s, "{:.0f}"), tables.num(r.lag_ms, "{:.0f}"),
             tables.num(r.error_at_close_mrad, "{:.1f}"), r.reasons or "-"]
            for r in frame.itertuples() if r.n]
    return tables.markdown(
        "The grasp around the first closing: medians per model and outcome, the demos and the "
        "oracle's replays", head, rows,
        "Generated by scripts/grasp_mechanism.py from the independent starts' traces and the demos. "
        "Arm lag: the delay that best aligns the measured arm joints with their command over the "
        "second before the closing (demos: the leader as the command; oracle: a demo replayed blind "
        "through the closed loop).")


def main(args) -> None:
    run_dir = Path(args.run_dir)
    frames = []
    for task in args.task or paper.TASKS:
        groups = {m: rollout_curves(run_dir, task, m) for m in ORDER}
        groups = {m: g for m, g in groups.items() if g}
        if not groups:
            raise StageError(f"no rollouts with independent starts under {run_dir}/rollouts/{task}")
        groups["demos"] = demo_curves(run_dir, task)
        groups["oracle"] = oracle_lags(run_dir, task)
        figure(task, groups, run_dir / "tables" / f"grasp_mechanism_{task}.png")
        frames.append(summary(task, groups))
    frame = pd.concat(frames, ignore_index=True)
    write_csv(run_dir / "tables" / "grasp_mechanism.csv", frame)
    write_text(run_dir / "tables" / "grasp_mechanism.md", markdown(frame))
    print(markdown(frame))


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu")
    ap.add_argument("--task", action="append", choices=paper.TASKS)
    run_stage(lambda: main(ap.parse_args()))
