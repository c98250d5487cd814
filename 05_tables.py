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

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from common import metrics, paper
from common.io import (PROFILES, StageError, default_run_dir, read_json, run_stage, write_csv,
                       write_json, write_text)

STAGE = "05_tables"
ABBREV = {"temporal": "temp", "physical": "phys", "spatial": "spat"}
ROW_ORDER = ("cvae_lstm", "cvae_lstm_proposed", "act", "act_proposed")  # the paper's row order
PROPOSED = ("cvae_lstm_proposed", "act_proposed")
BASELINE_OF = {"cvae_lstm_proposed": "cvae_lstm", "act_proposed": "act"}
AXES = (1, 2, 3)
PAPER_RESULTS = {"wiping": paper.PAPER_WIPING, "pick_and_place": paper.PAPER_PICK_AND_PLACE}
TEX_WEIGHTING = {"none": "No weight", "inv": "$w_i=1/(i+1)$", "exp": "$w_i=\\exp(-m i)$",
                 "invlog": "$w_i=1/\\log(i+1)$"}
# Claim thresholds, each from the paper's wording (see CLAIMS below).
PP_HIGH_TSR = 90.0  # "all models achieved high task success rates" (Limitation)
PP_MDE_ABOVE = 1.00  # "the MDEs exceeded 1.00 for most directive-latent variable combinations"
ENTANGLED_MDE_MIN = 0.90  # CVAE-LSTM "MDEs exceeding 1.00 across all latent variables" (min 0.92)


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
    warnings: list[str] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise StageError(f"unknown profile {self.profile!r}; valid: {', '.join(PROFILES)}")
        if self.task is not None and self.task not in paper.TASKS:
            raise StageError(f"unknown task {self.task!r}; valid: {', '.join(paper.TASKS)}")
        self.run_dir = Path(self.run_dir) if self.run_dir is not None else default_run_dir(self.profile)
        self.extra_run_dirs = tuple(Path(p) for p in self.extra_run_dirs)

    @property
    def tasks(self) -> tuple[str, ...]:
        return paper.TASKS if self.task is None else (self.task,)


def warn(cfg: Config, message: str) -> None:
    if message not in cfg.warnings:
        cfg.warnings.append(message)
        print(f"warning: {message}", file=sys.stderr)


def column_directives(task: str) -> tuple[str, ...]:
    """Directive columns in the paper's table order: temporal first (temp|phys, temp|spat)."""
    ds = paper.DIRECTIVES[task]
    return ("temporal",) + tuple(d for d in ds if d != "temporal")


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
    lines = ["**Online directive switch: what the weighting does to the command, and whether the "
             "motion follows**", "", "| " + " | ".join(head) + " |",
             "|" + "|".join("---" for _ in head) + "|"]
    for r in frame.itertuples():
        if r.status != "ok":
            lines.append(f"| {r.model_label} | {r.scheme} | not run |" + " |" * (len(head) - 3))
            continue
        lines.append(f"| {r.model_label} | {r.scheme} | {tsr_text(r.k, r.n)} | {r.grasped}/{r.n} | "
                     f"{r.switched_after_grasp}/{r.n} | {num(r.switch_jump_rad, '{:.4f}')} | "
                     f"{num(r.pre_switch_jump_rad, '{:.4f}')} | "
                     f"{num(r.follow_temporal)} (n={r.follow_temporal_n}) | "
                     f"{num(r.follow_physical)} (n={r.follow_physical_n}) |")
    lines += ["", f"Generated by {STAGE}.py from {run_dir}. Each trial grasps under its first "
              "directive and switches z_cmd once wiping is under way (times from the grasp). Jump: "
              "the largest step of a commanded arm joint angle between successive 40 ms commands "
              "in the second after the switch (before: the second before it), mean over trials. "
              "Followed: (change of the wiping half-period or of the mean per-half-cycle tau4 "
              "minimum from before to after the switch) / (the change this run's reference line "
              "predicts between the two commanded levels, x = (z + 2) / 4 on the head-oriented "
              "axis); 1.0 = the motion became the new level, 0 = it did not change; mean over the "
              "trials that switch that directive and have half-cycles on both sides.", ""]
    return "\n".join(lines)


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
def tsr_text(k: int, n: int) -> str:
    return f"{100.0 * k / n:.1f}% [{k}/{n}]"


