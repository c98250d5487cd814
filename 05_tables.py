"""Stage 05: the paper's tables from our rollouts, each beside the paper's values, and a claims check.

Purpose: rebuild Tables "Success rate and modifier directive conformity index" (Wiping,
Pick-and-Place), "Relationship between weight parameters and TSR in action chunking" and
"Reference line parameters (a, b)" from the files stages 01 and 04 wrote; put the paper's value
(common/paper.py) and the difference next to ours; check the claims the paper makes from them.

Inputs (only files):
  DIR/rollouts/<task>/<model>/rollouts.csv   one row per rollout (docs/INTERFACES.md)
  DIR/data/<task>/reference/features.csv     directive, level, trial, success, feature
  DIR/checkpoints/<task>/<model>/latents.json  orientation of each proposed model's constrained axes

Outputs, under DIR/tables/ (Markdown, CSV and LaTeX in the paper's layout unless noted):
  wiping_results.{md,csv,tex}            TSR over the grid rollouts (matched set 0 of initial
                                         conditions) and MDE per latent axis x directive (oriented;
                                         raw beside it)
  pick_and_place_results.{md,csv,tex}    the same for pick-and-place
  <task>_results_robust.{md,csv}         the same over all matched sets (MDE of per-setting means)
  offset_cost.{md,csv}                   TSR of matched set 0 with its object offset and at zero offset
  chunking_switch.{md,csv}               online-switch trials per weighting (and exp at m = 0.1):
                                         TSR, command jump after the switch, directive followed
  chunking.{md,csv,tex}                  TSR [k/5] per weighting, proposed models, wiping
  reference_lines_<task>.{md,csv,tex}    slope and intercept per directive
  claims.{md,json}                       each claim of the paper: paper numbers, ours, verdict
  wiping_results_seeds.{md,csv}          mean +- std (n) over run dirs, only with --extra-run-dirs;
                                         the .md also has the chunking TSRs and the wiping claims
                                         per run dir, whose CSVs are chunking_seeds.csv and
                                         claims_seeds.csv
  manifest.json                          config, inputs found / missing, rollout seeds, warnings

Choices: MDE fits use only *successful* grid rollouts with a finite feature (a failed rollout's
feature describes an incomplete motion); `--features-from-failed` counts them too. For latent
axis k the points are the grid rollouts with z_j = 0 for every j != k, so the neutral all-zero
setting belongs to every axis; x = (z_k + 2) / 4. MDE is measured against *our* reference lines
(the reference trials of this run), as the paper measures against its own demonstrator's.

Usage:
  python 05_tables.py --profile cpu                       # results/cpu, both tasks
  python 05_tables.py --run-dir results/cpu --task wiping
  python 05_tables.py --run-dir results/cpu --extra-run-dirs results/cpu_seed1 results/cpu_seed2
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from common import claims, cli, metrics, paper
from common.claims import check_claims, claims_markdown
from common.paper import (DIRECTIVE_ABBREV as ABBREV, LATENT_AXES as AXES,
                          PROPOSED_MODELS as PROPOSED, TABLE_ROW_ORDER as ROW_ORDER,
                          table_directives as column_directives)
from common.io import (PROFILES, StageError, check_choice, default_run_dir, read_json, run_stage,
                       write_csv, write_json, write_text)
from common.tables import diff_text, latex, markdown, markdown_rows, mde_cell, style, tsr_text

STAGE = "05_tables"
PAPER_RESULTS = claims.PAPER_RESULTS
TEX_WEIGHTING = {"none": "No weight", "inv": "$w_i=1/(i+1)$", "exp": "$w_i=\\exp(-m i)$",
                 "invlog": "$w_i=1/\\log(i+1)$"}


@dataclass
class Config:
    """Configuration of stage 05 (no randomness: the tables are a pure function of the inputs)."""

    run_dir: Path | None = None
    """run directory to read and write under (default results/<profile>)"""
    profile: str = "cpu"
    """profile the run dir was made with: smoke, cpu or paper"""
    task: str | None = None
    """wiping or pick_and_place; None = both"""
    extra_run_dirs: tuple[Path, ...] = ()
    """other run dirs of the same protocol (other training seeds) for wiping_results_seeds"""
    features_from_failed: bool = False
    """also fit MDE lines to features of failed rollouts (default: successful rollouts only)"""
    warnings: list[str] = field(default_factory=list, repr=False, metadata={"cli": False})
    """the warnings of this run (collected for manifest.json)"""

    def __post_init__(self) -> None:
        check_choice("profile", self.profile, PROFILES)
        if self.task is not None:
            check_choice("task", self.task, paper.TASKS)
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))
        self.extra_run_dirs = tuple(Path(p) for p in self.extra_run_dirs)

    @property
    def tasks(self) -> tuple[str, ...]:
        return paper.TASKS if self.task is None else (self.task,)


def warn(cfg: Config, message: str) -> None:
    if message not in cfg.warnings:
        cfg.warnings.append(message)
        print(f"warning: {message}", file=sys.stderr)


def as_bool(values: pd.Series) -> np.ndarray:
    return values.map(lambda v: str(v).strip().lower() in ("true", "1", "1.0", "yes")).to_numpy(bool)


# ------------------------------------------------------------------------------------- inputs
def read_rollouts(run_dir: Path, task: str, model: str) -> pd.DataFrame | None:
    """rollouts.csv of one model, or None if the model was not run."""
    path = run_dir / "rollouts" / task / model / "rollouts.csv"
    if not path.exists():
        return None
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise StageError(f"{path} is not a readable CSV: {err}") from None
    needed = ["kind", "z1", "z2", "z3", "weighting", "success"]
    needed += [f"feature_{d}" for d in paper.DIRECTIVES[task]]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise StageError(f"{path} lacks columns {', '.join(missing)}")
    df["success"] = as_bool(df["success"])
    return df


def read_reference_lines(cfg: Config, run_dir: Path, task: str) -> dict[str, tuple | None]:
    """Our reference line (a, b) per directive from the successful reference trials."""
    path = run_dir / "data" / task / "reference" / "features.csv"
    if not path.exists():
        warn(cfg, f"{path} missing: no reference lines, MDE cells of {task} show 'no ref'")
        return {d: None for d in paper.DIRECTIVES[task]}
    df = pd.read_csv(path)
    missing = [c for c in ("directive", "level", "success", "feature") if c not in df.columns]
    if missing:
        raise StageError(f"{path} lacks columns {', '.join(missing)}")
    df = df[as_bool(df["success"]) & np.isfinite(df["feature"].astype(float))]
    lines: dict[str, tuple | None] = {}
    for d in paper.DIRECTIVES[task]:
        rows = df[df["directive"] == d]
        if rows["level"].nunique() < 2:
            warn(cfg, f"{path}: fewer than two levels with a successful {d} trial; no line")
            lines[d] = None
            continue
        a, b = metrics.reference_line(rows["level"], rows["feature"])
        lines[d] = (a, b, len(rows))
    return lines


# ------------------------------------------------------------------------------ computations
def grid_rows(df: pd.DataFrame, robust: bool = False) -> pd.DataFrame:
    """The grid rollouts of the paper's table (matched set 0), or of every matched set (robust)."""
    g = df[(df["kind"] == "grid") & (df["weighting"] == paper.DEFAULT_WEIGHTING)]
    if "zero_offset" in g.columns:
        g = g[~as_bool(g["zero_offset"])]
    if "init_set" in g.columns and not robust:
        g = g[g["init_set"] == 0]
    return g


