"""The paper's claims, each as conditions on the results tables, judged with their intervals.

A claim reads quantities through a `Lookup`: ours (common/evaluate/results.py frames; pooled over the
matched sets, with bootstrap replicates; chunking TSRs with Wilson intervals) or the paper's
numbers (common/paper.py), so one function judges both. Each claim returns the quantities it read
and a list of conditions `Cond(lhs, op, rhs)`; paper.CHOICES "verdicts" states the rule:

  reproduced      every condition's 95% interval lies on the claim's side of its threshold
  not reproduced  some condition's interval lies wholly on the other side
  inconclusive    otherwise (an interval straddles a threshold)
  not evaluable   a quantity is missing ('not run', '--')

A difference of two grid quantities of one task uses the paired bootstrap of the difference (the
same resampled sets for both). Verdicts are given for the raw MDE (the paper's formula), for the
oriented variant, and as a point verdict on matched set 0 alone (the paper's protocol).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from common import paper
from common.evaluate import metrics, results as R
from common.paper import (BASELINE_OF, DIRECTIVE_ABBREV as ABBREV, LATENT_AXES as AXES,
                          PROPOSED_MODELS as PROPOSED, TABLE_ROW_ORDER as ROW_ORDER,
                          table_directives as column_directives)
from common.evaluate.tables import interval_text, markdown_rows

PAPER_RESULTS = paper.PAPER_RESULTS
# Readings of the paper's words as numbers (Results, Limitation):
PP_HIGH_TSR = 90.0  # "all models achieved high task success rates" (Limitation)
PP_MDE_ABOVE = 1.00  # "the MDEs exceeded 1.00 for most directive-latent variable combinations"
ENTANGLED_MDE_MIN = 0.90  # CVAE-LSTM "MDEs exceeding 1.00 across all latent variables" (min 0.92)
VERDICTS = ("reproduced", "not reproduced", "inconclusive", "not evaluable")
NO_SET0 = "—"  # the set-0 column of a claim on the chunking trials, which have no matched sets
NO_TUNED = "no tuned row"  # the tuned column of a claim that reads no model with a tuned row


@dataclass
class Q:
    """A quantity: its value, a 95% interval, and (grid cells) its bootstrap replicates."""
    point: float
    lo: float = math.nan
    hi: float = math.nan
    reps: np.ndarray | None = None

    @staticmethod
    def exact(v: float) -> "Q":
        """A value without an interval (the paper's numbers; a set-0 point)."""
        return Q(float(v))

    def interval(self) -> tuple[float, float]:
        """(lo, hi); an end may be infinite (metrics.percentile_interval: undefined resamples)."""
        if not (np.isnan(self.lo) or np.isnan(self.hi)):
            return self.lo, self.hi
        return self.point, self.point

    def text(self, digits: int, unit: str = "") -> str:
        s = f"{self.point:.{digits}f}{unit}"
        if not (np.isnan(self.lo) or np.isnan(self.hi)):
            s += f" [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"
        share = metrics.defined_share(self.reps) if self.reps is not None else 1.0
        if share < 1:
            s += f" (defined in {100 * share:.1f}% of resamples)"
        return s


def derive(fn, *qs: Q) -> Q:
    """fn(values) -> float applied to the points and, when every quantity has replicates of one
    length (one task's paired bootstrap), to each replicate; otherwise the interval is built from
    the inputs' interval ends (conservative: every combination of ends)."""
    point = float(fn([q.point for q in qs]))
    reps = [q.reps for q in qs]
    if all(r is not None for r in reps) and len({len(r) for r in reps}) == 1:
        stacked = np.stack(reps, axis=1)
        out = np.array([fn(list(row)) for row in stacked], np.float64)
        lo, hi = metrics.percentile_interval(out)
        return Q(point, lo, hi, out)
    ends = [sorted(set(q.interval())) for q in qs]
    if sum(len(e) > 1 for e in ends) > 8:  # too many combinations to bound: no interval
        return Q(point)
    vals = [float(fn(list(c))) for c in itertools.product(*ends)]
    return Q(point, min(vals), max(vals), None)


@dataclass
class Cond:
    lhs: Q | None
    op: str  # '<', '<=', '>', '>=', '=='
    rhs: Q | float | None


def judge(c: Cond) -> tuple[str, bool | None]:
    """(verdict with the interval, point verdict) of one condition."""
    if c.lhs is None or c.rhs is None or not np.isfinite(c.lhs.point):
        return "not evaluable", None
    rhs = Q.exact(c.rhs) if isinstance(c.rhs, (int, float)) else c.rhs
    if not np.isfinite(rhs.point):
        return "not evaluable", None
    d = derive(lambda v: v[0] - v[1], c.lhs, rhs)
    lo, hi = d.interval()
    p = d.point
    if c.op == "==":
        if not (np.isfinite(lo) and np.isfinite(hi)):  # unbounded: contains 0, decides nothing
            return "inconclusive", p == 0
        return ("reproduced" if lo <= 0 <= hi else "not reproduced"), p == 0
    sign = 1 if c.op in ("<", "<=") else -1  # '<': holds when d < 0
    lo, hi = sorted((sign * lo, sign * hi))
    p = sign * p
    strict = c.op in ("<", ">")
    holds = (hi < 0) if strict else (hi <= 0)
    fails = (lo >= 0) if strict else (lo > 0)
    return ("reproduced" if holds else "not reproduced" if fails else "inconclusive"), \
        (p < 0 if strict else p <= 0)


def combine(verdicts: list[str]) -> str:
    for v in ("not reproduced", "not evaluable", "inconclusive"):
        if v in verdicts:
            return v
    return "reproduced"


class Lookup:
    """Quantities a claim reads: the paper's (results None), or ours from the results frames
    (task -> (frame, reps)) and the chunking frame. variant: 'raw' | 'oriented' MDE; scope:
    'pooled' (all matched sets, with intervals) | 'set0' (matched set 0, points only)."""

    def __init__(self, results: dict | None, chunking: pd.DataFrame | None,
                 variant: str = "raw", scope: str = "pooled"):
        self.results, self.chunking, self.is_paper = results, chunking, results is None
        self.variant, self.scope = variant, scope
        self.no_set0 = False  # set when a set-0 lookup read a quantity that has no set 0
        self.read: set[tuple[str, str]] = set()  # the (task, model) rows a claim read

    def _cell(self, task: str, model: str, metric: str, axis: int, d: str) -> Q | None:
        self.read.add((task, model))
        entry = (self.results or {}).get(task)
        if entry is None:
            return None
        frame, reps = entry
        rows = frame[(frame["model"] == model) & (frame["metric"] == metric)
                     & (frame["axis"] == axis) & (frame["directive"] == d)]
        if not len(rows) or rows.iloc[0]["status"] != "ok":
            return None
        c = rows.iloc[0]
        prefix = "oriented_" if self.variant == "oriented" else ""
        if self.scope == "set0":
            v = float(c[f"{prefix}set0"])
            return Q.exact(v) if np.isfinite(v) else None
        v = float(c[f"{prefix}pooled"])
        if not np.isfinite(v):
            return None
        return Q(v, float(c[f"{prefix}ci_lo"]), float(c[f"{prefix}ci_hi"]),
                 reps.get((model, metric, axis, d, self.variant)))

    def tsr(self, task: str, model: str) -> Q | None:
        if self.is_paper:
            k, n = PAPER_RESULTS[task][model]["tsr"]
            return Q.exact(100.0 * k / n)
        return self._cell(task, model, "tsr", 0, "")

    def mde(self, task: str, model: str, axis: int, d: str) -> Q | None:
        if self.is_paper:
            v = PAPER_RESULTS[task][model]["mde"][(axis, d)]
            return None if v is None else Q.exact(v)
        return self._cell(task, model, "mde", axis, d)

    def mde_ran(self, task: str, model: str) -> bool:
        """True when the model's MDE cells were computed (its rollouts and references exist)."""
        if self.is_paper:
            return True
        entry = (self.results or {}).get(task)
        if entry is None:
            return False
        c = entry[0][(entry[0]["model"] == model) & (entry[0]["metric"] == "mde")]
        return bool(len(c)) and not c["status"].isin(["not run", "no ref"]).any()

    def chunk(self, model: str, w: str) -> Q | None:
        if self.is_paper:
            k, n = paper.PAPER_CHUNKING[model][w]
            return Q.exact(100.0 * k / n)
        self.read.add(("wiping", model))
        if self.chunking is None:
            return None
        c = self.chunking[(self.chunking["model"] == model) & (self.chunking["weighting"] == w)]
        if not len(c) or c.iloc[0]["status"] != "ok":
            return None
        c = c.iloc[0]
        if self.scope == "set0":  # the chunking trials are independent starts, not matched sets
            self.no_set0 = True
            return None
        return Q(float(c["ours"]), float(c["ci_lo"]), float(c["ci_hi"]))


def claim_constrained_lower(L: Lookup):
    v = {"MDE z2-temp proposed": L.mde("wiping", "cvae_lstm_proposed", 2, "temporal"),
         "MDE z2-temp baseline": L.mde("wiping", "cvae_lstm", 2, "temporal"),
         "MDE z1-phys proposed": L.mde("wiping", "cvae_lstm_proposed", 1, "physical"),
         "MDE z1-phys baseline": L.mde("wiping", "cvae_lstm", 1, "physical")}
    return v, [Cond(v["MDE z2-temp proposed"], "<", v["MDE z2-temp baseline"]),
               Cond(v["MDE z1-phys proposed"], "<", v["MDE z1-phys baseline"])]


def claim_z2_temp_bold(L: Lookup):
    v = {"MDE z2-temp": L.mde("wiping", "cvae_lstm_proposed", 2, "temporal")}
    return v, [Cond(v["MDE z2-temp"], "<", paper.MDE_BOLD_BELOW)]


def claim_act_fails(L: Lookup):
    v = {"TSR ACT": L.tsr("wiping", "act")}
    return v, [Cond(v["TSR ACT"], "==", 0.0)]


def claim_act_proposed_better(L: Lookup):
    v = {"TSR ACT (Proposed)": L.tsr("wiping", "act_proposed"), "TSR ACT": L.tsr("wiping", "act")}
    return v, [Cond(v["TSR ACT (Proposed)"], ">", v["TSR ACT"])]


def claim_proposed_higher_tsr(L: Lookup):
    v, conds, gaps = {}, [], []
    for p in PROPOSED:
        a, b = L.tsr("wiping", p), L.tsr("wiping", BASELINE_OF[p])
        v[f"TSR {paper.MODEL_LABELS[p]}"], v[f"TSR {paper.MODEL_LABELS[BASELINE_OF[p]]}"] = a, b
        conds.append(Cond(a, ">=", b))
        gaps.append(None if a is None or b is None else derive(lambda x: x[0] - x[1], a, b))
    best = None if None in gaps else derive(max, *gaps)
    return v, conds + [Cond(best, ">", 0.0)]


def claim_chunk(w: str, target: float):
    def check(L: Lookup):
        v = {f"TSR {paper.MODEL_LABELS[m]} [{w}]": L.chunk(m, w) for m in PROPOSED}
        return v, [Cond(q, "==", target) for q in v.values()]
    return check


def claim_pp_high_tsr(L: Lookup):
    v = {f"TSR {paper.MODEL_LABELS[m]}": L.tsr("pick_and_place", m) for m in ROW_ORDER}
    return v, [Cond(q, ">=", PP_HIGH_TSR) for q in v.values()]


def claim_pp_mde_mostly_high(L: Lookup):
    cells = [L.mde("pick_and_place", m, a + 1, d) for m in ROW_ORDER for a in paper.GRID_AXES[
        "proposed" if m in PROPOSED else "baseline"] for d in column_directives("pick_and_place")]
    known = [c for c in cells if c is not None]
    ran = all(L.mde_ran("pick_and_place", m) for m in ROW_ORDER)
    if not ran or not known:
        return {"cells > 1.00 minus the others": None}, [Cond(None, ">", 0.0)]

    def margin(vals):  # (cells above 1.00) - (the other cells) in one resample; undefined
        if not all(np.isfinite(vals)):  # when a cell is (metrics.percentile_interval)
            return math.nan
        return float(2 * sum(x > PP_MDE_ABOVE for x in vals) - len(vals))
    m = derive(margin, *known)
    values = {"cells > 1.00 minus the others": m, "evaluable cells": Q.exact(len(known)),
              "cells": Q.exact(len(cells))}
    # paper.CHOICES "claims": a missing cell leaves the claim not evaluable (no minimum share)
    return values, [Cond(m if len(known) == len(cells) else None, ">", 0.0)]


def claim_baseline_entangled(L: Lookup):
    v = {f"MDE z{a}-{ABBREV[d]}": L.mde("wiping", "cvae_lstm", a, d) for a in AXES
         for d in column_directives("wiping")}
    return v, [Cond(q, ">=", ENTANGLED_MDE_MIN) for q in v.values()]


def claim_act_proposed_z1_temp(L: Lookup):
    v = {"MDE z1-temp": L.mde("wiping", "act_proposed", 1, "temporal")}
    return v, [Cond(v["MDE z1-temp"], "<", paper.MDE_BOLD_BELOW)]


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
MDE_CLAIMS = {1, 2, 9, 10, 11}  # the claims an oriented MDE can change


def fmt_q(name: str, q: Q | None) -> str:
    if q is None:
        return f"{name} n/a"
    if name.startswith("TSR"):
        return f"{name} {q.text(1, '%')}"
    if name.startswith("MDE"):
        return f"{name} {q.text(2)}"
    return f"{name} {q.text(0)}"


def paper_text(values: dict[str, float | None]) -> str:
    """A claim's paper numbers (claims.json "paper") as the claims table writes them."""
    return "; ".join(f"{k} n/a" if v is None else fmt_q(k, Q.exact(v)) for k, v in values.items())


def claim_keys(claim_id: int) -> list[str]:
    """The names of the quantities claim `claim_id` reads, in the claim's own order (the order of
    the claims table and of seeds.csv's values; claims.json stores them sorted)."""
    values, _ = CLAIMS[claim_id - 1][2](Lookup(None, None))
    return list(values)


def _evaluate(fn, L: Lookup) -> tuple[dict, str, bool | None]:
    values, conds = fn(L)
    judged = [judge(c) for c in conds]
    points = [p for _, p in judged]
    point = None if None in points else all(points)
    if L.no_set0:
        return values, NO_SET0, None
    return values, combine([v for v, _ in judged]), point


def check_claims(results: dict, chunking: pd.DataFrame | None) -> list[dict]:
    """Every claim: the paper's numbers and whether they satisfy our reading; ours raw and
    oriented (pooled over the matched sets, with intervals) and their verdicts; the set-0 point
    verdict. results: task -> (results frame, bootstrap reps) from common/evaluate/results.py."""
    out = []
    for i, (task, text, fn) in enumerate(CLAIMS, start=1):
        pap, _, in_paper = _evaluate(fn, Lookup(None, None))
        rec = {"id": i, "task": task, "claim": text, "holds_in_paper": in_paper,
               "paper": {k: None if q is None else q.point for k, q in pap.items()}}
        for variant in ("raw", "oriented"):
            vals, verdict, _ = _evaluate(fn, Lookup(results, chunking, variant))
            rec[f"ours_{variant}"] = {k: fmt_q(k, q) for k, q in vals.items()}
            rec[f"verdict_{variant}"] = verdict
        _, v0, set0 = _evaluate(fn, Lookup(results, chunking, "raw", "set0"))
        rec["verdict_set0"] = v0 if v0 == NO_SET0 else {None: "not evaluable", True: "reproduced",
                                                        False: "not reproduced"}[set0]
        rec["verdict"] = rec["verdict_raw"]
        out.append(rec)
    return out


def claim_reads(results: dict, chunking: pd.DataFrame | None) -> list[set[tuple[str, str]]]:
    """The (task, model) rows each claim reads (which claims a tuned row can change)."""
    out = []
    for _, _, fn in CLAIMS:
        L = Lookup(results, chunking)
        fn(L)
        out.append(L.read)
    return out


def add_tuned_verdicts(claims: list[dict], tuned_claims: list[dict], reads: list[set],
                       tuned: set[tuple[str, str]]) -> None:
    """Each claim's raw verdict with the tuned rows in place of their models' paper-weights rows
    (`ours_tuned`, `verdict_tuned`), or 'no tuned row' where the claim reads none of them."""
    for c, t, r in zip(claims, tuned_claims, reads):
        if r & tuned:
            c["ours_tuned"], c["verdict_tuned"] = t["ours_raw"], t["verdict_raw"]
        else:
            c["ours_tuned"], c["verdict_tuned"] = None, NO_TUNED


def claims_markdown(claims: list[dict], run_dir: Path, n_sets: int, stage: str = "05_tables") -> str:
    has_tuned = any("verdict_tuned" in c for c in claims)
    rows = []
    for c in claims:
        pap = paper_text(c["paper"])
        if not c["holds_in_paper"]:
            pap += " (the paper's own numbers do not satisfy this reading)"
        raw = "; ".join(c["ours_raw"].values())
        if c["id"] in MDE_CLAIMS and c["ours_oriented"] != c["ours_raw"]:
            oriented = "; ".join(c["ours_oriented"].values())
        else:
            oriented = "same as raw"
        rows.append([str(c["id"]), c["claim"], pap, raw, f"**{c['verdict_raw']}**", oriented,
                     c["verdict_oriented"], c["verdict_set0"]])
        if has_tuned:
            rows[-1] += ["; ".join(c["ours_tuned"].values()) if c["ours_tuned"] else "--",
                         c["verdict_tuned"]]
    head = ["#", "claim", "paper", f"ours, raw MDE, {n_sets} sets [95% interval]", "verdict (raw)",
            "ours, oriented MDE", "verdict (oriented)", "set 0 only (raw, point)"]
    head += ["ours, tuned weights (raw)", "verdict (tuned)"] if has_tuned else []
    lines = ["**Claims of the paper, checked against this run**", ""] + markdown_rows(head, rows)
    for variant in ("raw", "oriented", "set0") + (("tuned",) if has_tuned else ()):
        counts = {v: sum(c[f"verdict_{variant}"] == v for c in claims) for v in VERDICTS}
        label = {"raw": "Raw MDE (the paper's formula)", "oriented": "Oriented MDE",
                 "set0": "Set 0 only (points, raw)",
                 "tuned": "Tuned weights, where a claim reads a tuned row (raw)"}[variant]
        if variant == "tuned":
            counts[NO_TUNED] = sum(c["verdict_tuned"] == NO_TUNED for c in claims)
        no_set0 = sum(c[f"verdict_{variant}"] == NO_SET0 for c in claims)
        extra = f", {no_set0} {NO_SET0} (chunking trials: no matched set 0)" if no_set0 else ""
        lines += ["", f"{label}: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + extra + "."]
    lines += ["", f"Generated by {stage}.py from the tables it built in {run_dir}/tables. Ours: "
              f"pooled over {n_sets} matched sets of initial conditions, with a bootstrap 95% interval "
              "over sets (grid cells) or a Wilson 95% interval (chunking TSRs); a resample in which a "
              "cell is undefined counts at the interval's worse end, so a cell undefined in more "
              "than 2.5% of resamples has an unbounded interval (CHOICES 'undefined_resamples'). "
              "A claim over many cells needs every cell: one missing cell leaves it not evaluable, "
              "with no minimum share (claim 9; CHOICES 'claims'). Verdict rule: common/paper.py "
              "CHOICES 'verdicts'; the oriented MDE and when an axis is left raw as undetermined: "
              "CHOICES 'mde_orientation'."
              + (" Tuned: the claim judged with each tuned row (the loss weights the grid selected, "
                 "scripts/tuned.py) in place of its model's paper-weights row; the paper-weights "
                 "verdicts stay the headline." if has_tuned else ""), ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------------ over seeds
def claims_by_run(claims: list[list[dict]], pooled: list[dict]) -> pd.DataFrame:
    """Every claim's raw verdict in each run dir (one check_claims list per run, run0 = the main
    run) and over all runs pooled (seeds x matched sets, raw and oriented), with the number of
    runs it is reproduced and evaluable in."""
    rows = []
    for i, c in enumerate(claims[0]):
        verdicts = [cl[i]["verdict_raw"] for cl in claims]
        rows.append({"id": c["id"], "task": c["task"], "claim": c["claim"],
                     **{f"run{j}": v for j, v in enumerate(verdicts)},
                     "pooled_raw": pooled[i]["verdict_raw"],
                     "pooled_oriented": pooled[i]["verdict_oriented"],
                     "pooled_values": "; ".join(pooled[i]["ours_raw"].values()),
                     "reproduced_in": sum(v == "reproduced" for v in verdicts),
                     "evaluable_in": sum(v != "not evaluable" for v in verdicts)})
    return pd.DataFrame.from_records(rows)


def over_seeds(cfg, run_dirs: list[Path], results: dict, chunking: pd.DataFrame | None
               ) -> tuple[pd.DataFrame, str, dict[str, pd.DataFrame]]:
    """Every claim in each run dir and pooled over seeds x matched sets (05's tables/seeds.*).
    run_dirs[0] is the main run, whose results frames (task -> (frame, reps)) and chunking frame
    are given; the others are read with the same cfg. Returns claims_by_run's frame, the Markdown
    of seeds.md and the other csvs by file name (each run's cells, the pooled cells)."""
    tasks, extra = list(results), run_dirs[1:]
    per_run = {t: [results[t]] + [R.results_frame(cfg, d, t) for d in extra] for t in tasks}
    chunks = [chunking] + [R.chunking_frame(cfg, d) if chunking is not None else None for d in extra]
    pooled = {t: R.results_frame(cfg, run_dirs, t, warn_missing=False) for t in tasks}
    pooled_chunk = R.chunking_frame(cfg, run_dirs) if chunking is not None else None
    by_run = claims_by_run([check_claims({t: per_run[t][j] for t in tasks}, chunks[j])
                            for j in range(len(run_dirs))], check_claims(pooled, pooled_chunk))
    spread = R.seeds_frame([pd.concat([per_run[t][j][0] for t in tasks], ignore_index=True)
                            for j in range(len(run_dirs))])
    chunk_spread = R.chunking_seeds_frame(chunks) if chunking is not None else None
    text = seeds_markdown(by_run, pooled, spread, pooled_chunk, chunk_spread, run_dirs)
    csvs = {"results_seeds.csv": spread,
            "results_pooled_seeds.csv": pd.concat([f for f, _ in pooled.values()], ignore_index=True)}
    if chunking is not None:
        csvs.update({"chunking_seeds.csv": chunk_spread, "chunking_pooled_seeds.csv": pooled_chunk})
    return by_run, text, csvs


def _per_run(values: str, digits: int) -> str:
    return " / ".join("--" if v == "nan" else f"{float(v):.{digits}f}" for v in values.split())


def _pooled_cell(c, digits: int) -> str:
    """A pooled cell: its value, [95% bootstrap over seeds x sets], or why it has none."""
    if c["status"] != "ok" or not np.isfinite(c["pooled"]):
        return c["status"] if c["status"] in ("not run", "no ref") else "--"
    return f"{c['pooled']:.{digits}f}" + interval_text(c["ci_lo"], c["ci_hi"], digits)


def seeds_markdown(claims: pd.DataFrame, pooled: dict, spread: pd.DataFrame,
                   chunking: pd.DataFrame | None, chunk_spread: pd.DataFrame | None,
                   run_dirs: list[Path], stage: str = "05_tables") -> str:
    """Every claim's verdict per training seed and pooled; each task's cells pooled over seeds x
    matched sets with their intervals, and each run's own value; the chunking TSRs likewise."""
    runs = [f"run{j}" for j in range(len(run_dirs))]
    rows = [[str(c["id"]), c["claim"]] + [c[r] for r in runs]
            + [c["pooled_raw"], f"{c['reproduced_in']} of {len(runs)}"
               + ("" if c["evaluable_in"] == len(runs) else f" ({c['evaluable_in']} evaluable)")]
            for _, c in claims.iterrows()]
    lines = [f"**Every claim over {len(runs)} training seeds: the verdict in each run and pooled "
             "over seeds x matched sets (raw MDE, with intervals)**", ""]
    lines += markdown_rows(["#", "claim"] + runs + ["pooled", "reproduced in"], rows)
    for task, (frame, _) in pooled.items():
        ds = column_directives(task)
        sp = spread[spread["task"] == task]
        head = ["Model", "TSR (%)", "per run"] + [f"z{a} {ABBREV[d]}" for a in AXES for d in ds]
        rows = []
        for model in ROW_ORDER:
            f, g = frame[frame["model"] == model], sp[sp["model"] == model]

            def cell(metric, a, d, digits):
                c = f[(f["metric"] == metric) & (f["axis"] == a) & (f["directive"] == d)].iloc[0]
                r = g[(g["metric"] == metric) & (g["axis"] == a) & (g["directive"] == d)].iloc[0]
                return _pooled_cell(c, digits), _per_run(r["values"], digits)
            tsr, tsr_runs = cell("tsr", 0, "", 1)
            rows.append([paper.MODEL_LABELS[model], tsr, tsr_runs]
                        + [f"{v} (runs {r})" for a in AXES for d in ds for v, r in [cell("mde", a, d, 2)]])
        k = int(frame["n_sets"].max())
        lines += ["", f"**{task}: pooled over {k} clusters (seeds x matched sets) [95% bootstrap over "
                  "them], and each run's value pooled over its own sets (raw MDE)**", ""]
        lines += markdown_rows(head, rows)
    if chunking is not None and len(chunking):
        ws = list(paper.WEIGHTINGS)
        rows = []
        for model in PROPOSED:
            f, g = chunking[chunking["model"] == model], chunk_spread[chunk_spread["model"] == model]
            cells = []
            for w in ws:
                c, r = f[f["weighting"] == w].iloc[0], g[g["weighting"] == w].iloc[0]
                cells.append("not run" if c["status"] != "ok" else
                             f"{c['ours']:.0f}{interval_text(c['ci_lo'], c['ci_hi'], 0)} ({int(c['k'])}/"
                             f"{int(c['n'])}; runs {_per_run(r['values'], 0)})")
            rows.append([paper.MODEL_LABELS[model]] + cells)
        lines += ["", "**Action chunking (wiping): TSR (%) over every run's trials [Wilson 95%], "
                  "and per run**", ""]
        lines += markdown_rows(["Model"] + [paper.WEIGHTING_LABELS[w] for w in ws], rows)
    lines += ["", f"Generated by {stage}.py over {len(run_dirs)} run dirs: "
              + ", ".join(f"run{j} = {p}" for j, p in enumerate(run_dirs))
              + ". The runs share the demonstrations, datasets and rollout protocol and differ in "
              "the training seed. Pooled: every run's matched sets are clusters of their own, "
              "resampled together (CHOICES 'intervals'); the per-run verdicts show what that "
              "interval does not, how far the seeds disagree.", ""]
    return "\n".join(lines)
