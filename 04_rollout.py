"""Stage 4: closed-loop rollouts of every trained model for every z_cmd and weighting scheme.

The follower alone in the task scene, the model in the leader's place (common/evaluate/rollout.py): every
40 ms one batched policy call across all rollouts of a model, eq. (WAC) per rollout, and the
2 ms position/force controller on the resulting command. Each rollout is judged by the same
success check as the demonstrations and yields the features the MDE needs.

Rollouts per (task, model):
  grid      the paper's z_cmd grid (9 settings for the proposed models, 13 for the baselines),
            weighting 1/log(i+1) (eq. (WAC)), for INIT_SETS = 8 matched sets of initial conditions
            (every setting of a set starts from the same object offset and pose; set 0 is the
            paper's table, the sets together the intervals and the robustness table), and set 0
            again with the object at its nominal place (zero offset: what the unseen offset costs);
  starts    N_STARTS = 50 independent starts at neutral z (tables/starts.csv);
  chunking  wiping, proposed models: CHUNKING_TRIALS = 10 trials per weighting scheme (none,
            1/(i+1), exp(-m i), 1/log(i+1), and exp(-m i) at m = 0.1) in which z_cmd changes
            online once wiping is under way (common/evaluate/rollout.py SWITCH_SCHEDULES, times counted
            from the grasp), and each again as kind chunking_control with z_cmd held.

Inputs:  DIR/checkpoints/<task>/<model>/weights.pt
Outputs: DIR/rollouts/<task>/<model>/rollouts.csv      one row per rollout (docs/INTERFACES.md)
         DIR/rollouts/<task>/<model>/traces/<name>.npz  commanded and measured follower state
         DIR/rollouts/<task>/<model>/frames_success.png, frames_failure.png, online_switch.png
         DIR/rollouts/<task>/<model>/video_{success,failure,online_switch}.mp4  (not in smoke)
Each model's folder is written under a temporary name and renamed when complete.

Usage:  python 04_rollout.py [--profile cpu] [--run-dir DIR] [--task wiping] [--model act]
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# Headless frames and snapshots: mujoco picks its GL backend once, when first imported (through
# common.sim below), so a default set later would not count.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pandas as pd
import torch
from tqdm import tqdm

from common import cli, paper
from common.sim import tasks
from common.io import (PROFILES, StageError, check_at_least, check_choice, default_run_dir,
                       ensure_writable_dir, folder_in_place, pyplot, run_stage, save_figure, write_csv,
                       write_json, write_npz)
from common.learn.models import load_policy
from common.evaluate.rollout import (CHUNKING_TRIALS, EVAL_SEED0, FINGER_MODES, HORIZON_S, INIT_SETS,
                                     LEGACY_NUMERICS, N_STARTS, SWITCH_SCHEDULES, chunking_specs,
                                     command_jump, command_oscillation, eval_numerics, grid_specs,
                                     object_offset, run_batch, starts_specs, z_commanded_at)

SMOKE_HORIZON_S = 3.0  # smoke rollouts only check that the loop runs end to end


@dataclass
class Config:
    profile: str = "cpu"
    """smoke | cpu | paper"""
    run_dir: Path | None = None
    """run directory; default results/<profile>"""
    tasks: tuple = paper.TASKS
    """tasks to roll out"""
    models: tuple = paper.MODELS
    """models to roll out"""
    seed: int = EVAL_SEED0
    """first evaluation seed (initial pose and object jitter of each rollout)"""
    threads: int = 1
    """torch threads for the batched policy calls"""
    overwrite: bool = False
    """redo a (task, model) whose rollouts already exist"""
    no_videos: bool = False
    """write no MP4s (the smoke profile never writes them)"""
    jobs: int = 0
    """tasks rolled out at once in separate 1-thread processes (0 = 2 for cpu/paper, else 1)"""
    starts: int = -1
    """independent starts at neutral z (-1 = N_STARTS; the smoke profile runs 2); 0 = none"""
    no_zero_offset: bool = False
    """leave out set 0's repeat at zero object offset (read only by the main run's offset_cost)"""
    sets: int = -1
    """matched sets of the z_cmd grid (-1 = INIT_SETS; the smoke profile runs 1); 0 = no grid,
    as in the pilots of experiments/demos_ablation.toml, which read only the independent starts"""
    no_chunking: bool = False
    """leave out the online-switch trials and their controls (wiping, proposed models)"""
    finger: str = "model"
    """how the predicted finger angle is commanded: model (as predicted, the paper) or latch (open
    or closed with hysteresis, all models alike; common/evaluate/rollout.py FINGER_MODES)"""
    rollouts_dir: Path | None = None
    """where the rollouts go; default DIR/rollouts (a pilot's second finger mode goes beside it)"""
    starts_weighting: str = paper.DEFAULT_WEIGHTING
    """the chunk weighting of the independent starts (the paper's 1/log(i+1) in every table; another
    one only in a diagnostic pilot, experiments/placement_weighting.toml)"""

    def __post_init__(self):
        check_choice("profile", self.profile, PROFILES)
        for t in self.tasks:
            check_choice("task", t, paper.TASKS)
        for m in self.models:
            check_choice("model", m, paper.MODELS)
        check_choice("finger", self.finger, FINGER_MODES)
        check_choice("starts_weighting", self.starts_weighting, paper.WEIGHTINGS)
        check_at_least(self, 1, "threads")
        check_at_least(self, 0, "seed")
        check_at_least(self, 0, "jobs", note=" (0 = the profile's)")
        check_at_least(self, -1, "starts", note=" (-1 = the default, 0 = none)")
        if self.sets < -1:
            raise StageError(f"--sets must be >= 0 (or -1 for the default), got {self.sets}")
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))
        self.rollouts_dir = cli.as_path(self.rollouts_dir, self.run_dir / "rollouts")