def read_orientation(run_dir: Path, task: str, model: str) -> dict[int, int]:
    """+1 / -1 per constrained axis from the trained heads (latents.json); baselines: all +1.

    Choice (paper.CHOICES "mde_orientation"): the paper's MDE presumes that raising z_k raises the
    directive; a head may have learned the mirrored axis (its logit falls with z), which is as
    good a disentanglement, so that axis is flipped (x = z_to_x(-z)) before the line is fitted."""
    out = {a: 1 for a in AXES}
    path = run_dir / "checkpoints" / task / model / "latents.json"
    if model in PROPOSED and path.exists():
        lat = read_json(path)
        for a in AXES:
            o = lat.get(f"z{a}", {}).get("orientation")
            out[a] = -1 if o == -1 else 1
    return out


def axis_points(cfg: Config, grid: pd.DataFrame, axis: int, directive: str,
                robust: bool = False) -> tuple[pd.Series, pd.Series]:
    """(z_k, feature) of the rollouts on latent axis `axis` (1-based): z_j = 0 for all j != axis.
    robust: one point per setting, the mean feature over its matched sets."""
    others = [f"z{j}" for j in AXES if j != axis]
    on_axis = grid[(grid[others] == 0.0).all(axis=1)]
    if not cfg.features_from_failed:
        on_axis = on_axis[on_axis["success"]]
    col = f"feature_{directive}"
    if robust:
        means = on_axis.groupby(f"z{axis}")[col].mean()
        return pd.Series(means.index), pd.Series(means.to_numpy())
    return on_axis[f"z{axis}"], on_axis[col]


def axis_mde(cfg: Config, grid: pd.DataFrame, axis: int, directive: str, ref,
             orientation: int = 1, robust: bool = False) -> float | None:
    """MDE along latent axis `axis` (1-based), with z mirrored when the axis is oriented -1."""
    z, feat = axis_points(cfg, grid, axis, directive, robust)
    return metrics.mde_for_axis(orientation * np.asarray(z, float), feat, ref[:2])


