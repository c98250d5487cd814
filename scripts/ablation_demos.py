"""The demonstrations study (issue 23): the summary of the declared experiment
experiments/demos_ablation.toml.

Each job of the experiment collects one task's demos with the operator's habits as its case sets
them, trains one model at the cpu budget (or the case's steps) and rolls out the 50 independent
starts at neutral z, once with the finger as predicted and once with the finger latch
(04_rollout.py --finger). This script writes one row per (case, task, model, finger): the task
success rate with its Wilson interval, the failures by reason, how the policy closes the hand
against the demos (time of the first closing, the hand's speed then, the grasp offset), where it
lets go against the three placement areas, and the KL of each latent dim. Every job found is a
row, whatever its result. And three figures: closing time and hand speed at closing, policy
against demos; the placed bearing against the areas; success over the start space.

Inputs:  DIR/<case>/<task>_<model>/{data,checkpoints,rollouts,rollouts_latch}/...
Outputs: TABLES/ablation_demos.{md,csv}, ablation_demos_closing.png, ablation_demos_bearing.png,
         ablation_demos_starts.png
Usage:   .venv/bin/python scripts/sweep.py demos_ablation [--only GLOB]
         .venv/bin/python scripts/ablation_demos.py [--run-dir results/cpu/pilots/demos]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.sim import robot, tasks  # noqa: E402
from common.sim.demos import episode_paths  # noqa: E402
from common.evaluate import metrics, tables  # noqa: E402
from common.io import StageError, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402
from common.evaluate.rollout import initial_conditions  # noqa: E402
from common.sim.scripted_operator import HOME_Q  # noqa: E402

EXPERIMENT = "demos_ablation"
FINGERS = {"rollouts": "model", "rollouts_latch": "latch"}
# The placement areas' bearings (q1 at placing, rad): left, centre, right (robot.place_xy).
AREA_BEARINGS = {lv: float(np.arctan2(robot.place_xy(lv)[1], robot.place_xy(lv)[0]))
                 for lv in paper.WEAK_LABEL_LEVELS}
AREA_HALF_RAD = float(np.arctan2(robot.PLACE_AREA_HALF, robot.PLACE_RADIUS))


def hand_speed_at(ep: dict, t_s: float) -> float:
    """The hand's speed (mm/s) over the 40 ms sample ending at time t_s; NaN without a closing."""
    if not np.isfinite(t_s):
        return np.nan
    t = np.asarray(ep["time_s"])
    k = int(np.clip(np.searchsorted(t, t_s), 1, len(t) - 1))
    p = np.asarray(ep["hand_pos"], float)
    return 1000.0 * float(np.linalg.norm(p[k] - p[k - 1]) / (t[k] - t[k - 1]))


def closing(ep: dict) -> tuple[float, float]:
    """(time of the first closing, hand speed then) of one episode."""
    t = tasks.first_grasp_attempt(ep)["t_s"]
    return t, hand_speed_at(ep, t)


def demo_closings(job_dir: Path, task: str) -> pd.DataFrame:
    """The first closing of every successful demo, with its temporal level."""
    rows = []
    for f in episode_paths(job_dir / "data" / task):
        with np.load(f) as z:
            ep = {k: z[k] for k in ("time_s", "state", "held", "grasp_gap", "hand_pos", "levels", "success")}
        if ep["success"]:
            t, v = closing(ep)
            rows.append({"close_t_s": t, "speed_mm_s": v,
                         "temporal": float(ep["levels"][paper.DIRECTIVES[task].index("temporal")])})
    return pd.DataFrame(rows)