def specs_for(cfg: Config, task: str, model: str) -> list:
    smoke = cfg.profile == "smoke"
    n_sets = cfg.sets if cfg.sets >= 0 else 1 if smoke else INIT_SETS
    specs = grid_specs(model, cfg.seed, n_sets, zero_offset_set=not cfg.no_zero_offset) if n_sets else []
    specs += starts_specs(cfg.seed, cfg.starts if cfg.starts >= 0 else 2 if smoke else N_STARTS,
                          cfg.starts_weighting)
    if task == "wiping" and model.endswith("_proposed") and not cfg.no_chunking:
        specs += chunking_specs(cfg.seed, 1 if smoke else CHUNKING_TRIALS)
    if smoke:  # a few rollouts per kind: the all-zero grid setting, two starts, one trial per scheme
        specs = [s for s in specs if s.kind != "grid" or (s.axis == 0 and s.init_set == 0)]
    return specs


def grasp_columns(ep: dict) -> dict:
    """The first grasp attempt of a rollout (tasks.grasp_attempts): hand-object offset at the
    moment the fingers close, and whether it took the object; NaN when the hand never closed."""
    attempts = tasks.grasp_attempts(ep)
    first = attempts[0] if attempts else tasks.NO_GRASP
    out = {"grasp_attempts": len(attempts)}
    for k, name in (("t_s", "close_t_s"), ("q8", "q8"), ("jaw_mm", "jaw_mm"),
                    ("across_mm", "across_mm"), ("along_hand_mm", "along_hand_mm")):
        out[f"grasp_{name}"] = round(first[k], 3)
    out["grasp_offset_mm"] = round(float(np.hypot(first["jaw_mm"], first["across_mm"])), 3)
    out["grasp_taken"] = first["taken"]
    return out


def switch_columns(r: dict) -> dict:
    """Every rollout: grasp_t_s, the first time the object is held; chunking trials: the
    (first) switch time, the command's jump in the second after the
    switch (and before it), and the wiping half-period and tau4 minimum before / after the switch
    (common/sim/tasks.py switch_response); NaN elsewhere."""
    s, ep = r["spec"], r["episode"]
    out = {"grasp_t_s": np.nan if r["grasp_t"] is None else round(r["grasp_t"], 3),
           "switch_t_s": np.nan, "switch_jump_rad": np.nan, "pre_switch_jump_rad": np.nan,
           "z1_after": np.nan, "z2_after": np.nan, "z3_after": np.nan}
    out.update({f"{w}_{k}": np.nan for w in ("pre", "post") for k in ("half_period_s", "tau4_min")})
    # How much the command shakes (common/evaluate/rollout.py command_oscillation): over the whole rollout
    # after its first second, and in a chunking trial during steady wiping before the switch
    # (grasp + 1 s to the switch) and after it.
    out["cmd_osc_rad"] = command_oscillation(ep, 1.0)
    out["cmd_osc_pre_rad"] = out["cmd_osc_post_rad"] = np.nan
    if not s.kind.startswith("chunking") or not r["switch_times"]:
        return out
    t1 = r["switch_times"][0]
    t_to = r["switch_times"][1] if len(r["switch_times"]) > 1 else None
    out["switch_t_s"] = round(t1, 3)
    # the z commanded after the switch, as recorded (a no-switch control holds its first z)
    z_after = z_commanded_at(ep, t1 + paper.LEARNING_PERIOD_S)
    out.update({f"z{k + 1}_after": float(v) for k, v in enumerate(z_after)})
    out["switch_jump_rad"], out["pre_switch_jump_rad"] = command_jump(ep, t1)
    out["cmd_osc_pre_rad"] = command_oscillation(ep, r["grasp_t"] + 1.0, t1)
    out["cmd_osc_post_rad"] = command_oscillation(ep, t1)
    out.update(tasks.switch_response(ep, t1, r["grasp_t"], t_to=t_to))
    return out


