"""Where ACT sets the block down at neutral z: the block's final place in every pick-and-place
rollout of the pilots on the development starts, against the three placement areas and the demos.

"Block not placed in an area" is the commonest failure of ACT at the paper's protocol
(experiments/paper_protocol.toml). The demos place the block in one of three areas, one per
spatial level (robot.place_xy: at azimuth +-PLACE_ANGLE and 0 around the robot's base, each a
square of half-width robot.PLACE_AREA_HALF); at neutral z nothing commands one of them. For each
rollout this reads where the block ended (the trace's last object position): its azimuth and
radius around the base, the nearest area and the Chebyshev distance to its centre (inside the
area at most PLACE_AREA_HALF), and for a block outside every area whether its azimuth lies between
two neighbouring areas (a blend of two of the demos' places) or beyond the outer ones.

Inputs:  DIR/<case>/<job>/rollouts/pick_and_place/<model>/{rollouts.csv, traces/*.npz} and
         DIR/<case>/<job>/data/pick_and_place/demos/episode_*.npz of each experiment's jobs
         (scripts/sweep.py; the traces and demos are not committed, so this runs where the jobs ran)
Outputs: TABLES/placements.csv  one row per rollout and per demo
         TABLES/placements_summary.csv  per experiment, case, model and source: the counts below
         TABLES/placements_trainings.csv  per training: successes, blocks on the arc and between
                                          areas, the azimuth's median and quartiles on the arc
         TABLES/placements.md   per experiment, case and model: where the blocks ended
         TABLES/placements.png  the final azimuths of successes, off-area failures and demos
Usage:   .venv/bin/python scripts/placements.py [--experiment paper_protocol noise_confirm]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import paper, sweep  # noqa: E402
from common.evaluate import results, tables  # noqa: E402
from common.io import StageError, pyplot, run_stage, save_figure, write_csv, write_text  # noqa: E402
from common.sim import robot, tasks  # noqa: E402
from common.sim.demos import episode_paths  # noqa: E402

TASK = "pick_and_place"
EXPERIMENTS = ("paper_protocol", "noise_confirm", "placement_weighting")
# experiments/placement_weighting.toml's reading, fixed before its rollouts: the share of the blocks
# on the areas' arc that lie between two areas, under "none" against the paper's invlog (the
# paper_protocol jobs' own rollouts of the same six trainings on the same starts).
WEIGHTING_BASE = ("paper_protocol", "paper")  # invlog
WEIGHTING_EXPERIMENT = "placement_weighting"  # its cases are the weightings
BLENDS_AT_MOST, BLENDS_NOT_BELOW, MIN_ON_ARC = 0.5, 0.75, 100
AREA_HALF_DEG = float(np.degrees(np.arctan(robot.PLACE_AREA_HALF / robot.PLACE_RADIUS)))  # an area's azimuth half-span
AREA_COLS = {0.0: "n_area_0", 0.5: "n_area_half", 1.0: "n_area_1"}  # per spatial level
COLUMNS = ["experiment", "case", "model", "seed", "source", "start", "success", "failure_reason", "azimuth_deg",
           "radius_mm", "nearest_level", "cheb_mm", "inside", "place"]


def where(xy) -> dict:
    """The block's final place: azimuth (deg) and radius (mm) around the base, the nearest area's
    level and Chebyshev distance (mm), whether it is inside that area, and a word for the place:
    'area <level>'; outside every area, on the areas' arc (its radius within PLACE_AREA_HALF of
    PLACE_RADIUS), 'between areas' (its azimuth between two area centres) or 'beyond the areas';
    or "off the areas' arc" (a block never carried there, at the pick place for one)."""
    xy = np.asarray(xy, float)[:2]
    cheb = {lv: float(np.max(np.abs(xy - np.asarray(robot.place_xy(lv))))) for lv in paper.WEAK_LABEL_LEVELS}
    near = min(cheb, key=cheb.get)
    az, radius = float(np.degrees(np.arctan2(xy[1], xy[0]))), float(np.hypot(*xy))
    area = tasks.placement_area(xy)  # the success check's own test
    inside = area is not None
    if inside:
        place = f"area {area:g}"
    elif abs(radius - robot.PLACE_RADIUS) > robot.PLACE_AREA_HALF:
        place = "off the areas' arc"
    elif abs(az) < np.degrees(robot.PLACE_ANGLE):
        place = "between areas"
    else:
        place = "beyond the areas"
    return dict(azimuth_deg=az, radius_mm=1000.0 * radius, nearest_level=near,
                cheb_mm=1000.0 * cheb[near], inside=bool(inside), place=place)


def start_records(experiment: str, run_dir: Path | None = None):
    """(job, its rollouts.csv rows of kind 'starts') for every finished pick-and-place job of one
    experiment: what the committed records hold, traces or not."""
    _, jobs = sweep.load_experiment(experiment, {"run_dir": str(run_dir)} if run_dir else None)
    for job in jobs:
        if job.params["task"] != TASK:
            continue
        df = results.read_rollouts(job.job_dir, TASK, job.params["model"])
        df = None if df is None else df[df["kind"] == "starts"]
        if df is not None and not df.empty:
            yield job, df


def job_rows(experiment: str, run_dir: Path | None = None) -> list[dict]:
    """The rows of every finished pick-and-place job of one experiment: its rollouts on the
    development starts, and the demos once per case (its jobs collect the same demos). A finished
    job whose traces are gone is an error."""
    rows, demos_read = [], set()
    for job, df in start_records(experiment, run_dir):
        p = job.params
        head = dict(experiment=experiment, case=p["case"], model=p["model"], seed=int(p["seed"]))
        base = job.job_dir / "rollouts" / TASK / p["model"]
        for r in df.itertuples():
            trace = base / str(r.trace)
            if not trace.exists():
                raise StageError(f"{trace}: the rollout's trace is missing (rerun scripts/sweep.py {experiment} "
                                 "where its jobs ran; traces are not committed)")
            with np.load(trace) as z:
                xy = z["object_pos"][-1]
            reason = r.failure_reason if isinstance(r.failure_reason, str) else ""
            rows.append(dict(head, source="rollout", start=int(r.seed), success=bool(r.success),
                             failure_reason=reason, **where(xy)))
        if p["case"] in demos_read:
            continue
        demos_read.add(p["case"])
        for ep in episode_paths(job.job_dir / "data" / TASK):
            with np.load(ep, allow_pickle=True) as z:
                xy, ok = z["object_pos"][-1], bool(z["success"])
            rows.append(dict(head, source="demo", start=int(ep.stem.split("_")[1]), success=ok,
                             failure_reason="", **where(xy)))
    return rows


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per experiment, case, model and source: the successes, how many blocks ended in each place,
    and the azimuth range of those between areas."""
    out = []
    for (exp, case, model, src), g in df.groupby(["experiment", "case", "model", "source"], sort=False):
        counts = g["place"].value_counts()
        btw = g[g["place"] == "between areas"]["azimuth_deg"].abs()
        out.append(dict(experiment=exp, case=case, model=model, source=src, n=len(g),
                        seeds=" ".join(map(str, sorted(set(g["seed"])))), n_success=int(g["success"].sum()),
                        **{col: int(counts.get(f"area {lv:g}", 0)) for lv, col in AREA_COLS.items()},
                        n_between=int(counts.get("between areas", 0)), n_beyond=int(counts.get("beyond the areas", 0)),
                        n_off_arc=int(counts.get("off the areas' arc", 0)),
                        n_on_arc=len(g) - int(counts.get("off the areas' arc", 0)),
                        n_not_placed=int((g["failure_reason"] == "block not placed in an area").sum()),
                        between_abs_az_min=float(btw.min()) if len(btw) else np.nan,
                        between_abs_az_max=float(btw.max()) if len(btw) else np.nan))
    return pd.DataFrame(out)


