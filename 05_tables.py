"""Stage 05: the paper's tables from our rollouts, each beside the paper's values, and a claims check.

Purpose: rebuild Tables "Success rate and modifier directive conformity index" (Wiping,
Pick-and-Place), "Relationship between weight parameters and TSR in action chunking" and
"Reference line parameters (a, b)" from the files stages 01-04 wrote, with the paper's value
(common/paper.py) and the difference beside ours, every cell with its spread, and check the
paper's claims with intervals. The frames are computed in common/evaluate/results.py (the tuned
rows' placement too), the claims over training seeds in common/evaluate/claims.py over_seeds;
this file renders.

Inputs (only files):
  DIR/rollouts/<task>/<model>/rollouts.csv     one row per rollout (docs/INTERFACES.md)
  DIR/data/<task>/reference/features.csv       directive, level, trial, success, feature
  DIR/checkpoints/<task>/<model>/latents.json  Spearman of mu_k with each directive (orientation), KL

Outputs, under DIR/tables/:
  <task>_results.{md,csv,tex}   TSR and raw MDE per latent axis x directive: matched set 0 (the
                                paper's protocol), the 8 sets pooled [bootstrap 95% over sets], the
                                oriented variant, the paper's value, the difference
  starts.{md,csv}               TSR over independent starts [Wilson 95%]
  chunking.{md,csv,tex}         TSR per weighting, proposed models, wiping [Wilson 95%]
  chunking_switch.{md,csv}      the online-switch trials and their no-switch controls
  reference_lines_<task>.{md,csv,tex}, offset_cost.{md,csv}, latents.{md,csv} (KL per dim)
  response_<task>_<model>.png   feature against z per axis: every set's points, the fit, reference
  claims.{md,json}              each claim: paper, ours raw and oriented with intervals, verdicts
  seeds.{md,csv}, results_seeds.csv, results_pooled_seeds.csv, chunking_seeds.csv,
  chunking_pooled_seeds.csv     with --extra-run-dirs (other training seeds): every claim per
                                run and pooled over seeds x sets, the cells per run and pooled
                                (a run without --extra-run-dirs removes an earlier run's)
  manifest.json                 config, inputs, rollout seeds, warnings
Tuned rows (scripts/tuned.py, where DIR/tuned has any): each tuned model's row, labelled with its
weights, right after its paper-weights row in the results, starts, chunking and latents tables
(`row_label` in their csv), and a tuned verdict per claim beside the paper-weights verdicts, which
stay the headline. The response figures, chunking_switch and offset_cost stay paper-weights only.
Choices (common/paper.py CHOICES "mde_points", "mde_orientation", "intervals", "verdicts").

Usage:
  python 05_tables.py --profile cpu                       # results/cpu, both tasks
  python 05_tables.py --run-dir results/cpu --extra-run-dirs results/cpu/seeds/seed1
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from common import cli, paper
from common.evaluate import metrics, results as R
from common.evaluate.claims import (add_tuned_verdicts, check_claims, claim_reads, claims_markdown,
                                    over_seeds)
from common.paper import (DIRECTIVE_ABBREV as ABBREV, LATENT_AXES as AXES,
                          PROPOSED_MODELS as PROPOSED, TABLE_ROW_ORDER as ROW_ORDER,
                          table_directives as column_directives)
from common.evaluate.figures import response_figure
from common.io import (PROFILES, StageError, check_choice, default_run_dir, run_stage, write_csv,
                       write_json, write_text)
from common.evaluate.tables import (defined_text, diff_text, interval_text, latex, markdown, mde_cell, num,
                                    style, tsr_text)

STAGE = "05_tables"
TEX_WEIGHTING = {"none": "No weight", "inv": "$w_i=1/(i+1)$", "exp": "$w_i=\\exp(-m i)$",
                 "invlog": "$w_i=1/\\log(i+1)$"}


@dataclass
class Config:
    """Configuration of stage 05 (no randomness beyond the fixed bootstrap seed)."""

    run_dir: Path | None = None
    """run directory to read and write under (default results/<profile>)"""
    profile: str = "cpu"
    """profile the run dir was made with: smoke, cpu or paper"""
    task: str | None = None
    """wiping or pick_and_place; None = both"""
    tuned_run_dir: Path | None = None
    """the tuned rows' run dir (scripts/tuned.py); default DIR/tuned, read where it has any"""
    extra_run_dirs: tuple[Path, ...] = ()
    """other run dirs of the same data and protocol (other training seeds): tables/seeds.*"""
    features_from_failed: bool = False
    """also fit MDE lines to features of failed rollouts (default: successful rollouts only)"""
    no_figures: bool = False
    """skip the response figures (about 1.5 s each; the tests of the tables' numbers skip them)"""
    warnings: list[str] = field(default_factory=list, repr=False, metadata={"cli": False})
    """the warnings of this run (collected for manifest.json)"""

    def __post_init__(self) -> None:
        check_choice("profile", self.profile, PROFILES)
        if self.task is not None:
            check_choice("task", self.task, paper.TASKS)
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))
        self.extra_run_dirs = tuple(Path(p) for p in self.extra_run_dirs)
        self.tuned_run_dir = cli.as_path(self.tuned_run_dir, self.run_dir / R.TUNED_DIR)

    @property
    def tasks(self) -> tuple[str, ...]:
        return paper.TASKS if self.task is None else (self.task,)