def mde_cell(v: float, status: str) -> tuple[str, bool]:
    if status != "ok" or not np.isfinite(v):
        return (status if status in ("not run", "no ref") else "--"), False
    return f"{v:.2f}", v < paper.MDE_BOLD_BELOW


def style(text: str, bold: bool, fmt: str) -> str:
    if fmt == "tex":
        text = text.replace("%", "\\%")
        return f"\\textbf{{{text}}}" if bold else text
    return f"**{text}**" if bold else text


def diff_text(d: float, pp: bool) -> str:
    if not np.isfinite(d):
        return ""
    return f"{d:+.1f} pp" if pp else f"{d:+.2f}"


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
            lines = [f"**{caption}**", "", "| " + " | ".join(head) + " |",
                     "|" + "|".join("---" for _ in head) + "|"]
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            out["md"] = "\n".join(lines + ["", footer, ""])
        else:
            def tex_axis(a: int) -> str:
                return f"$z_{a}$" + (f"({ABBREV[paper.DIRECTIVES[task][a - 1]]})" if a < 3 else "")
            groups = " & ".join(f"\\multicolumn{{2}}{{c{'|' if a < 3 else ''}}}{{{tex_axis(a)}}}"
                                for a in AXES)
            lines = ["\\begin{table}[htbp]", "  \\centering", f"  \\caption{{{caption} (ours vs. paper)}}",
                     "  \\small", "  \\begin{tabular}{l|l|c|c|c|c|c|c|c}", "    \\hline",
                     f"    & & Task success & {groups} \\\\", "    \\cline{4-9}",
                     "    & & rate (TSR) & " + " & ".join(ABBREV[d] for _ in AXES for d in ds)
                     + " \\\\", "    \\hline\\hline"]
            for i, r in enumerate(rows):
                lines.append("    " + " & ".join(r) + " \\\\")
                if i % 3 == 2:
                    lines.append("    \\hline")
            lines += ["  \\end{tabular}", f"  \\label{{tab:{task}_results_repro}}", "\\end{table}", ""]
            out["tex"] = "\n".join(lines)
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
            lines = [f"**{caption}**", "", "| " + " | ".join(head) + " |",
                     "|" + "|".join("---" for _ in head) + "|"]
            lines += ["| " + " | ".join(r) + " |" for r in rows]
            out["md"] = "\n".join(lines + ["", footer, ""])
        else:
            lines = ["\\begin{table}[htbp]", "  \\centering", f"  \\caption{{{caption} (ours vs. paper)}}",
                     "  \\small", "  \\begin{tabular}{c|c|c|c|c|c}", "    \\hline",
                     "    & & " + " & ".join(TEX_WEIGHTING[w] for w in paper.WEIGHTINGS) + " \\\\",
                     "    \\hline\\hline"]
            for i, r in enumerate(rows):
                lines.append("    " + " & ".join(r) + " \\\\")
                if i % 3 == 2:
                    lines.append("    \\hline")
            lines += ["  \\end{tabular}", "  \\label{tab:weight_repro}", "\\end{table}", ""]
            out["tex"] = "\n".join(lines)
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
    md = [f"**{caption}**", "", "| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    tex = ["\\begin{table}[htbp]", "  \\centering", f"  \\caption{{{caption} (ours vs. paper)}}",
           "  \\begin{tabular}{c|c|c|c|c|c|c}", "    \\hline",
           "    Modifier Type & Slope ($a$) & paper & $\\Delta a$ & Intercept ($b$) & paper & $\\Delta b$ \\\\",
           "    \\hline\\hline"]
    tex += ["    " + " & ".join(r[i].replace("%", "\\%") for i in (0, 1, 2, 3, 5, 6, 7)) + " \\\\"
            for r in rows]
    tex += ["    \\hline", "  \\end{tabular}", f"  \\label{{tab:reference_{task}_repro}}", "\\end{table}", ""]
    return {"md": "\n".join(md + ["", footer, ""]), "tex": "\n".join(tex)}