def plot_online_switch(task: str, results: list, path: Path) -> None:
    """Commanded z against the measured wiping coordinate and tau4 in the online-switch trials."""
    plt = pyplot()
    chunk = [r for r in results if r["spec"].kind == "chunking"
             and r["spec"].exp_m == paper.EXP_WEIGHT_M]  # the m = 0.1 trials are in the records
    weightings = [w for w in paper.WEIGHTINGS if any(r["spec"].weighting == w for r in chunk)]
    trials = sorted({r["spec"].trial for r in chunk})[:len(SWITCH_SCHEDULES)]  # one per schedule
    if not chunk:
        return
    fig, axes = plt.subplots(3, len(trials), figsize=(3.6 * len(trials), 7), sharex=True, squeeze=False)
    colors = {"none": "tab:gray", "inv": "tab:blue", "exp": "tab:green", "invlog": "tab:red"}
    for j, k in enumerate(trials):
        for r in chunk:
            if r["spec"].trial != k:
                continue
            ep, w = r["episode"], r["spec"].weighting
            ok = "ok" if not r["failure_reason"] else "fail"
            axes[0, j].plot(ep["time_s"], ep["state"][:, tasks.Q1], color=colors[w], lw=0.9,
                            label=f"{paper.WEIGHTING_LABELS[w]} ({ok})")
            axes[1, j].plot(ep["time_s"], ep["state"][:, tasks.TAU4], color=colors[w], lw=0.9)
            zc = ep["z_cmd"]
            axes[2, j].plot(ep["time_s"][:len(zc)], zc[:, 0], "-", color=colors[w], lw=0.9)
            axes[2, j].plot(ep["time_s"][:len(zc)], zc[:, 1], "--", color=colors[w], lw=0.9)
            for ts in r["switch_times"]:
                for row in range(3):
                    axes[row, j].axvline(ts, color=colors[w], lw=0.5, alpha=0.5)
        ref = next(r for r in chunk if r["spec"].trial == k)
        axes[0, j].set_title(ref["spec"].schedule_text(), fontsize=8)
        axes[2, j].set_xlabel("time (s)")
    axes[0, 0].set_ylabel("q1 (rad), wiping coordinate")
    axes[1, 0].set_ylabel("tau4 (N m)")
    axes[2, 0].set_ylabel("z_cmd: z1 physical (-), z2 temporal (--)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{task}: online directive changes, weightings {', '.join(weightings)}")
    save_figure(path, fig)


def render_frames(task: str, results: list, out: Path) -> None:
    """A few rendered frames of one successful and one failed rollout (EGL)."""
    try:
        from common.sim.render import render_states
    except Exception as err:
        print(f"warning: no rendering ({err})", file=sys.stderr)
        return
    for tag, pick in (("success", lambda r: not r["failure_reason"]), ("failure", lambda r: bool(r["failure_reason"]))):
        r = next((r for r in results if pick(r)), None)
        if r is None:
            continue
        ep = r["episode"]
        idx = list(np.linspace(0, len(ep["time_s"]) - 1, 4).astype(int))
        title = f"{r['spec'].name}: {r['failure_reason'] or 'success'}"
        try:
            render_states(task, ep, idx, out / f"frames_{tag}.png",
                          titles=[f"{title}\nt = {ep['time_s'][i]:.1f} s" for i in idx])
        except Exception as err:  # no GL here: the records are still complete
            print(f"warning: no frames rendered ({type(err).__name__}: {err})", file=sys.stderr)
            return