def results_tables(frame: pd.DataFrame, task: str, run_dir: Path) -> dict[str, str]:
    """Markdown and LaTeX of one task's results table. Per model: set 0 (the paper's protocol),
    all sets pooled with the bootstrap interval (raw MDE), the oriented MDE where its rule mirrors
    the axis, the paper, and the difference pooled - paper."""
    ds = column_directives(task)
    axis_name = {i + 1: f"z{i + 1} ({ABBREV[d]})" for i, d in enumerate(paper.DIRECTIVES[task])}
    axis_name[3] = "z3"
    title = {"wiping": "Wiping", "pick_and_place": "Pick-and-Place"}[task]
    k_sets = int(frame["n_sets"].max())
    caption = f"Success rate and modifier directive errors (MDE) in the {title} task"
    footer = (f"Generated by {STAGE}.py from {run_dir}. TSR over the z_cmd grid rollouts (weighting "
              f"{paper.DEFAULT_WEIGHTING}); MDE as the paper writes it (raw: x = (z + 2) / 4 as "
              f"commanded) per latent axis x directive against this run's reference lines. Rows: set 0 "
              f"= matched set 0 of initial conditions (one rollout per setting, the paper's protocol); "
              f"{k_sets} sets = one line through the points of all {k_sets} matched sets, [95% "
              f"bootstrap interval over sets], (points; the share of resamples in which the cell is "
              f"defined, where not all: each undefined one counts at the worse end, so past 2.5% "
              f"the interval is unbounded); oriented = the same with x mirrored where "
              f"the Spearman of mu_k with the directive's labels on validation windows is negative "
              f"(one rule for all models; '=' where nothing is mirrored; 'undetermined', left raw, "
              f"where the latent carries no information: KL per dim < {R.ORIENT_MIN_KL:.2g} nats "
              f"or |Spearman| < {R.ORIENT_MIN_ABS_SPEARMAN:.3f}, CHOICES 'mde_orientation'). "
              f"Bold: MDE < "
              f"{paper.MDE_BOLD_BELOW:.2f}; --: fewer than {paper.MDE_MIN_POINTS} successful rollouts "
              f"with the feature (or one z only); Δ = {k_sets} sets - paper (TSR in percentage points).")
    out = {}
    for fmt in ("md", "tex"):
        rows = []
        for label, f in R.row_groups(frame, ROW_ORDER):
            t = f[f["metric"] == "tsr"].iloc[0]
            ran = t["status"] != "not run"
            r0 = [style(tsr_text(int(t["k_set0"]), int(t["n_set0"])) if ran else "not run", False, fmt)]
            rk = [style((tsr_text(int(t["k"]), int(t["n"])) + interval_text(t["ci_lo"], t["ci_hi"], 0))
                        if ran else "not run", False, fmt)]
            ro = [""]
            pap = [style(tsr_text(int(t["paper_k"]), int(t["paper_n"])), False, fmt)]
            dif = [diff_text(t["diff"], pp=True) if ran else ""]
            for axis in AXES:
                for d in ds:
                    c = f[(f["metric"] == "mde") & (f["axis"] == axis) & (f["directive"] == d)].iloc[0]
                    ok = c["status"] in ("ok", "--")
                    v0 = c["set0"] if ok else math.nan
                    text, bold = mde_cell(v0, "ok" if ok else c["status"])
                    r0.append(style(text, bold, fmt))
                    text, bold = mde_cell(c["pooled"] if ok else math.nan, c["status"])
                    if ok and np.isfinite(c["pooled"]):
                        text = style(text, bold, fmt) + interval_text(c["ci_lo"], c["ci_hi"], 2)
                        share = defined_text(c["defined_pct"])
                        text += f" ({int(c['n_points'])}{'; ' + share if share else ''})"
                    rk.append(text)
                    if not ok or c["orientation"] == 1:
                        ro.append("=" if ok else "")
                    elif c["orientation"] == R.UNDETERMINED:
                        ro.append("undetermined")
                    else:
                        otext, obold = mde_cell(c["oriented_pooled"], "ok")
                        ro.append(style(otext, obold, fmt)
                                  + interval_text(c["oriented_ci_lo"], c["oriented_ci_hi"], 2)
                                  + (f" ({defined_text(c['oriented_defined_pct'])})"
                                     if defined_text(c["oriented_defined_pct"]) else ""))
                    ptext, pbold = mde_cell(c["paper"], "ok")
                    pap.append(style(ptext, pbold, fmt))
                    dif.append(diff_text(c["diff"], pp=False) if ok else "")
            delta = "Δ" if fmt == "md" else "$\\Delta$"
            rows += [[style(label, False, fmt), "set 0"] + r0, ["", f"{k_sets} sets"] + rk,
                     ["", "oriented"] + ro, ["", "paper"] + pap, ["", delta] + dif]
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
                               f"tab:{task}_results_repro", small=True, group=5)
    return out