def job_rows(case: str, operator: list, job_dir: Path, task: str, model: str) -> list[dict]:
    meta_path = job_dir / "data" / task / "meta.json"
    if not meta_path.exists():
        return []
    meta = json.loads(meta_path.read_text())
    h = meta.get("habits")  # what the demos were collected with (None: before the habits existed)
    habits = ("none (before the habits existed)" if h is None else ", ".join(
        part for part in (f"settle {h['settle_s'][0]:g}-{h['settle_s'][1]:g} s" if h["settle_s"][1] > 0 else "",
                          f"noise {h['noise_m']:g} m" if h["noise_m"] > 0 else "",
                          f"phase jitter {h['phase_jitter']:g}, hesitation p {h['hesitation_p']:g}"
                          if h["phase_jitter"] > 0 or h["hesitation_p"] > 0 else "") if part) or "none")
    demos = demo_closings(job_dir, task)
    neutral = demos[demos["temporal"] == 0.5] if len(demos) else demos
    ckpt = job_dir / "checkpoints" / task / model
    lat = json.loads((ckpt / "latents.json").read_text())["per_dim"] if (ckpt / "latents.json").exists() else {}
    steps = [json.loads(x)["step"] for x in (ckpt / "log.jsonl").read_text().splitlines()] if (ckpt / "log.jsonl").exists() else []
    out = []
    for sub, finger in FINGERS.items():
        table = job_dir / sub / task / model / "rollouts.csv"
        if not table.exists():
            continue
        r = pd.read_csv(table)
        r = r[r["kind"] == "starts"].copy()
        speeds = []
        for _, row in r.iterrows():
            trace = job_dir / sub / task / model / row["trace"]
            if trace.exists():
                with np.load(trace) as z:
                    speeds.append(hand_speed_at({"time_s": z["time_s"], "hand_pos": z["hand_pos"]},
                                                row["grasp_close_t_s"]))
            else:
                speeds.append(np.nan)
        r["close_speed_mm_s"] = speeds
        k, n = int(r["success"].sum()), len(r)
        lo, hi = metrics.wilson(k, n)
        reasons = r.loc[~r["success"], "failure_reason"].value_counts()
        row = {"case": case, "operator": " ".join(operator) or "(clean)", "habits": habits, "task": task, "model": model,
               "finger": finger, "finger_friction_nm": meta.get("finger_friction_nm", np.nan),
               "demos": meta["n_demos"], "demos_ok": meta["n_demo_success"],
               "steps": max(steps) if steps else np.nan, "n": n, "successes": k,
               "tsr": 100.0 * k / n if n else np.nan, "tsr_lo": lo, "tsr_hi": hi,
               "failures": "; ".join(f"{why} {c}" for why, c in reasons.items()),
               "grasped": int(r["grasp_t_s"].notna().sum()),
               "close_t_s": float(r["grasp_close_t_s"].median()),
               "demo_close_t_s": float(neutral["close_t_s"].mean()) if len(neutral) else np.nan,
               "close_speed_mm_s": float(np.nanmedian(r["close_speed_mm_s"])) if r["close_speed_mm_s"].notna().any() else np.nan,
               "demo_close_speed_mm_s": float(neutral["speed_mm_s"].median()) if len(neutral) else np.nan,
               "grasp_offset_mm": float(r["grasp_offset_mm"].median())}
        if task == "pick_and_place":
            bearing = r["feature_spatial"].dropna() - tasks.SPATIAL_OFFSET_RAD
            near = {lv: int((np.abs(bearing - b) <= AREA_HALF_RAD).sum()) for lv, b in AREA_BEARINGS.items()}
            row.update(placed=len(bearing), placed_left=near[0.0], placed_centre=near[0.5], placed_right=near[1.0],
                       placed_bearing_deg=float(np.degrees(bearing.median())) if len(bearing) else np.nan)
        for d in ("z1", "z2", "z3"):
            row[f"kl_{d}"] = lat.get(d, {}).get("kl", np.nan)
        row["_starts"] = r
        out.append(row)
    return out


def collect_rows(run_dir: Path) -> list[dict]:
    """One row per (case, task, model, finger) found under run_dir, in the experiment's case order."""
    spec, _ = sweep.load_experiment(EXPERIMENT)
    rows = []
    for case in spec.get("case", []):
        case_dir = run_dir / case["case"]
        for job_dir in sorted(p for p in case_dir.glob("*_*") if p.is_dir()):
            task = next((t for t in paper.TASKS if job_dir.name.startswith(t + "_")), None)
            if task is None:
                continue
            model = job_dir.name[len(task) + 1:]
            if model in paper.MODELS:
                rows.extend(job_rows(case["case"], case.get("operator", []), job_dir, task, model))
    return rows


def render(rows: list[dict]) -> str:
    head = ["case", "task", "model", "finger friction (N m)", "finger", "demos", "steps", "TSR [95%]", "failures", "close t (s): policy / demos",
            "hand speed at close (mm/s): policy / demos", "grasp offset (mm)", "placed L/C/R of placed",
            "KL z1 / z2 / z3"]
    body = []
    for r in rows:
        placed = (f"{r['placed_left']}/{r['placed_centre']}/{r['placed_right']} of {r['placed']}"
                  if "placed" in r else "--")
        body.append([r["case"], r["task"], paper.MODEL_LABELS[r["model"]],
                     tables.num(r["finger_friction_nm"], "{:.1f}"), r["finger"], str(r["demos"]),
                     tables.num(r["steps"], "{:.0f}"),
                     tables.tsr_text(r["successes"], r["n"]) + tables.interval_text(r["tsr_lo"], r["tsr_hi"], 0),
                     r["failures"] or "--",
                     f"{tables.num(r['close_t_s'])} / {tables.num(r['demo_close_t_s'])}",
                     f"{tables.num(r['close_speed_mm_s'], '{:.0f}')} / {tables.num(r['demo_close_speed_mm_s'], '{:.0f}')}",
                     tables.num(r["grasp_offset_mm"], "{:.1f}"), placed,
                     " / ".join(tables.num(r[f"kl_{d}"], "{:.1e}") for d in ("z1", "z2", "z3"))])
    cases = []
    for r in rows:
        if (r["case"], r["habits"]) not in cases:
            cases.append((r["case"], r["habits"]))
    legend = "\n".join(f"- `{c}`: {h}" for c, h in cases)
    footer = ("Each row: one training (seed 0 and the cpu budget unless the case says otherwise) rolled out "
              "from the 50 independent starts at neutral z (the seeds of tables/starts.csv); TSR with its "
              "Wilson 95% interval. Finger friction: the finger joint's friction the demos were collected "
              "and the rollouts run with ('--': not recorded, before the maker's 0.8 N m). Close t: median time of the policy's first closing / mean over the "
              "demos at the moderate temporal level; hand speed at that moment (median); grasp offset: "
              "median hand-object offset at the closing. Placed L/C/R: of the starts that let go of the "
              "block, how many did so within an area's bearing. Finger: as predicted (model) or the "
              "latch (common/evaluate/rollout.py FINGER_MODES). Cases (experiments/demos_ablation.toml) and the "
              "habits their demos were collected with (data/<task>/meta.json):\n" + legend)
    return tables.markdown("The demonstrations study: operator habits, finger mode, training budget "
                           "(pilots, 50 starts each)", head, body, footer)