def per_training(df: pd.DataFrame) -> pd.DataFrame:
    """Per training (experiment, case, model, seed): its rollouts' successes, the blocks that ended
    on the areas' arc, those between areas, and the median and quartiles of their azimuth."""
    out = []
    roll = df[df["source"] == "rollout"]
    for (exp, case, model, seed), g in roll.groupby(["experiment", "case", "model", "seed"], sort=False):
        arc = g[g["place"] != "off the areas' arc"]["azimuth_deg"]
        q1, med, q3 = (np.percentile(arc, [25, 50, 75]) if len(arc) else (np.nan,) * 3)
        out.append(dict(experiment=exp, case=case, model=model, seed=int(seed), n=len(g),
                        successes=int(g["success"].sum()), on_arc=len(arc),
                        n_between=int((g["place"] == "between areas").sum()),
                        az_q1=float(q1), az_median=float(med), az_q3=float(q3)))
    return pd.DataFrame(out)


def weighting_rows(summ: pd.DataFrame, trainings: pd.DataFrame) -> list[dict]:
    """Per chunk weighting of the same six trainings: rollouts, successes, blocks on the arc,
    between areas, and the share between (invlog: the paper_protocol jobs' own)."""
    cases = [(WEIGHTING_BASE, paper.DEFAULT_WEIGHTING)]
    cases += [((WEIGHTING_EXPERIMENT, w), w) for w in paper.WEIGHTINGS if w != paper.DEFAULT_WEIGHTING]
    out = []
    for (exp, case), w in cases:
        r = summ[(summ["experiment"] == exp) & (summ["case"] == case) & (summ["source"] == "rollout")]
        t = trainings[(trainings["experiment"] == exp) & (trainings["case"] == case)]
        if len(r) != 1:
            continue
        r = r.iloc[0]
        out.append(dict(weighting=w, experiment=exp, seeds=r["seeds"], n=int(r["n"]), successes=int(t["successes"].sum()),
                        on_arc=int(r["n_on_arc"]), between=int(r["n_between"]),
                        share=r["n_between"] / r["n_on_arc"] if r["n_on_arc"] else np.nan))
    return out