def chunking_tables(frame: pd.DataFrame, run_dir: Path) -> dict[str, str]:
    caption = "Weighting function and task success rate (TSR) in action chunking (Wiping)"
    footer = (f"Generated by {STAGE}.py from {run_dir}. Online-switch trials per (model, weighting) "
              "with z_cmd changed after the grasp (paper: 5), [Wilson 95% interval]; bold: 100%; "
              "Δ in percentage points. reached switch: the TSR over the trials that grasped and "
              "reached their switch [Wilson 95%], what speaks to the weighting (a trial that fails "
              "before the switch failed to grasp). exp(-m i) uses m = 0.01; chunking_switch.md "
              "has m = 0.1, the no-switch controls, and what happens before and after the switch.")
    out = {}
    for fmt in ("md", "tex"):
        rows = []
        for label, f in R.row_groups(frame, PROPOSED):
            f = f.set_index("weighting")
            ours, reached, pap, dif = [], [], [], []
            for w in paper.WEIGHTINGS:
                c = f.loc[w]
                if c["status"] == "not run":
                    ours.append("not run")
                else:
                    ours.append(style(tsr_text(int(c["k"]), int(c["n"])), c["k"] == c["n"], fmt)
                                + interval_text(c["ci_lo"], c["ci_hi"], 0))
                if c["n_reached"] > 0:
                    reached.append(style(tsr_text(int(c["k_reached"]), int(c["n_reached"])), False, fmt)
                                   + interval_text(c["ci_lo_reached"], c["ci_hi_reached"], 0))
                else:
                    reached.append("--")
                pap.append(style(tsr_text(int(c["paper_k"]), int(c["paper_n"])),
                                 c["paper_k"] == c["paper_n"], fmt))
                dif.append(diff_text(c["diff"], pp=True))
            delta = "Δ" if fmt == "md" else "$\\Delta$"
            rows += [[style(label, False, fmt), "ours"] + ours, ["", "reached switch"] + reached,
                     ["", "paper"] + pap, ["", delta] + dif]
        if fmt == "md":
            head = ["Model", ""] + [paper.WEIGHTING_LABELS[w] for w in paper.WEIGHTINGS]
            out["md"] = markdown(caption, head, rows, footer)
        else:
            head = ["& & " + " & ".join(TEX_WEIGHTING[w] for w in paper.WEIGHTINGS)]
            out["tex"] = latex(caption, "c|c|c|c|c|c", head, rows, "tab:weight_repro",
                               small=True, group=4)
    return out