def results_frame(cfg: Config, run_dir: Path, task: str, warn_missing: bool = True,
                  robust: bool = False) -> pd.DataFrame:
    """Tidy table: one row per (model, cell) with ours, the paper's value and the difference.

    MDE cells: `ours` with each proposed model's constrained axes oriented by their heads,
    `ours_raw` as the paper's formula reads z. robust: every matched set of initial conditions
    (TSR over all of them, MDE over the per-setting mean features)."""
    refs = read_reference_lines(cfg, run_dir, task)
    records = []
    for model in ROW_ORDER:
        df = read_rollouts(run_dir, task, model)
        if df is None and warn_missing:
            warn(cfg, f"{run_dir}/rollouts/{task}/{model}/rollouts.csv missing: row shows 'not run'")
        grid = None if df is None else grid_rows(df, robust)
        orient = read_orientation(run_dir, task, model)
        pk, pn = PAPER_RESULTS[task][model]["tsr"]
        base = {"task": task, "model": model, "model_label": paper.MODEL_LABELS[model]}
        if grid is None:
            k, n, pct, status = 0, 0, math.nan, "not run"
        else:
            k, n, pct = metrics.tsr(grid["success"])
            status = "ok" if n else "not run"
        ppct = 100.0 * pk / pn
        records.append({**base, "metric": "tsr", "axis": 0, "directive": "", "ours": pct,
                        "ours_raw": pct, "orientation": 0, "paper": ppct, "diff": pct - ppct,
                        "k": k, "n": n, "paper_k": pk, "paper_n": pn, "status": status})
        for axis in AXES:
            for d in column_directives(task):
                pv = PAPER_RESULTS[task][model]["mde"][(axis, d)]
                pv = math.nan if pv is None else pv
                raw = math.nan
                if status == "not run":
                    v, st = math.nan, "not run"
                elif refs[d] is None:
                    v, st = math.nan, "no ref"
                else:
                    m = axis_mde(cfg, grid, axis, d, refs[d], orient[axis], robust)
                    m_raw = axis_mde(cfg, grid, axis, d, refs[d], 1, robust)
                    v, st = (math.nan, "--") if m is None else (m, "ok")
                    raw = math.nan if m_raw is None else m_raw
                records.append({**base, "metric": "mde", "axis": axis, "directive": d, "ours": v,
                                "ours_raw": raw, "orientation": orient[axis], "paper": pv,
                                "diff": v - pv, "k": 0, "n": 0, "paper_k": 0, "paper_n": 0,
                                "status": st})
    return pd.DataFrame.from_records(records)


def chunking_rows(df: pd.DataFrame | None, w: str, m: float = paper.EXP_WEIGHT_M):
    if df is None:
        return None
    rows = df[(df["kind"] == "chunking") & (df["weighting"] == w)]
    if "exp_m" in rows.columns:
        rows = rows[np.isclose(rows["exp_m"].astype(float), m)]
    return rows


def chunking_frame(cfg: Config, run_dir: Path) -> pd.DataFrame:
    records = []
    for model in PROPOSED:
        df = read_rollouts(run_dir, "wiping", model)
        for w in paper.WEIGHTINGS:
            pk, pn = paper.PAPER_CHUNKING[model][w]
            rows = chunking_rows(df, w)
            if rows is None or len(rows) == 0:
                if df is not None:
                    warn(cfg, f"wiping/{model}: no chunking rollouts with weighting {w!r}")
                k, n, pct, st = 0, 0, math.nan, "not run"
            else:
                (k, n, pct), st = metrics.tsr(rows["success"]), "ok"
            ppct = 100.0 * pk / pn
            records.append({"task": "wiping", "model": model, "model_label": paper.MODEL_LABELS[model],
                            "weighting": w, "ours": pct, "paper": ppct, "diff": pct - ppct, "k": k,
                            "n": n, "paper_k": pk, "paper_n": pn, "status": st})
    return pd.DataFrame.from_records(records)


# Sensitivity row of the chunking table: exp(-m i) at this m besides the main m = 0.01.
EXP_SENSITIVITY_M = 0.1
SWITCH_SCHEMES = [(w, paper.EXP_WEIGHT_M) for w in paper.WEIGHTINGS] + [("exp", EXP_SENSITIVITY_M)]


def scheme_label(w: str, m: float) -> str:
    if w == "exp":
        return f"w_i=exp(-{m:g}*i)"
    return paper.WEIGHTING_LABELS[w]