def weighting_reading(rows: list[dict]) -> str:
    """experiments/placement_weighting.toml's reading: 'holds' if none's between-areas share of
    the blocks on the arc is at most BLENDS_AT_MOST of invlog's, 'does not hold' if it is at least
    BLENDS_NOT_BELOW of it, each with at least MIN_ON_ARC blocks on the arc under none; else 'not
    settled'. '' until both weightings are there."""
    by = {r["weighting"]: r for r in rows}
    if paper.DEFAULT_WEIGHTING not in by or "none" not in by:
        return ""
    base, none = by[paper.DEFAULT_WEIGHTING], by["none"]
    if none["on_arc"] < MIN_ON_ARC:
        return (f"not settled: under none only {none['on_arc']} of {none['n']} blocks reach the areas' arc "
                f"(the reading needs {MIN_ON_ARC})")
    ratio = none["share"] / base["share"]
    verdict = ("holds" if ratio <= BLENDS_AT_MOST else "does not hold" if ratio >= BLENDS_NOT_BELOW
               else "not settled")
    return (f"{verdict}: none's share between areas is {ratio:.2f} of invlog's "
            f"(holds at most {BLENDS_AT_MOST}, does not hold from {BLENDS_NOT_BELOW})")


def markdown(summ: pd.DataFrame, trainings: pd.DataFrame | None = None) -> str:
    area_az = np.degrees(robot.PLACE_ANGLE)
    rows = [[r.experiment, r.case, paper.MODEL_LABELS[r.model], r.source, r.seeds]
            + [str(v) for v in (r.n, r.n_area_0, r.n_area_half, r.n_area_1, r.n_between, r.n_beyond, r.n_off_arc,
                                    r.n_not_placed)]
            + ["--" if np.isnan(r.between_abs_az_min) else f"{r.between_abs_az_min:.1f}-{r.between_abs_az_max:.1f}"]
            for r in summ.itertuples()]
    top = tables.markdown(
        "Where the block ended, pick-and-place at neutral z (development starts; the jobs' demos)",
        ["experiment", "case", "model", "source", "seeds", "n", "area 0", "area 0.5", "area 1", "between areas",
         "beyond", "off the arc", "'block not placed'", "|azimuth| between areas (deg)"], rows,
        f"Generated by scripts/placements.py from the jobs' traces and demos. Areas: level 0 at azimuth "
        f"+{area_az:.1f} deg, 0.5 at 0, 1 at -{area_az:.1f} (robot.place_xy, radius {1000 * robot.PLACE_RADIUS:.0f} "
        f"mm), each a square of half-width {1000 * robot.PLACE_AREA_HALF:.0f} mm (about "
        f"{AREA_HALF_DEG:.1f} deg of azimuth); between areas: "
        "outside every area, on the areas' arc (radius within the half-width of theirs) at an azimuth between two "
        "area centres; off the arc: elsewhere (a block never carried there). A rollout's place is the block's last "
        "position, whatever its failure; 'block not placed' counts tasks.pick_and_place_check's reason.")
    if trainings is None or trainings.empty:
        return top
    trows = [[r.experiment, r.case, paper.MODEL_LABELS[r.model], str(r.seed), f"{r.successes}/{r.n}",
              str(r.on_arc), str(r.n_between),
              "--" if np.isnan(r.az_median) else f"{r.az_median:+.1f} [{r.az_q1:+.1f}, {r.az_q3:+.1f}]"]
             for r in trainings.itertuples()]
    md = top + "\n" + tables.markdown(
        "Each training's placements", ["experiment", "case", "model", "seed", "successes", "on the arc",
                                       "between areas", "azimuth on the arc (deg): median [quartiles]"], trows,
        "The same rollouts, one row per training: the azimuth of the blocks that ended on the areas' arc "
        "(in an area or between areas), positive toward area 0.")
    wrows = weighting_rows(summ, trainings)
    if len(wrows) < 2:
        return md
    reading = weighting_reading(wrows)
    return md + "\n" + tables.markdown(
        "Does the chunk weighting set the block between the areas? The same six trainings under each weighting",
        ["weighting", "rollouts of", "seeds", "successes", "on the arc", "between areas", "share between"],
        [[paper.WEIGHTING_LABELS[r["weighting"]], r["experiment"], r["seeds"], f"{r['successes']}/{r['n']}",
          str(r["on_arc"]), str(r["between"]), "--" if np.isnan(r["share"]) else f"{100 * r['share']:.1f}%"]
         for r in wrows],
        "ACT at the paper's protocol (experiments/paper_protocol.toml's six trainings), the 50 development starts, "
        "neutral z; 1/log(i+1) is those jobs' own rollouts, the others experiments/placement_weighting.toml's. "
        "Share between: blocks between areas / blocks on the areas' arc. The reading fixed before the rollouts "
        f"(none against 1/log(i+1)): {reading or 'waits for both weightings'}.")