def switch_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    head = ["Model", "weighting", "trials", "TSR [95%]", "reached switch", "failed before",
            "failed after", "cmd oscillation (mrad)", "osc. before / after switch (mrad)",
            "jump after / before (rad)", "temporal followed", "physical followed",
            "temporal: switched − control [95%] (pairs)", "physical: switched − control [95%] (pairs)",
            "failures"]
    rows = []
    for r in frame.itertuples():
        kind = "no switch (control)" if r.control else "switched"
        if r.status != "ok":
            rows.append([r.model_label, r.scheme, kind, "not run"] + [""] * (len(head) - 4))
            continue
        rows.append([r.model_label, r.scheme, kind, tsr_text(r.k, r.n) + interval_text(r.ci_lo, r.ci_hi, 0),
                     f"{r.reached_switch}/{r.n}", str(r.failed_before_switch), str(r.failed_after_switch),
                     num(1e3 * r.cmd_osc_rad), f"{num(1e3 * r.cmd_osc_pre_rad)} / {num(1e3 * r.cmd_osc_post_rad)}",
                     f"{num(r.switch_jump_rad, '{:.4f}')} / {num(r.pre_switch_jump_rad, '{:.4f}')}",
                     f"{num(r.follow_temporal)} (n={r.follow_temporal_n})",
                     f"{num(r.follow_physical)} (n={r.follow_physical_n})",
                     paired_text(r, "temporal"), paired_text(r, "physical"),
                     "; ".join(x for x in (r.failures_before, r.failures_after) if x) or "-"])
    footer = (f"Generated by {STAGE}.py from {run_dir}. Each trial grasps under its first directive "
              "and switches z_cmd once wiping is under way (times from the grasp); its control is the "
              "same trial (same start, same weighting) with z_cmd held. Reached switch: grasped, and "
              "the switch time inside the rollout; failures before / after it. Oscillation: RMS of "
              "the second difference of the commanded arm joint angles (common/evaluate/rollout.py "
              "command_oscillation), median over trials, over the trial after its first second and "
              "during steady wiping before (grasp + 1 s to the switch) / after the switch. Jump: the "
              "largest step of a commanded joint angle in the second after (before) the switch, "
              "median. Followed: (change of the wiping half-period or of the per-half-cycle tau4 "
              "minimum from before to after the switch) / (the change this run's reference line "
              "predicts between the two commanded levels, x = (z + 2) / 4 as commanded); for a "
              "control, its own change over the switched trial's prediction. 1 = became the new "
              "level, 0 = unchanged. Switched − control: that ratio of each switched trial minus "
              "its control's (the same trial with z_cmd held), mean over the trials where both "
              "have it, [bootstrap 95% over trials], (pairs); what says whether the motion "
              "followed the switch (per trial in chunking_switch.csv).")
    return markdown("Online directive switch and its no-switch control", head, rows, footer)