def switch_frame(cfg: Config, run_dir: Path) -> pd.DataFrame:
    """Per (proposed model, weighting scheme): TSR, the grasp and switch times, the command's
    jump in the second after the switch against the second before, and how far the motion
    followed the new directive: the change of the wiping half-period (temporal) and of the tau4
    minimum (physical) from before to after the switch, as a fraction of the change the
    reference line predicts between the two commanded levels (1.0 = became the new level)."""
    refs = read_reference_lines(cfg, run_dir, "wiping")
    records = []
    for model in PROPOSED:
        df = read_rollouts(run_dir, "wiping", model)
        orient = read_orientation(run_dir, "wiping", model)
        for w, m in SWITCH_SCHEMES:
            rows = chunking_rows(df, w, m)
            rec = {"model": model, "model_label": paper.MODEL_LABELS[model], "weighting": w,
                   "exp_m": m if w == "exp" else math.nan, "scheme": scheme_label(w, m),
                   "k": 0, "n": 0}
            if rows is None or len(rows) == 0 or "switch_t_s" not in rows.columns:
                records.append({**rec, "status": "not run"})
                continue
            k, n, _ = metrics.tsr(rows["success"])
            rec.update(k=k, n=n, status="ok", grasped=int(rows["grasp_t_s"].notna().sum()),
                       switched_after_grasp=int((rows["switch_t_s"] > rows["grasp_t_s"]).sum()),
                       switch_jump_rad=float(rows["switch_jump_rad"].mean()),
                       pre_switch_jump_rad=float(rows["pre_switch_jump_rad"].mean()))
            for d, axis, col, per in (("temporal", 2, "half_period_s", 2 * paper.WIPING_CYCLES),
                                      ("physical", 1, "tau4_min", 1)):
                follow = []
                for r in rows.itertuples():
                    dz = getattr(r, f"z{axis}_after") - getattr(r, f"z{axis}")
                    if refs[d] is None or not np.isfinite(dz) or dz == 0:
                        continue
                    dx = orient[axis] * dz / (paper.Z_LEVELS[-1] - paper.Z_LEVELS[0])
                    expected = refs[d][0] * dx / per  # per half-cycle for the temporal feature
                    observed = getattr(r, f"post_{col}") - getattr(r, f"pre_{col}")
                    if np.isfinite(observed):
                        follow.append(observed / expected)
                rec[f"follow_{d}"] = float(np.mean(follow)) if follow else math.nan
                rec[f"follow_{d}_n"] = len(follow)
            records.append(rec)
    return pd.DataFrame.from_records(records)


def switch_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    def num(v, fmt="{:.2f}"):
        return fmt.format(v) if isinstance(v, (int, float)) and np.isfinite(v) else "--"
    head = ["Model", "weighting", "TSR", "grasped", "switched after grasp",
            "cmd jump after switch (rad)", "cmd jump before (rad)", "temporal followed",
            "physical followed"]
    rows = []
    for r in frame.itertuples():
        if r.status != "ok":
            rows.append([r.model_label, r.scheme, "not run"] + [""] * (len(head) - 3))
            continue
        rows.append([r.model_label, r.scheme, tsr_text(r.k, r.n), f"{r.grasped}/{r.n}",
                     f"{r.switched_after_grasp}/{r.n}", num(r.switch_jump_rad, "{:.4f}"),
                     num(r.pre_switch_jump_rad, "{:.4f}"),
                     f"{num(r.follow_temporal)} (n={r.follow_temporal_n})",
                     f"{num(r.follow_physical)} (n={r.follow_physical_n})"])
    footer = (f"Generated by {STAGE}.py from {run_dir}. Each trial grasps under its first "
              "directive and switches z_cmd once wiping is under way (times from the grasp). Jump: "
              "the largest step of a commanded arm joint angle between successive 40 ms commands "
              "in the second after the switch (before: the second before it), mean over trials. "
              "Followed: (change of the wiping half-period or of the mean per-half-cycle tau4 "
              "minimum from before to after the switch) / (the change this run's reference line "
              "predicts between the two commanded levels, x = (z + 2) / 4 on the head-oriented "
              "axis); 1.0 = the motion became the new level, 0 = it did not change; mean over the "
              "trials that switch that directive and have half-cycles on both sides.")
    return markdown("Online directive switch: what the weighting does to the command, and whether "
                    "the motion follows", head, rows, footer)


def reference_frame(cfg: Config, run_dir: Path, task: str) -> pd.DataFrame:
    refs = read_reference_lines(cfg, run_dir, task)
    records = []
    for d in column_directives(task):
        pa, pb = paper.REFERENCE_LINES[(task, d)]
        a, b, n = refs[d] if refs[d] is not None else (math.nan, math.nan, 0)
        records.append({"task": task, "directive": d, "slope": a, "paper_slope": pa,
                        "slope_diff": a - pa, "slope_rel_pct": 100 * (a - pa) / abs(pa),
                        "intercept": b, "paper_intercept": pb, "intercept_diff": b - pb,
                        "intercept_rel_pct": 100 * (b - pb) / abs(pb), "n_trials": n,
                        "status": "ok" if refs[d] is not None else "not run"})
    return pd.DataFrame.from_records(records)