# ----------------------------------------------------------------------------------- claims
class Lookup:
    """Numbers a claim reads: ours (from the frames just built) or the paper's (paper.py)."""

    def __init__(self, results: dict[str, pd.DataFrame] | None, chunking: pd.DataFrame | None):
        self.results, self.chunking, self.is_paper = results, chunking, results is None

    def tsr(self, task: str, model: str) -> float | None:
        if self.is_paper:
            k, n = PAPER_RESULTS[task][model]["tsr"]
            return 100.0 * k / n
        f = self.results.get(task)
        if f is None:
            return None
        c = f[(f["model"] == model) & (f["metric"] == "tsr")].iloc[0]
        return None if c["status"] != "ok" else float(c["ours"])

    def mde(self, task: str, model: str, axis: int, d: str) -> float | None:
        if self.is_paper:
            return PAPER_RESULTS[task][model]["mde"][(axis, d)]
        f = self.results.get(task)
        if f is None:
            return None
        c = f[(f["model"] == model) & (f["metric"] == "mde") & (f["axis"] == axis)
              & (f["directive"] == d)].iloc[0]
        return None if c["status"] != "ok" else float(c["ours"])

    def mde_status(self, task: str, model: str) -> bool:
        """True when the model's MDE cells were computed (its rollouts and references exist)."""
        if self.is_paper:
            return True
        f = self.results.get(task)
        if f is None:
            return False
        c = f[(f["model"] == model) & (f["metric"] == "mde")]
        return bool(len(c)) and not c["status"].isin(["not run", "no ref"]).any()

    def chunk(self, model: str, w: str) -> float | None:
        if self.is_paper:
            k, n = paper.PAPER_CHUNKING[model][w]
            return 100.0 * k / n
        if self.chunking is None:
            return None
        c = self.chunking[(self.chunking["model"] == model) & (self.chunking["weighting"] == w)].iloc[0]
        return None if c["status"] != "ok" else float(c["ours"])


def _all(vals: dict) -> bool:
    return all(v is not None for v in vals.values())


def _all_hold(vals: dict, pred) -> bool | None:
    """An 'all cells' claim: False as soon as one known cell fails it (the unknown ones cannot save
    it), None while some cell is unknown, else True."""
    known = [x for x in vals.values() if x is not None]
    if not all(pred(x) for x in known):
        return False
    return None if len(known) < len(vals) else True


def claim_constrained_lower(L: Lookup):
    v = {"MDE z2-temp proposed": L.mde("wiping", "cvae_lstm_proposed", 2, "temporal"),
         "MDE z2-temp baseline": L.mde("wiping", "cvae_lstm", 2, "temporal"),
         "MDE z1-phys proposed": L.mde("wiping", "cvae_lstm_proposed", 1, "physical"),
         "MDE z1-phys baseline": L.mde("wiping", "cvae_lstm", 1, "physical")}
    if not _all(v):
        return None, v
    return (v["MDE z2-temp proposed"] < v["MDE z2-temp baseline"]
            and v["MDE z1-phys proposed"] < v["MDE z1-phys baseline"]), v


def claim_z2_temp_bold(L: Lookup):
    v = {"MDE z2-temp": L.mde("wiping", "cvae_lstm_proposed", 2, "temporal")}
    return (None if not _all(v) else v["MDE z2-temp"] < paper.MDE_BOLD_BELOW), v


def claim_act_fails(L: Lookup):
    v = {"TSR ACT": L.tsr("wiping", "act")}
    return (None if not _all(v) else v["TSR ACT"] == 0.0), v


def claim_act_proposed_better(L: Lookup):
    v = {"TSR ACT (Proposed)": L.tsr("wiping", "act_proposed"), "TSR ACT": L.tsr("wiping", "act")}
    return (None if not _all(v) else v["TSR ACT (Proposed)"] > v["TSR ACT"]), v


def claim_proposed_higher_tsr(L: Lookup):
    v = {}
    for p in PROPOSED:
        v[f"TSR {paper.MODEL_LABELS[p]}"] = L.tsr("wiping", p)
        v[f"TSR {paper.MODEL_LABELS[BASELINE_OF[p]]}"] = L.tsr("wiping", BASELINE_OF[p])
    if not _all(v):
        return None, v
    pairs = [(L.tsr("wiping", p), L.tsr("wiping", BASELINE_OF[p])) for p in PROPOSED]
    return all(a >= b for a, b in pairs) and any(a > b for a, b in pairs), v


def claim_chunk(w: str, target: float):
    def check(L: Lookup):
        v = {f"TSR {paper.MODEL_LABELS[m]} [{w}]": L.chunk(m, w) for m in PROPOSED}
        return _all_hold(v, lambda x: x == target), v
    return check


def claim_pp_high_tsr(L: Lookup):
    v = {f"TSR {paper.MODEL_LABELS[m]}": L.tsr("pick_and_place", m) for m in ROW_ORDER}
    return _all_hold(v, lambda x: x >= PP_HIGH_TSR), v