def paired_text(r, d: str) -> str:
    """'mean [lo, hi] (n)' of a switched row's paired switched - control difference, '' else."""
    n = getattr(r, f"follow_{d}_paired_n", math.nan)
    if r.control or not np.isfinite(n):
        return ""
    lo, hi = getattr(r, f"follow_{d}_paired_lo"), getattr(r, f"follow_{d}_paired_hi")
    return f"{num(getattr(r, f'follow_{d}_paired'))}{interval_text(lo, hi, 2)} ({int(n)})"


def starts_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    rows = [[r["task"], R.label_of(r), r["kind"], f"{r['successes']}/{r['n']}", f"{r['tsr']:.1f}%",
             f"[{r['ci_lo']:.1f}, {r['ci_hi']:.1f}]", r["failures"] if isinstance(r["failures"], str)
             and r["failures"] else "-"] for _, r in frame.iterrows()]
    footer = (f"Generated by {STAGE}.py from {run_dir}/rollouts. starts: independent starts at "
              "neutral z (0, 0, 0), one rollout each (common/evaluate/rollout.py N_STARTS); grid_neutral: "
              "the all-zero grid setting of each matched set. Wilson 95% interval in %.")
    if frame["kind"].eq("starts_pooled").any():
        footer += (" starts_seed<k>: the same starts, training seed k; starts_pooled: over the seeds, "
                   "its interval a Student t over the seeds' TSRs (metrics.seed_interval).")
    return markdown("Task success over independent starts", ["task", "model", "kind", "successes",
                                                             "TSR", "95% interval", "failures"],
                    rows, footer)


def latents_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    dims = [c for c in frame.columns if c.startswith("kl_z")]
    moved = "against_last_iterate" in frame
    rows = [[r["task"], R.label_of(r)] + [f"{r[c]:.3g}" for c in dims + ["kl_total"]]
            + ([r["against_last_iterate"] if isinstance(r["against_last_iterate"], str)
                and r["against_last_iterate"] else "- (it is evaluated)"] if moved else [])
            for _, r in frame.iterrows()]
    footer = (f"Generated by {STAGE}.py from {run_dir}/checkpoints/*/*/latents.json: the KL of each "
              "latent dim to the prior (nats, mean over the validation windows) under the evaluated "
              f"weights (paper.EVALUATED_ARM = {paper.EVALUATED_ARM}). Near 0: the posterior has "
              "collapsed and z carries nothing for the decoder to follow. Against the last iterate: "
              f"the dims whose KL crosses paper.KL_OPEN ({paper.KL_OPEN:g} nats) between the last "
              "iterate (latents_last.json) and the evaluated weights; none: no dim crosses it.")
    return markdown("KL per latent dim on the validation windows", ["task", "model"]
                    + [c[3:] for c in dims] + ["total"]
                    + (["against the last iterate"] if moved else []), rows, footer)


def reference_tables(frame: pd.DataFrame, task: str, run_dir: Path) -> dict[str, str]:
    title = {"wiping": "Wiping", "pick_and_place": "Pick-and-Place"}[task]
    caption = f"Reference line parameters (a, b) for the {title} task"
    footer = (f"Generated by {STAGE}.py from {run_dir}/data/{task}/reference/features.csv "
              "(successful trials; mean feature per level, then a least-squares line over the means).")
    rows = [[r.directive.capitalize(), num(r.slope, "{:.3f}"), f"{r.paper_slope:.3f}",
             num(r.slope_diff, "{:+.3f}"), num(r.slope_rel_pct, "{:+.1f}%"), num(r.intercept, "{:.3f}"),
             f"{r.paper_intercept:.3f}", num(r.intercept_diff, "{:+.3f}"),
             num(r.intercept_rel_pct, "{:+.1f}%"), str(r.n_trials)] for r in frame.itertuples()]
    head = ["Modifier type", "slope a (ours)", "a (paper)", "Δa", "Δa (%)", "intercept b (ours)",
            "b (paper)", "Δb", "Δb (%)", "trials"]
    tex_head = ["Modifier Type & Slope ($a$) & paper & $\\Delta a$ & Intercept ($b$) & paper & "
                "$\\Delta b$"]
    tex_rows = [[r[i].replace("%", "\\%") for i in (0, 1, 2, 3, 5, 6, 7)] for r in rows]
    return {"md": markdown(caption, head, rows, footer),
            "tex": latex(caption, "c|c|c|c|c|c|c", tex_head, tex_rows, f"tab:reference_{task}_repro")}