# -------------------------------------------------------------------------------- rendering
def results_tables(frame: pd.DataFrame, task: str, run_dir: Path,
                   robust: bool = False) -> dict[str, str]:
    """Markdown and LaTeX of one task's results table: ours / paper / difference per model.
    robust: the frame pools every matched set of initial conditions (results_frame(robust=True))."""
    ds = column_directives(task)
    axis_name = {i + 1: f"z{i + 1} ({ABBREV[d]})" for i, d in enumerate(paper.DIRECTIVES[task])}
    axis_name[3] = "z3"
    title = {"wiping": "Wiping", "pick_and_place": "Pick-and-Place"}[task]
    caption = (("Robustness: success" if robust else "Success")
               + f" rate and modifier directive errors (MDE) in the {title} task")
    pooled = (" of all matched sets of initial conditions, MDE over each setting's mean feature"
              if robust else "")
    footer = (f"Generated by {STAGE}.py from {run_dir}. TSR over the z_cmd grid rollouts{pooled} "
              f"(weighting {paper.DEFAULT_WEIGHTING}); MDE per latent axis x directive against this run's "
              f"reference lines; bold: MDE < {paper.MDE_BOLD_BELOW:.2f}; --: fewer than "
              f"{paper.MDE_MIN_POINTS} successful rollouts with the feature (or one z only); "
              "Δ = ours - paper (TSR in percentage points). A proposed model's constrained axis "
              "whose weak-label head decreases with z is mirrored before the fit; its unmirrored "
              "(raw) MDE follows in brackets.")
    out = {}
    for fmt in ("md", "tex"):
        rows = []
        for model in ROW_ORDER:
            f = frame[frame["model"] == model]
            t = f[f["metric"] == "tsr"].iloc[0]
            ours_tsr = "not run" if t["status"] == "not run" else tsr_text(int(t["k"]), int(t["n"]))
            ours = [style(ours_tsr, False, fmt)]
            pap = [style(tsr_text(int(t["paper_k"]), int(t["paper_n"])), False, fmt)]
            dif = [diff_text(t["diff"], pp=True)]
            for axis in AXES:
                for d in ds:
                    c = f[(f["metric"] == "mde") & (f["axis"] == axis) & (f["directive"] == d)].iloc[0]
                    text, bold = mde_cell(c["ours"], c["status"])
                    text = style(text, bold, fmt)
                    if c["orientation"] == -1 and np.isfinite(c["ours_raw"]):
                        text += f" (raw {c['ours_raw']:.2f})"  # the axis was mirrored
                    ours.append(text)
                    ptext, pbold = mde_cell(c["paper"], "ok")
                    pap.append(style(ptext, pbold, fmt))
                    dif.append(diff_text(c["diff"], pp=False))
            label = paper.MODEL_LABELS[model]
            delta = "Δ" if fmt == "md" else "$\\Delta$"
            rows += [[label, "ours"] + ours, ["", "paper"] + pap, ["", delta] + dif]
        if fmt == "md":
            head = ["Model", "", "TSR"] + [f"{axis_name[a]} {ABBREV[d]}" for a in AXES for d in ds]
            out["md"] = markdown(caption, head, rows, footer)
        else:
            def tex_axis(a: int) -> str:
                return f"$z_{a}$" + (f"({ABBREV[paper.DIRECTIVES[task][a - 1]]})" if a < 3 else "")
            groups = " & ".join(f"\\multicolumn{{2}}{{c{'|' if a < 3 else ''}}}{{{tex_axis(a)}}}"
                                for a in AXES)
            head = [f"& & Task success & {groups} \\\\", "\\cline{4-9}",
                    "& & rate (TSR) & " + " & ".join(ABBREV[d] for _ in AXES for d in ds)]
            out["tex"] = latex(caption, "l|l|c|c|c|c|c|c|c", head, rows,
                               f"tab:{task}_results_repro", small=True, group=3)
    return out