def figure(df: pd.DataFrame, path: Path) -> None:
    plt = pyplot()
    groups = list(df.groupby(["experiment", "case"], sort=False))
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 1.9 * len(groups) + 0.6), squeeze=False, sharex=True)
    bins = np.arange(-32, 32.01, 1.0)
    for ax, ((exp, case), g) in zip(axes[:, 0], groups):
        for lv in paper.WEAK_LABEL_LEVELS:
            c = where(robot.place_xy(lv))["azimuth_deg"]
            ax.axvspan(c - AREA_HALF_DEG, c + AREA_HALF_DEG, color="0.9", zorder=0)
        roll = g[g["source"] == "rollout"]
        arc = roll[roll["place"] != "off the areas' arc"]
        ax.hist([arc[arc["success"]]["azimuth_deg"], arc[~arc["success"] & arc["inside"]]["azimuth_deg"],
                 arc[~arc["inside"]]["azimuth_deg"]], bins=bins, stacked=True,
                color=["tab:green", "tab:orange", "tab:red"],
                label=["success", "failed, in an area", "off the areas, on their arc"])
        demos = g[g["source"] == "demo"]["azimuth_deg"]
        ax.plot(demos, np.full(len(demos), -1.0), "k|", ms=8, label="demos")
        ax.set_title(f"{exp}, case {case} ({', '.join(paper.MODEL_LABELS[m] for m in sorted(set(roll['model'])))}): "
                     f"{len(arc)} of {len(roll)} rollouts ended on the areas' arc",
                     fontsize=9, loc="left")
        ax.set_ylabel("rollouts", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("azimuth of the block's final place around the base (deg); grey: the three areas",
                           fontsize=8)
    fig.tight_layout()
    save_figure(path, fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--experiment", nargs="+", default=list(EXPERIMENTS))
    ap.add_argument("--tables", type=Path, default=Path("results/cpu/tables"))
    args = ap.parse_args(argv)
    rows = [r for e in args.experiment for r in job_rows(e)]
    if not rows:
        raise StageError(f"no finished pick-and-place job of {', '.join(args.experiment)} "
                         "(run scripts/sweep.py first)")
    df = pd.DataFrame(rows, columns=COLUMNS)
    summ, trainings = summary(df), per_training(df)
    write_csv(args.tables / "placements.csv", df)
    write_csv(args.tables / "placements_summary.csv", summ)
    write_csv(args.tables / "placements_trainings.csv", trainings)
    write_text(args.tables / "placements.md", markdown(summ, trainings))
    figure(df, args.tables / "placements.png")
    print((args.tables / "placements.md").read_text())


if __name__ == "__main__":
    run_stage(main)