def offset_cost_markdown(frame: pd.DataFrame, run_dir: Path) -> str:
    rows = []
    for _, r in frame.iterrows():
        cells = [r["task"], paper.MODEL_LABELS[r["model"]], f"{r['mean_offset_mm']:.1f}"]
        cells += [tsr_text(r[f"{n}_success"], r[f"{n}_n"]) if r[f"{n}_n"] else "not run"
                  for n in ("offset", "zero_offset")]
        rows.append(cells + [r["zero_offset_failures"] or "-"])
    head = ["task", "model", "offset (mm)", "TSR with offset", "TSR at zero offset",
            "failures at zero offset"]
    footer = (f"Generated by {STAGE}.py from {run_dir}/rollouts/*/*/rollouts.csv: the grid rollouts "
              "of matched set 0 and the same settings from the same start pose with the object at its "
              "nominal place (common/sim/scripted_operator.py OBJECT_OFFSET_M; the policies cannot see it).")
    return markdown("What the unseen object offset costs: TSR of matched set 0, with its offset "
                    "and at zero offset (same start pose)", head, rows, footer)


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
        written.extend(write_text(out_dir / f"{name}.{ext}", text) for ext, text in texts.items())
        if frame is not None:
            written.append(write_csv(out_dir / f"{name}.csv", frame))

    # The tuned rows (scripts/tuned.py): each beside its model's paper-weights row, and the frames
    # the tuned claims read, with each tuned row in place of its model's.
    tdir = cfg.tuned_run_dir
    tuned = {t: R.read_tuned(tdir, t) for t in cfg.tasks}

    results, results_tuned = {}, {}
    for task in cfg.tasks:
        results[task] = R.results_frame(cfg, run_dir, task)
        frame, reps = results[task]
        results_tuned[task] = results[task]
        if tuned[task]:
            tframe, treps = R.results_frame(cfg, tdir, task, warn_missing=False, ref_dir=run_dir)
            trows = R.only_tuned(tframe, tuned[task])
            results_tuned[task] = (R.substitute_tuned(frame, trows),
                                   {**{k: v for k, v in reps.items() if k[0] not in tuned[task]},
                                    **{k: v for k, v in treps.items() if k[0] in tuned[task]}})
            frame = R.with_tuned(frame, trows)
        emit(f"{task}_results", results_tables(frame, task, run_dir), frame)
        ref = R.reference_frame(cfg, run_dir, task)
        emit(f"reference_lines_{task}", reference_tables(ref, task, run_dir), ref)
        refs = R.read_reference_lines(cfg, run_dir, task)
        for model in () if cfg.no_figures else ROW_ORDER:
            fig = response_figure(R.response_points(cfg, run_dir, task, model), task, model, refs, out_dir / f"response_{task}_{model}.png")
            written += [fig] if fig else []
    chunking = chunking_tuned = None
    if "wiping" in cfg.tasks:
        chunking = chunking_tuned = R.chunking_frame(cfg, run_dir)
        shown = chunking
        if any(m in PROPOSED for m in tuned["wiping"]):
            trows = R.only_tuned(R.chunking_frame(cfg, tdir), tuned["wiping"])
            chunking_tuned, shown = R.substitute_tuned(chunking, trows), R.with_tuned(chunking, trows)
        emit("chunking", chunking_tables(shown, run_dir), shown)
        switch = R.switch_frame(cfg, run_dir)
        emit("chunking_switch", {"md": switch_markdown(switch, run_dir)}, switch)
    starts = R.starts_seeds_frame(run_dir, cfg.extra_run_dirs, cfg.tasks)
    for name, frame, render in (("starts", R.add_tuned_rows(starts, R.starts_frame(tdir, cfg.tasks), tuned),
                                 starts_markdown),
                                ("offset_cost", R.offset_cost_frame(run_dir, cfg.tasks), offset_cost_markdown),
                                ("latents", R.add_tuned_rows(R.latents_frame(run_dir, cfg.tasks),
                                                             R.latents_frame(tdir, cfg.tasks), tuned),
                                 latents_markdown)):
        if len(frame):
            emit(name, {"md": render(frame, run_dir)}, frame)

    n_sets = int(max(f["n_sets"].max() for f, _ in results.values()))
    claims = check_claims(results, chunking)
    if any(tuned.values()):
        add_tuned_verdicts(claims, check_claims(results_tuned, chunking_tuned),
                           claim_reads(results, chunking), {(t, m) for t in tuned for m in tuned[t]})
    written.append(write_text(out_dir / "claims.md", claims_markdown(claims, run_dir, n_sets)))
    written.append(write_json(out_dir / "claims.json", claims))

    if cfg.extra_run_dirs:  # other training seeds: each run's claims, and all runs pooled
        by_run, seeds_md, seeds_csvs = over_seeds(cfg, [run_dir, *cfg.extra_run_dirs], results, chunking)
        emit("seeds", {"md": seeds_md}, by_run)
        written += [write_csv(out_dir / name, frame) for name, frame in seeds_csvs.items()]
    else:  # a run without seeds: the seeds tables of an earlier run would not be this run's
        for name in SEEDS_FILES:
            if (out_dir / name).exists():
                (out_dir / name).unlink()
                print(f"{STAGE}: removed {out_dir / name} (an earlier run's seeds; add "
                      f"--extra-run-dirs to remake it)")

    manifest = {"stage": STAGE, "config": {"run_dir": str(run_dir), "profile": cfg.profile,
                                           "tasks": list(cfg.tasks),
                                           "extra_run_dirs": [str(p) for p in cfg.extra_run_dirs],
                                           "features_from_failed": cfg.features_from_failed},
                "bootstrap": {"reps": metrics.BOOTSTRAP_REPS, "seed": metrics.BOOTSTRAP_SEED,
                              "matched_sets": n_sets},
                **({"tuned": {"run_dir": str(tdir), **{t: {m: r["label"] for m, r in recs.items()}
                                                        for t, recs in tuned.items() if recs}}}
                   if any(tuned.values()) else {}),
                "rollout_seeds": R.rollout_seeds(run_dir, cfg.tasks), "warnings": cfg.warnings,
                "files": sorted(p.name for p in written)}
    written.append(write_json(out_dir / "manifest.json", manifest))
    verdicts = [c["verdict_raw"] for c in claims]
    print(f"{STAGE}: wrote {len(written)} files to {out_dir} ({', '.join(cfg.tasks)}; claims, raw "
          f"MDE: " + ", ".join(f"{verdicts.count(v)} {v}" for v in
                               ("reproduced", "not reproduced", "inconclusive", "not evaluable")) + ")")
    return written


SEEDS_FILES = ("seeds.md", "seeds.csv", "results_seeds.csv", "results_pooled_seeds.csv",
               "chunking_seeds.csv", "chunking_pooled_seeds.csv")


def parse_args(argv=None) -> Config:
    return cli.parse(Config, argv, __doc__.split("\n\n")[0],
                     choices={"profile": PROFILES, "task": paper.TASKS})


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