def claim_pp_mde_mostly_high(L: Lookup):
    cells = [L.mde("pick_and_place", m, a, d) for m in ROW_ORDER for a in AXES
             for d in column_directives("pick_and_place")]
    ran = all(L.mde_status("pick_and_place", m) for m in ROW_ORDER)
    evaluable = [c for c in cells if c is not None]
    v = {"cells > 1.00": sum(c > PP_MDE_ABOVE for c in evaluable), "evaluable cells": len(evaluable)}
    if not ran or not evaluable:
        return None, v
    return 2 * v["cells > 1.00"] > v["evaluable cells"], v


def claim_baseline_entangled(L: Lookup):
    v = {f"MDE z{a}-{ABBREV[d]}": L.mde("wiping", "cvae_lstm", a, d) for a in AXES
         for d in column_directives("wiping")}
    return _all_hold(v, lambda x: x >= ENTANGLED_MDE_MIN), v


def claim_act_proposed_z1_temp(L: Lookup):
    v = {"MDE z1-temp": L.mde("wiping", "act_proposed", 1, "temporal")}
    return (None if not _all(v) else v["MDE z1-temp"] < paper.MDE_BOLD_BELOW), v


CLAIMS = [  # (the task whose tables the claim reads, the claim, its check)
    ("wiping", "CVAE-LSTM (Proposed) has a lower MDE than the baseline CVAE-LSTM on its constrained "
     "axes (z2-temporal and z1-physical), wiping", claim_constrained_lower),
    ("wiping", f"CVAE-LSTM (Proposed) z2 temporal MDE is below {paper.MDE_BOLD_BELOW:.2f} (bold), wiping",
     claim_z2_temp_bold),
    ("wiping", "The ACT baseline fails the wiping task (TSR 0%)", claim_act_fails),
    ("wiping", "ACT (Proposed) has a higher wiping TSR than ACT", claim_act_proposed_better),
    ("wiping", "The proposed models reach higher wiping TSR than the baselines (each proposed model "
     ">= its baseline, at least one strictly higher)", claim_proposed_higher_tsr),
    ("wiping", "Without weighting (No weight) both proposed models reach 0% TSR in action chunking",
     claim_chunk("none", 0.0)),
    ("wiping", "With w_i = 1/log(i+1) both proposed models reach 100% TSR in action chunking",
     claim_chunk("invlog", 100.0)),
    ("pick_and_place", f"Pick-and-place: all four models reach a high TSR (>= {PP_HIGH_TSR:.0f}%)",
     claim_pp_high_tsr),
    ("pick_and_place", f"Pick-and-place: most MDEs exceed {PP_MDE_ABOVE:.2f} (more than half of all "
     "evaluable model x axis x directive cells), i.e. the directives are not captured",
     claim_pp_mde_mostly_high),
    ("wiping", f"Baseline CVAE-LSTM is entangled on wiping: all six MDEs >= {ENTANGLED_MDE_MIN:.2f}",
     claim_baseline_entangled),
    ("wiping", f"ACT (Proposed) z1 temporal MDE is below {paper.MDE_BOLD_BELOW:.2f} (bold), wiping",
     claim_act_proposed_z1_temp),
]


def fmt_number(name: str, v) -> str:
    if v is None:
        return f"{name} n/a"
    if name.startswith("TSR"):
        return f"{name} {v:.1f}%"
    if name.startswith("MDE"):
        return f"{name} {v:.2f}"
    return f"{name} {v}"


def check_claims(results: dict[str, pd.DataFrame], chunking: pd.DataFrame | None) -> list[dict]:
    ours_l, paper_l = Lookup(results, chunking), Lookup(None, None)
    out = []
    for i, (task, text, fn) in enumerate(CLAIMS, start=1):
        held, ours = fn(ours_l)
        in_paper, pap = fn(paper_l)
        verdict = {None: "not evaluable", True: "reproduced", False: "not reproduced"}[held]
        out.append({"id": i, "task": task, "claim": text, "paper": pap, "ours": ours,
                    "holds_in_paper": in_paper, "verdict": verdict})
    return out


