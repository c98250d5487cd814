"""The leader-target pilot (issue 34 item 6; paper.CHOICES["target"]): does predicting the leader's
states as the command change the grasp it commands?

The demos study's jobs (experiments/demos_seeds.toml) train ACT and CVAE-LSTM on the same
person's demos with either target: case person (the follower's next states, the paper's
reading) and case person_leader_target (03_train.py --target leader, the reading of
bilateral-control imitation learning, the authors' earlier work and Bi-ACT). For each, pooled over
its training seeds and the 50 development starts of each, around the first closing of every
rollout (scripts/grasp_mechanism.py's window and definitions):
  - how high the hand is above the block when the finger closes (mm, median);
  - how long the finger's command takes to close: from 10% to 90% of its fall between its value
    1 s before the closing and its lowest in the second after (ms, median; the ensembled
    command's q8), beside the same for the demos' leader (the 4-channel law's command) and the
    demos' follower (the measured finger, which the follower-target models learn);
  - where that ramp comes from: the policy's raw chunks (A_hat_t, before eq. (WAC) averages them),
    recomputed from the trace's states and z_cmd at every 40 ms decision of the second before the
    closing, with the job's weights.pt. Per chunk that predicts a closing (its q8 falls by more
    than CHUNK_DROP within the 2 s horizon): its own 10-90% fall time, and the moment it puts the
    closing (where it crosses the middle of its fall). A sharp chunk with a closing moment that
    moves from chunk to chunk is turned into a ramp by the averaging; a ramp in each chunk is
    the prediction itself.
TSRs and their seed intervals are scripts/demos_seeds.py's; this table is the mechanism beside them.

Inputs:  DIR/<case>/pick_and_place_<model>_seed<k>/rollouts/pick_and_place/<model>/{rollouts.csv, traces/}
         DIR/person/pick_and_place_act_seed0/data/pick_and_place/demos/episode_*.npz
Outputs: TABLES/leader_target.{md,csv}, TABLES/leader_target.png (the finger command around the
         closing: one panel per model and target, successes green, failures red, the demos'
         leader grey)
Usage:   .venv/bin/python scripts/leader_target.py [--run-dir results/cpu/pilots/demos_seeds]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import tables  # noqa: E402
from common.learn import models  # noqa: E402
from common.io import StageError, load_script, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402

TASK, MODELS = "pick_and_place", ("act", "cvae_lstm")
FALL_FROM, FALL_TO = 0.1, 0.9  # a closing's duration: from 10% to 90% of the finger's fall
CHUNK_DROP = 0.3  # rad: a chunk whose finger falls by more than this predicts a closing
CASES = {"person": "follower's next states (the paper)",
         "person_leader_target": "leader's next states (bilateral IL's reading)"}


def _mechanism():
    return load_script(ROOT / "scripts" / "grasp_mechanism.py", "grasp_mechanism")


def _fall(t: np.ndarray, q8: np.ndarray, top: float, low: float, min_drop: float) -> tuple[float, float]:
    """(ms from 10% to 90% of q8's fall from top to low, time of its middle crossing in s); NaNs
    where it falls by less than min_drop."""
    if top - low < min_drop:
        return float("nan"), float("nan")
    at = lambda frac: t[np.argmax(q8 <= top - frac * (top - low))]  # noqa: E731
    return 1000.0 * float(at(FALL_TO) - at(FALL_FROM)), float(at(0.5))


def close_ms(t: np.ndarray, q8: np.ndarray) -> float:
    """ms from 10% to 90% of the finger's fall over the window (t from the closing, in s): from
    its mean over the window's first 50 ms to its lowest after the closing."""
    before = q8[t <= t[0] + 0.05]
    after = q8[t >= 0]
    if not len(before) or not len(after):
        return float("nan")
    return _fall(t, q8, float(before.mean()), float(after.min()), 1e-3)[0]


def fall(t: np.ndarray, q8: np.ndarray) -> tuple[float, float]:
    """(10-90% fall time in ms, time of the middle crossing in s) of a falling q8 from q8[0] to its
    lowest; NaNs where it falls by less than CHUNK_DROP."""
    return _fall(t, q8, float(q8[0]), float(q8.min()), CHUNK_DROP)


NO_CHUNKS = dict(chunk_fall_ms=float("nan"), chunk_moment_sd_ms=float("nan"), chunks=0)


def raw_chunks(policy: models.Policy, trace: Path, t_close: float) -> dict:
    """The raw chunks of the second before the closing: median fall time (ms), the spread (sd, ms)
    of the closing moments they predict, and how many of them predict one."""
    with np.load(trace) as d:
        t, states, z = d["time_s"], d["state"], d["z_cmd"]
    k = np.flatnonzero((t >= t_close - 1.0) & (t < t_close))
    if not len(k):
        return dict(NO_CHUNKS)
    A = policy.predict(states[k], z[k])  # (K, W, 24) raw
    horizon = np.arange(A.shape[1]) * paper.CONTROL_PERIOD_S * paper.DOWNSAMPLE
    falls = [fall(horizon, a[:, 7]) for a in A]
    ms = np.array([f[0] for f in falls])
    moment = np.array([t[i] + f[1] for i, f in zip(k, falls)])
    ok = np.isfinite(ms)
    return dict(chunk_fall_ms=float(np.median(ms[ok])) if ok.any() else float("nan"),
                chunk_moment_sd_ms=1000.0 * float(np.std(moment[ok])) if ok.sum() > 1 else float("nan"),
                chunks=int(ok.sum()))


def episodes(run_dir: Path, mech) -> dict:
    """{(model, case): rollouts with their curves, every seed found; "demos": the person's demos}."""
    out = {}
    for model in MODELS:
        for case in CASES:
            eps = []
            for job in sorted((run_dir / case).glob(f"{TASK}_{model}_seed*")):
                curves = mech.rollout_curves(job, TASK, model)
                if not curves:
                    continue
                policy = models.load_policy(job / "checkpoints" / TASK / model / "weights.pt")
                for e in curves:
                    e["seed"] = sweep.job_seed(job)
                    e.update(dict(NO_CHUNKS) if e["curves"] is None else
                             raw_chunks(policy, e["trace"], e["curves"]["t_close"]))
                    eps.append(e)
            if eps:
                out[(model, case)] = eps
    demo_dir = run_dir / "person" / f"{TASK}_act_seed0"
    out["demos"] = mech.demo_curves(demo_dir, TASK)
    if not out["demos"]:
        raise StageError(f"no demos under {demo_dir}/data/{TASK}/demos (run the person case's job)")
    return out


def summary(groups: dict) -> pd.DataFrame:
    med = lambda v: float(np.nanmedian(v)) if len(v) and np.isfinite(v).any() else float("nan")  # noqa: E731
    rows = []
    for key, eps in groups.items():
        if key == "demos":
            closed = [e["curves"] for e in eps if e["curves"] is not None]
            for case, outcome, finger in (("demos_leader", "leader (command)", "q8_cmd"),
                                          ("demos_follower", "follower (measured)", "q8")):
                rows.append(dict(model="demos", case=case, target="(the demos)", outcome=outcome,
                                 seeds=0, n=len(eps), closed=len(closed), height_at_close_mm=med(
                                     [c["height_at_close_mm"] for c in closed]),
                                 command_close_ms=med([close_ms(c["t"], c[finger]) for c in closed])))
            continue
        model, case = key
        for outcome in ("success", "failure"):
            sel = [e for e in eps if e["success"] == (outcome == "success")]
            closed = [e["curves"] for e in sel if e["curves"] is not None]
            rows.append(dict(model=model, case=case, target=CASES[case], outcome=outcome,
                             seeds=len({e["seed"] for e in eps}), n=len(sel), closed=len(closed),
                             height_at_close_mm=med([c["height_at_close_mm"] for c in closed]),
                             command_close_ms=med([close_ms(c["t"], c["q8_cmd"]) for c in closed]),
                             chunk_fall_ms=med(np.array([e["chunk_fall_ms"] for e in sel])),
                             chunk_moment_sd_ms=med(np.array([e["chunk_moment_sd_ms"] for e in sel]))))
    return pd.DataFrame(rows)


def figure(groups: dict, path: Path) -> None:
    plt = pyplot()
    models_found = [m for m in MODELS if any((m, c) in groups for c in CASES)]
    fig, axes = plt.subplots(len(models_found), len(CASES), figsize=(5.0 * len(CASES), 3.0 * len(models_found)),
                             sharex=True, sharey=True, squeeze=False)  # a row per model, a column per target
    demos = [e["curves"] for e in groups["demos"] if e["curves"] is not None]
    for (r, model), (c, case) in itertools.product(enumerate(models_found), enumerate(CASES)):
        ax = axes[r][c]
        if (model, case) not in groups:
            ax.set_title(f"{paper.MODEL_LABELS[model]}: no finished job", fontsize=9)
            continue
        for c in demos:
            ax.plot(c["t"], c["q8_cmd"], color="0.6", lw=0.6, alpha=0.5)
        for e in groups[(model, case)]:
            if e["curves"] is not None:
                ax.plot(e["curves"]["t"], e["curves"]["q8_cmd"], lw=0.6, alpha=0.5,
                        color="tab:green" if e["success"] else "tab:red")
        ax.axvline(0.0, color="k", lw=0.5)
        ax.set_title(f"{paper.MODEL_LABELS[model]}, target: {CASES[case]}", fontsize=9)
        if r == len(models_found) - 1:
            ax.set_xlabel("time from the first closing (s)")
        if c == 0:
            ax.set_ylabel("finger command q8 (rad)")
    fig.suptitle("Pick-and-place: the finger command around the first closing (green success, red "
                 "failure, grey the demos' leader)", fontsize=9)
    fig.tight_layout()
    save_figure(path, fig)


def _num(v: float) -> str:
    return "--" if not np.isfinite(v) else f"{v:.0f}"


def main(args) -> None:
    mech = _mechanism()
    groups = episodes(Path(args.run_dir), mech)
    if len(groups) == 1:
        raise StageError(f"no finished jobs of the person or person_leader_target cases under "
                         f"{args.run_dir} (run scripts/sweep.py demos_seeds)")
    frame = summary(groups)
    out = Path(args.tables)
    write_csv(out / "leader_target.csv", frame)
    rows = [[paper.MODEL_LABELS.get(r.model, "-"), r.target, r.outcome, str(r.seeds or "-"), str(r.n), str(r.closed), f"{r.height_at_close_mm:.1f}",
             f"{r.command_close_ms:.0f}", _num(r.chunk_fall_ms), _num(r.chunk_moment_sd_ms)]
            for r in frame.itertuples()]
    md = tables.markdown(
        "The leader-target pilot: the grasp on pick-and-place with either target",
        ["model", "target", "outcome", "seeds", "n", "closed", "hand above block at closing (mm)",
         "finger command closes in (ms, 10-90%)", "a raw chunk's finger closes in (ms)",
         "closing moment, sd over the chunks (ms)"], rows,
        f"Generated by scripts/leader_target.py from {args.run_dir} (experiments/demos_seeds.toml, "
        "cases person and person_leader_target: the same person's demos, the evaluated "
        "weights, the 50 development starts per seed). Medians over every rollout of the seeds; "
        "the demos: their leader's finger (the command the 4-channel law gave) and their measured "
        "follower finger. Raw chunks: the policy's own predictions at each 40 ms decision of the "
        "second before the closing, before eq. (WAC) averages them (per rollout the median fall "
        "time of the chunks that predict a closing and the sd of the moments they put it at; "
        "then the median over rollouts).")
    write_text(out / "leader_target.md", md)
    figure(groups, out / "leader_target.png")
    print(md)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", default="results/cpu/pilots/demos_seeds")
    ap.add_argument("--tables", default="results/cpu/tables")
    run_stage(lambda: main(ap.parse_args()))