def video_picks(results: list) -> dict[str, dict]:
    """Which rollouts get a video: the first successful and the first failed grid rollout (as
    frames_*.png), and the online-switch trial neutral -> fast+strong -> neutral under the
    paper's weighting, when the model ran it."""
    grid = [r for r in results if r["spec"].kind == "grid"]
    picks = {"success": next((r for r in grid if not r["failure_reason"]), None),
             "failure": next((r for r in grid if r["failure_reason"]), None),
             "online_switch": next((r for r in results if r["spec"].kind == "chunking"
                                    and r["spec"].weighting == paper.DEFAULT_WEIGHTING
                                    and len(r["spec"].schedule) > 1), None)}
    return {k: r for k, r in picks.items() if r is not None}


def render_videos(task: str, model: str, results: list, out: Path) -> None:
    """video_<kind>.mp4 of the rollouts video_picks chooses (EGL and imageio-ffmpeg)."""
    try:
        from common.sim.render import write_video
        for kind, r in video_picks(results).items():
            caption = (f"{paper.MODEL_LABELS[model]} {r['spec'].name}: "
                       f"{r['failure_reason'] or 'success'}")
            write_video(task, r["episode"], out / f"video_{kind}.mp4", caption)
    except Exception as err:  # no GL or no ffmpeg here: the records are still complete
        print(f"warning: no videos ({type(err).__name__}: {err})", file=sys.stderr)


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def not_done_reason(final: Path, ckpt: Path) -> str:
    """Why the rollouts in `final` must be (re)done; "" when they are complete for `ckpt`.

    Complete means: rollouts.csv, every trace it lists (a fresh clone has the committed records but
    not the traces), and, when info.json recorded it, the same checkpoint as now."""
    table = final / "rollouts.csv"
    if not table.exists():
        return "not run"
    traces = pd.read_csv(table)["trace"]
    if not all((final / t).exists() for t in traces):
        return "records without their traces"
    info_path = final / "info.json"
    info = json.loads(info_path.read_text()) if info_path.exists() else {}
    if "checkpoint_sha256" in info and ckpt.exists() and info["checkpoint_sha256"] != file_sha256(ckpt):
        return "the checkpoint changed since"
    numerics = info.get("eval_numerics", LEGACY_NUMERICS)
    if "checkpoint_sha256" in info and numerics != eval_numerics():
        return f"evaluated under other numerics ({numerics})"
    return ""


def checkpoint_path(cfg: Config, task: str, model: str) -> Path:
    """The weights-only checkpoint (03_train.py writes it beside model.pt; it is committed)."""
    return cfg.run_dir / "checkpoints" / task / model / "weights.pt"


def rollout_model(cfg: Config, task: str, model: str) -> dict:
    """Roll out one (task, model); main() has checked that its checkpoint exists."""
    ckpt = checkpoint_path(cfg, task, model)
    with folder_in_place(cfg.rollouts_dir / task / model) as tmp:
        info, frame = _rollouts_into(cfg, task, model, ckpt, tmp)
    ok = int(frame["success"].sum())
    reasons = frame.loc[~frame["success"], "failure_reason"].value_counts().to_dict()
    print(f"04_rollout {task}/{model}: {ok}/{len(frame)} successful in {info['wall_s']:.0f} s "
          f"({info['sim_s_per_wall_s']:.1f} sim-s per wall-s)" + (f"; failures: {reasons}" if reasons else ""))
    return info