def chunking_tables(frame: pd.DataFrame, run_dir: Path) -> dict[str, str]:
    caption = "Weighting function and task success rate (TSR) in action chunking (Wiping)"
    footer = (f"Generated by {STAGE}.py from {run_dir}. {paper.CHUNKING_TRIALS} trials per "
              "(model, weighting) with z_cmd changed online after the grasp; bold: 100%; Δ in "
              "percentage points. exp(-m i) uses m = 0.01; chunking_switch.md has m = 0.1 and "
              "what each weighting does at the switch.")
    out = {}
    for fmt in ("md", "tex"):
        rows = []
        for model in PROPOSED:
            f = frame[frame["model"] == model].set_index("weighting")
            ours, pap, dif = [], [], []
            for w in paper.WEIGHTINGS:
                c = f.loc[w]
                if c["status"] == "not run":
                    ours.append("not run")
                else:
                    ours.append(style(tsr_text(int(c["k"]), int(c["n"])), c["k"] == c["n"], fmt))
                pap.append(style(tsr_text(int(c["paper_k"]), int(c["paper_n"])),
                                 c["paper_k"] == c["paper_n"], fmt))
                dif.append(diff_text(c["diff"], pp=True))
            delta = "Δ" if fmt == "md" else "$\\Delta$"
            rows += [[paper.MODEL_LABELS[model], "ours"] + ours, ["", "paper"] + pap, ["", delta] + dif]
        if fmt == "md":
            head = ["Model", ""] + [paper.WEIGHTING_LABELS[w] for w in paper.WEIGHTINGS]
            out["md"] = markdown(caption, head, rows, footer)
        else:
            head = ["& & " + " & ".join(TEX_WEIGHTING[w] for w in paper.WEIGHTINGS)]
            out["tex"] = latex(caption, "c|c|c|c|c|c", head, rows, "tab:weight_repro",
                               small=True, group=3)
    return out


def reference_tables(frame: pd.DataFrame, task: str, run_dir: Path) -> dict[str, str]:
    title = {"wiping": "Wiping", "pick_and_place": "Pick-and-Place"}[task]
    caption = f"Reference line parameters (a, b) for the {title} task"
    footer = (f"Generated by {STAGE}.py from {run_dir}/data/{task}/reference/features.csv "
              "(successful trials; mean feature per level, then a least-squares line over the means).")

    def num(v: float, fmt_: str = "{:.3f}") -> str:
        return fmt_.format(v) if np.isfinite(v) else "not run"
    rows = [[r.directive.capitalize(), num(r.slope), f"{r.paper_slope:.3f}", num(r.slope_diff, "{:+.3f}"),
             num(r.slope_rel_pct, "{:+.1f}%"), num(r.intercept), f"{r.paper_intercept:.3f}",
             num(r.intercept_diff, "{:+.3f}"), num(r.intercept_rel_pct, "{:+.1f}%"), str(r.n_trials)]
            for r in frame.itertuples()]
    head = ["Modifier type", "slope a (ours)", "a (paper)", "Δa", "Δa (%)", "intercept b (ours)",
            "b (paper)", "Δb", "Δb (%)", "trials"]
    tex_head = ["Modifier Type & Slope ($a$) & paper & $\\Delta a$ & Intercept ($b$) & paper & "
                "$\\Delta b$"]
    tex_rows = [[r[i].replace("%", "\\%") for i in (0, 1, 2, 3, 5, 6, 7)] for r in rows]
    return {"md": markdown(caption, head, rows, footer),
            "tex": latex(caption, "c|c|c|c|c|c|c", tex_head, tex_rows, f"tab:reference_{task}_repro")}


# ------------------------------------------------------------------------------------ seeds
def spread_frame(frames: list[pd.DataFrame], keys: list[str]) -> pd.DataFrame:
    """Mean, sample std, n and the values themselves (one per run dir, "nan" where the cell has
    none) of `ours` per cell over run dirs; mean/std/n skip cells without a value."""
    allf = pd.concat([f[keys + ["ours"]].assign(run=i) for i, f in enumerate(frames)], ignore_index=True)
    rows = []
    for key, g in allf.groupby(keys, sort=False, dropna=False):
        vals = g.sort_values("run")["ours"].to_numpy(float)
        ok = vals[np.isfinite(vals)]
        rows.append(dict(zip(keys, key), mean=ok.mean() if ok.size else math.nan,
                         std=ok.std(ddof=1) if ok.size > 1 else math.nan, n=int(ok.size),
                         run_dirs=len(frames), values=" ".join(f"{v:.6g}" for v in vals)))
    return pd.DataFrame.from_records(rows)