def claims_markdown(claims: list[dict], run_dir: Path) -> str:
    lines = ["**Claims of the paper, checked against this run**", "",
             "| # | claim | paper | ours | verdict |", "|---|---|---|---|---|"]
    for c in claims:
        pap = "; ".join(fmt_number(k, v) for k, v in c["paper"].items())
        if not c["holds_in_paper"]:
            pap += " (the paper's own numbers do not satisfy this reading)"
        ours = "; ".join(fmt_number(k, v) for k, v in c["ours"].items())
        lines.append(f"| {c['id']} | {c['claim']} | {pap} | {ours} | {c['verdict']} |")
    counts = {v: sum(c["verdict"] == v for c in claims)
              for v in ("reproduced", "not reproduced", "not evaluable")}
    lines += ["", f"{counts['reproduced']} reproduced, {counts['not reproduced']} not reproduced, "
              f"{counts['not evaluable']} not evaluable (missing rollouts, or '--' cells).", "",
              f"Generated by {STAGE}.py from the tables it built in {run_dir}/tables.", ""]
    return "\n".join(lines)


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
    lines = ["**Wiping: mean ± std (n) over training seeds**", "", "| " + " | ".join(head) + " |",
             "|" + "|".join("---" for _ in head) + "|"]
    for model in ROW_ORDER:
        f = frame[frame["model"] == model]
        tsr = f[f["metric"] == "tsr"].iloc[0]
        cells = [paper.MODEL_LABELS[model], _spread_cell(tsr, 1), _values(tsr, 1)]
        for a in AXES:
            for d in ds:
                r = f[(f["metric"] == "mde") & (f["axis"] == a) & (f["directive"] == d)].iloc[0]
                cells.append(_spread_cell(r, 2))
        lines.append("| " + " | ".join(cells) + " |")
    if chunking is not None:
        ws = list(paper.WEIGHTINGS)
        lines += ["", "**Action chunking (wiping): TSR (%) mean ± std (n), and per run**", "",
                  "| Model | " + " | ".join(paper.WEIGHTING_LABELS[w] for w in ws) + " |",
                  "|---|" + "---|" * len(ws)]
        for model in PROPOSED:
            f = chunking[chunking["model"] == model]
            cells = [paper.MODEL_LABELS[model]]
            for w in ws:
                r = f[f["weighting"] == w].iloc[0]
                cells.append(f"{_spread_cell(r, 0)}: {_values(r, 0)}")
            lines.append("| " + " | ".join(cells) + " |")
    runs = [f"run{j}" for j in range(len(run_dirs))]
    lines += ["", "**Wiping claims in each run**", "",
              "| # | claim | " + " | ".join(runs) + " | reproduced in |", "|---|---|" + "---|" * (len(runs) + 1)]
    for _, c in claims.iterrows():
        lines.append(f"| {c['id']} | {c['claim']} | " + " | ".join(c[r] for r in runs)
                     + f" | {c['reproduced_in']} of {c['evaluable_in']} evaluable |")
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
    lines = ["**What the unseen object offset costs: TSR of matched set 0, with its offset and at "
             "zero offset (same start pose)**", "",
             "| task | model | offset (mm) | TSR with offset | TSR at zero offset | failures at zero offset |",
             "|---|---|---|---|---|---|"]
    for _, r in frame.iterrows():
        cells = [r["task"], paper.MODEL_LABELS[r["model"]], f"{r['mean_offset_mm']:.1f}"]
        for name in ("offset", "zero_offset"):
            k, n = r[f"{name}_success"], r[f"{name}_n"]
            cells.append(f"{100 * k / n:.1f}% [{k}/{n}]" if n else "not run")
        cells.append(r["zero_offset_failures"] or "-")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Generated by {STAGE}.py from {run_dir}/rollouts/*/*/rollouts.csv: the grid "
              "rollouts of matched set 0 (one per z_cmd setting) and the same settings from the "
              "same start pose with the object at its nominal place (common/operator.py "
              "OBJECT_OFFSET_M; the policies cannot see the offset).", ""]
    return "\n".join(lines)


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
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run-dir", type=Path, default=None, help="run directory (default results/<profile>)")
    p.add_argument("--profile", choices=PROFILES, default="cpu", help="profile (default cpu)")
    p.add_argument("--task", choices=paper.TASKS, default=None, help="one task (default both)")
    p.add_argument("--extra-run-dirs", type=Path, nargs="*", default=(),
                   help="other run dirs (other training seeds) for wiping_results_seeds")
    p.add_argument("--features-from-failed", action="store_true",
                   help="also fit MDE lines to features of failed rollouts")
    a = p.parse_args(argv)
    return Config(run_dir=a.run_dir, profile=a.profile, task=a.task,
                  extra_run_dirs=tuple(a.extra_run_dirs), features_from_failed=a.features_from_failed)


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