def _rollouts_into(cfg: Config, task: str, model: str, ckpt: Path, tmp: Path):
    policy = load_policy(ckpt, device="cpu")
    specs = specs_for(cfg, task, model)
    horizon = SMOKE_HORIZON_S if cfg.profile == "smoke" else HORIZON_S[task]
    n_learn = int(round(horizon / paper.LEARNING_PERIOD_S))
    t0 = time.perf_counter()
    with tqdm(total=n_learn, desc=f"rollout {task}/{model} x{len(specs)}", unit="step",
              disable=not sys.stderr.isatty()) as bar:
        results = run_batch(task, policy, specs, horizon_s=horizon, progress=bar, finger=cfg.finger)
    wall = time.perf_counter() - t0
    rows = []
    for r in results:
        s, ep = r["spec"], r["episode"]
        trace = f"traces/{s.name}.npz"
        write_npz(tmp / trace, **{k: v for k, v in ep.items() if k != "unstable"},
                  unstable=np.str_(ep["unstable"]), failure_reason=np.str_(r["failure_reason"]),
                  weighting=np.str_(s.weighting), seed=np.int64(s.seed),
                  switch_times=np.asarray(r["switch_times"], np.float64))
        dx, dy = object_offset(task, s)
        row = {"task": task, "model": model, "kind": s.kind, "trial": s.trial, "axis": s.axis,
               "z1": s.z[0], "z2": s.z[1], "z3": s.z[2], "z_schedule": s.schedule_text(),
               "weighting": s.weighting, "exp_m": s.exp_m, "seed": s.seed,
               "init_set": s.init_set, "init_seed": s.seed, "zero_offset": s.zero_offset,
               "object_dx_mm": round(1000 * dx, 3), "object_dy_mm": round(1000 * dy, 3),
               "success": not r["failure_reason"],
               "failure_reason": r["failure_reason"], "duration_s": round(r["duration_s"], 3)}
        for d in paper.DIRECTIVES[task]:
            row[f"feature_{d}"] = r["features"][d]
        row.update(switch_columns(r))
        row.update(grasp_columns(ep))
        row["trace"] = trace
        rows.append(row)
    frame = pd.DataFrame(rows)
    write_csv(tmp / "rollouts.csv", frame)
    plot_online_switch(task, results, tmp / "online_switch.png")
    render_frames(task, results, tmp)
    if cfg.profile != "smoke" and not cfg.no_videos:
        render_videos(task, model, results, tmp)
    sim_s = sum(r["duration_s"] for r in results)
    info = {"stage": "04_rollout", "task": task, "model": model, "profile": cfg.profile,
            "seed0": cfg.seed, "finger": cfg.finger, "n_rollouts": len(results), "wall_s": wall, "sim_s": sim_s,
            "sim_s_per_wall_s": sim_s / wall, "checkpoint": str(ckpt),
            "checkpoint_sha256": file_sha256(ckpt), "eval_numerics": eval_numerics()}
    write_json(tmp / "info.json", info)
    return info, frame


def main(cfg: Config) -> None:
    torch.set_num_threads(cfg.threads)
    for task in cfg.tasks:  # every input before anything is written
        for model in cfg.models:
            ckpt = checkpoint_path(cfg, task, model)
            if not ckpt.exists():
                raise StageError(f"missing checkpoint {ckpt} (run 03_train.py first; it writes "
                                 f"weights.pt, also from an older model.pt)")
    ensure_writable_dir(cfg.rollouts_dir)
    t0 = time.perf_counter()
    jobs = cfg.jobs or (1 if cfg.profile == "smoke" else 2)
    if jobs > 1 and len(cfg.tasks) > 1:
        # One process per task: the simulation is single-threaded Python, so two tasks on two
        # cores take the time of the longer one (wiping: ~800 rollouts, pick-and-place ~600).
        cli.run_per_task(__file__, {task: dataclasses.replace(cfg, tasks=(task,), jobs=1)
                                    for task in cfg.tasks}, "rollouts", REPEAT)
        print(f"04_rollout: {len(cfg.tasks)} tasks in {time.perf_counter() - t0:.0f} s")
        return
    n = 0
    for task in cfg.tasks:
        for model in cfg.models:
            final = cfg.rollouts_dir / task / model
            reason = not_done_reason(final, checkpoint_path(cfg, task, model))
            if not reason and not cfg.overwrite:
                print(f"04_rollout {task}/{model}: already done ({final}); --overwrite to redo")
                continue
            if reason not in ("", "not run"):
                print(f"04_rollout {task}/{model}: redoing ({reason})")
            n += rollout_model(cfg, task, model)["n_rollouts"]
    print(f"04_rollout: {n} rollouts in {time.perf_counter() - t0:.0f} s -> {cfg.rollouts_dir}")


REPEAT = {"tasks": "task", "models": "model"}  # list fields and their repeatable flags


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n")[0],
                     choices={"profile": PROFILES, "tasks": paper.TASKS, "models": paper.MODELS,
                              "finger": FINGER_MODES, "starts_weighting": paper.WEIGHTINGS},
                     repeat=REPEAT)


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