def figures(rows: list[dict], out: Path) -> None:
    plt = pyplot()
    pick = [r for r in rows if r["finger"] == "model"] or rows
    fig, ax = plt.subplots(2, 1, figsize=(max(8.0, 0.75 * len(pick) + 2), 8), sharex=True)
    for i, r in enumerate(pick):
        s = r["_starts"]
        lab = f"{r['case']} {r['task'][:4]} {r['model']}"
        ax[0].scatter(np.full(len(s), i), s["grasp_close_t_s"], s=8, alpha=0.6)
        ax[0].plot([i - 0.3, i + 0.3], [r["demo_close_t_s"]] * 2, "k-", lw=2)
        ax[1].scatter(np.full(len(s), i), s["close_speed_mm_s"], s=8, alpha=0.6, label=lab)
        ax[1].plot([i - 0.3, i + 0.3], [r["demo_close_speed_mm_s"]] * 2, "k-", lw=2)
    for a, yl in zip(ax, ("first closing (s)", "hand speed at closing (mm/s)")):
        a.set_ylabel(yl)
    ax[1].set_xticks(range(len(pick)), [f"{r['case']}\n{r['task'].replace('_and_', '&')}\n{r['model']}"
                                        for r in pick], fontsize=7, rotation=60, ha="right")
    ax[0].set_title("policy starts (dots) against the demos (bar)")
    save_figure(out / "ablation_demos_closing.png", fig)

    pp = [r for r in pick if r["task"] == "pick_and_place"]
    if pp:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for i, r in enumerate(pp):
            b = np.degrees(r["_starts"]["feature_spatial"].dropna() - tasks.SPATIAL_OFFSET_RAD)
            ax.scatter(np.full(len(b), i), b, s=10, alpha=0.6)
        for lv, bear in AREA_BEARINGS.items():
            ax.axhspan(np.degrees(bear - AREA_HALF_RAD), np.degrees(bear + AREA_HALF_RAD), color="0.85")
        ax.set_xticks(range(len(pp)), [f"{r['case']}\n{r['model']}" for r in pp], fontsize=7, rotation=30)
        ax.set_ylabel("q1 when letting go (deg); grey: the areas")
        ax.set_title("where the block is let go, against the three placement areas")
        save_figure(out / "ablation_demos_bearing.png", fig)

    fig, axes = plt.subplots(1, len(pick), figsize=(3.2 * len(pick), 3.2), squeeze=False)
    for a, r in zip(axes[0], pick):
        s = r["_starts"]
        jitter = [np.linalg.norm(initial_conditions(r["task"], int(sd))[0][:7] - HOME_Q[:7]) for sd in s["seed"]]
        off = np.hypot(s["object_dx_mm"], s["object_dy_mm"])
        ok = s["success"].to_numpy(bool)
        a.scatter(np.asarray(off)[ok], np.asarray(jitter)[ok], c="tab:green", s=12, label="success")
        a.scatter(np.asarray(off)[~ok], np.asarray(jitter)[~ok], c="tab:red", marker="x", s=12, label="failure")
        a.set_title(f"{r['case']}\n{r['task']} {r['model']}", fontsize=8)
        a.set_xlabel("object offset (mm)")
    axes[0, 0].set_ylabel("start pose jitter |dq0| (rad)")
    axes[0, 0].legend(fontsize=7)
    save_figure(out / "ablation_demos_starts.png", fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-dir", type=Path, default=ROOT / "results/cpu/pilots/demos")
    ap.add_argument("--tables", type=Path, default=ROOT / "results/cpu/tables")
    args = ap.parse_args(argv)
    rows = collect_rows(args.run_dir)
    if not rows:
        raise StageError(f"no finished job of {EXPERIMENT} under {args.run_dir} (run scripts/sweep.py {EXPERIMENT})")
    frame = pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])
    write_csv(args.tables / "ablation_demos.csv", frame)
    write_text(args.tables / "ablation_demos.md", render(rows))
    figures(rows, args.tables)
    print(f"ablation_demos: {len(rows)} rows -> {args.tables / 'ablation_demos.md'}")


if __name__ == "__main__":
    run_stage(main)