def seeds_frame(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """The wiping results table's cells over run dirs (other training seeds)."""
    return spread_frame(frames, ["model", "model_label", "metric", "axis", "directive"])


def chunking_seeds_frame(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """The action-chunking table's TSR cells over run dirs."""
    return spread_frame(frames, ["model", "model_label", "weighting"])


def claims_by_run(claims: list[list[dict]]) -> pd.DataFrame:
    """The wiping claims' verdicts in each run dir, one check_claims list per run (the seeds train
    wiping only)."""
    rows = []
    for i, c in enumerate(claims[0]):
        if c["task"] != "wiping":
            continue
        verdicts = [cl[i]["verdict"] for cl in claims]
        rows.append({"id": c["id"], "claim": c["claim"],
                     **{f"run{j}": v for j, v in enumerate(verdicts)},
                     "reproduced_in": sum(v == "reproduced" for v in verdicts),
                     "evaluable_in": sum(v != "not evaluable" for v in verdicts)})
    return pd.DataFrame.from_records(rows)


def _spread_cell(r, digits: int) -> str:
    if r["n"] == 0:
        return "--"
    if r["n"] == 1:
        return f"{r['mean']:.{digits}f} (1)"
    return f"{r['mean']:.{digits}f} ± {r['std']:.{digits}f} ({r['n']})"


def _values(r, digits: int) -> str:
    return " / ".join("--" if v == "nan" else f"{float(v):.{digits}f}" for v in r["values"].split())


def seeds_markdown(frame: pd.DataFrame, chunking: pd.DataFrame | None, claims: pd.DataFrame,
                   run_dirs: list[Path]) -> str:
    ds = column_directives("wiping")
    head = ["Model", "TSR (%)", "TSR per run"] + [f"z{a} {ABBREV[d]}" for a in AXES for d in ds]
    rows = []
    for model in ROW_ORDER:
        f = frame[frame["model"] == model]
        tsr = f[f["metric"] == "tsr"].iloc[0]
        cells = [paper.MODEL_LABELS[model], _spread_cell(tsr, 1), _values(tsr, 1)]
        for a in AXES:
            for d in ds:
                r = f[(f["metric"] == "mde") & (f["axis"] == a) & (f["directive"] == d)].iloc[0]
                cells.append(_spread_cell(r, 2))
        rows.append(cells)
    lines = ["**Wiping: mean ± std (n) over training seeds**", ""] + markdown_rows(head, rows)
    if chunking is not None:
        ws = list(paper.WEIGHTINGS)
        rows = []
        for model in PROPOSED:
            f = chunking[chunking["model"] == model]
            cells = [paper.MODEL_LABELS[model]]
            for w in ws:
                r = f[f["weighting"] == w].iloc[0]
                cells.append(f"{_spread_cell(r, 0)}: {_values(r, 0)}")
            rows.append(cells)
        lines += ["", "**Action chunking (wiping): TSR (%) mean ± std (n), and per run**", ""]
        lines += markdown_rows(["Model"] + [paper.WEIGHTING_LABELS[w] for w in ws], rows)
    runs = [f"run{j}" for j in range(len(run_dirs))]
    rows = [[str(c["id"]), c["claim"]] + [c[r] for r in runs]
            + [f"{c['reproduced_in']} of {c['evaluable_in']} evaluable"] for _, c in claims.iterrows()]
    lines += ["", "**Wiping claims in each run**", ""]
    lines += markdown_rows(["#", "claim"] + runs + ["reproduced in"], rows)
    lines += ["", f"Generated by {STAGE}.py over {len(run_dirs)} run dirs: "
              + ", ".join(f"run{j} = {p}" for j, p in enumerate(run_dirs))
              + ". n = run dirs where the cell has a value; the runs share the demonstrations, "
              "datasets and rollout protocol and differ in the training seed.", ""]
    return "\n".join(lines)


def offset_cost_frame(run_dir: Path, tasks) -> pd.DataFrame:
    """TSR of matched set 0 with its object offset and again at zero offset (same start pose)."""
    rows = []
    for task in tasks:
        for model in ROW_ORDER:
            df = read_rollouts(run_dir, task, model)
            if df is None or "zero_offset" not in df.columns:
                continue
            g = df[(df["kind"] == "grid") & (df["init_set"] == 0)]
            zero = as_bool(g["zero_offset"])
            row = {"task": task, "model": model}
            for name, part in (("offset", g[~zero]), ("zero_offset", g[zero])):
                reasons = part.loc[~part["success"], "failure_reason"].value_counts()
                row.update({f"{name}_n": len(part), f"{name}_success": int(part["success"].sum()),
                            f"{name}_failures": "; ".join(f"{n}x {r}" for r, n in reasons.items())})
            row["mean_offset_mm"] = round(float(np.hypot(g.loc[~zero, "object_dx_mm"],
                                                         g.loc[~zero, "object_dy_mm"]).mean()), 1)
            rows.append(row)
    return pd.DataFrame(rows)


def offset_cost_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    rows = []
    for _, r in frame.iterrows():
        cells = [r["task"], paper.MODEL_LABELS[r["model"]], f"{r['mean_offset_mm']:.1f}"]
        for name in ("offset", "zero_offset"):
            k, n = r[f"{name}_success"], r[f"{name}_n"]
            cells.append(tsr_text(k, n) if n else "not run")
        cells.append(r["zero_offset_failures"] or "-")
        rows.append(cells)
    head = ["task", "model", "offset (mm)", "TSR with offset", "TSR at zero offset",
            "failures at zero offset"]
    footer = (f"Generated by {STAGE}.py from {run_dir}/rollouts/*/*/rollouts.csv: the grid "
              "rollouts of matched set 0 (one per z_cmd setting) and the same settings from the "
              "same start pose with the object at its nominal place (common/scripted_operator.py "
              "OBJECT_OFFSET_M; the policies cannot see the offset).")
    return markdown("What the unseen object offset costs: TSR of matched set 0, with its offset "
                    "and at zero offset (same start pose)", head, rows, footer)


def rollout_seeds(run_dir: Path, tasks) -> dict[str, list[int]]:
    seeds = {}
    for task in tasks:
        for model in ROW_ORDER:
            df = read_rollouts(run_dir, task, model)
            if df is not None and "seed" in df.columns:
                seeds[f"{task}/{model}"] = sorted(int(s) for s in df["seed"].dropna().unique())
    return seeds


def main(cfg: Config) -> list[Path]:
    run_dir = cfg.run_dir
    if not run_dir.is_dir():
        raise StageError(f"run directory {run_dir} does not exist (run stages 01-04 first)")
    for extra in cfg.extra_run_dirs:
        if not extra.is_dir():
            raise StageError(f"extra run directory {extra} does not exist")
    found = [p for t in cfg.tasks for p in [*(run_dir / "rollouts" / t).glob("*/rollouts.csv"),
                                            run_dir / "data" / t / "reference" / "features.csv"]
             if p.exists()]
    if not found:
        raise StageError(f"{run_dir} has no rollouts.csv and no reference features.csv for "
                         f"{', '.join(cfg.tasks)}: nothing to tabulate (run stages 01-04 first)")
    out_dir = run_dir / "tables"
    written: list[Path] = []

    def emit(name: str, texts: dict[str, str], frame: pd.DataFrame | None) -> None:
        for ext, text in texts.items():
            written.append(write_text(out_dir / f"{name}.{ext}", text))
        if frame is not None:
            written.append(write_csv(out_dir / f"{name}.csv", frame))

    results: dict[str, pd.DataFrame] = {}
    for task in cfg.tasks:
        results[task] = results_frame(cfg, run_dir, task)
        emit(f"{task}_results", results_tables(results[task], task, run_dir), results[task])
        robust = results_frame(cfg, run_dir, task, warn_missing=False, robust=True)
        texts = results_tables(robust, task, run_dir, robust=True)
        emit(f"{task}_results_robust", {"md": texts["md"]}, robust)
        ref = reference_frame(cfg, run_dir, task)
        emit(f"reference_lines_{task}", reference_tables(ref, task, run_dir), ref)
    chunking = None
    if "wiping" in cfg.tasks:
        chunking = chunking_frame(cfg, run_dir)
        emit("chunking", chunking_tables(chunking, run_dir), chunking)
        switch = switch_frame(cfg, run_dir)
        emit("chunking_switch", {"md": switch_markdown(switch, run_dir)}, switch)

    offsets = offset_cost_frame(run_dir, cfg.tasks)
    if len(offsets):
        emit("offset_cost", {"md": offset_cost_markdown(offsets, run_dir)}, offsets)

    claims = check_claims(results, chunking)
    written.append(write_text(out_dir / "claims.md", claims_markdown(claims, run_dir)))
    written.append(write_json(out_dir / "claims.json", claims))

    if cfg.extra_run_dirs and "wiping" in cfg.tasks:
        dirs = [run_dir, *cfg.extra_run_dirs]
        frames = [results["wiping"]] + [results_frame(cfg, d, "wiping") for d in cfg.extra_run_dirs]
        chunks = [chunking] + [chunking_frame(cfg, d) for d in cfg.extra_run_dirs]
        seeds, chunk_seeds = seeds_frame(frames), chunking_seeds_frame(chunks)
        by_run = claims_by_run([check_claims({"wiping": f}, c) for f, c in zip(frames, chunks)])
        emit("wiping_results_seeds", {"md": seeds_markdown(seeds, chunk_seeds, by_run, dirs)}, seeds)
        written.append(write_csv(out_dir / "chunking_seeds.csv", chunk_seeds))
        written.append(write_csv(out_dir / "claims_seeds.csv", by_run))

    manifest = {"stage": STAGE, "config": {"run_dir": str(run_dir), "profile": cfg.profile,
                                           "tasks": list(cfg.tasks),
                                           "extra_run_dirs": [str(p) for p in cfg.extra_run_dirs],
                                           "features_from_failed": cfg.features_from_failed},
                "rollout_seeds": rollout_seeds(run_dir, cfg.tasks), "warnings": cfg.warnings,
                "files": sorted(p.name for p in written)}
    written.append(write_json(out_dir / "manifest.json", manifest))
    verdicts = [c["verdict"] for c in claims]
    print(f"{STAGE}: wrote {len(written)} files to {out_dir} ({', '.join(cfg.tasks)}; claims: "
          f"{verdicts.count('reproduced')} reproduced, {verdicts.count('not reproduced')} not, "
          f"{verdicts.count('not evaluable')} not evaluable)")
    return written


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n\n")[0],
                     choices={"profile": PROFILES, "task": paper.TASKS})


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
