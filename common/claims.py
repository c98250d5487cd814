"""The paper's claims, each as a check on the results tables: read ours or the paper's numbers
(common/paper.py) through the same `Lookup`, so a claim is judged on both with one function.

05_tables.py builds the results frames, calls check_claims, and writes claims.{md,json}. A claim
whose check needs a cell that is missing ('not run', '--') is 'not evaluable', never guessed.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from common import paper
from common.paper import (BASELINE_OF, DIRECTIVE_ABBREV as ABBREV, LATENT_AXES as AXES,
                          PROPOSED_MODELS as PROPOSED, TABLE_ROW_ORDER as ROW_ORDER,
                          table_directives as column_directives)
from common.tables import markdown_rows

PAPER_RESULTS = {"wiping": paper.PAPER_WIPING, "pick_and_place": paper.PAPER_PICK_AND_PLACE}
# Readings of the paper's words as numbers (Results, Limitation):
PP_HIGH_TSR = 90.0  # "all models achieved high task success rates" (Limitation)
PP_MDE_ABOVE = 1.00  # "the MDEs exceeded 1.00 for most directive-latent variable combinations"
ENTANGLED_MDE_MIN = 0.90  # CVAE-LSTM "MDEs exceeding 1.00 across all latent variables" (min 0.92)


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


def claims_markdown(claims: list[dict], run_dir: Path, stage: str = "05_tables") -> str:
    rows = []
    for c in claims:
        pap = "; ".join(fmt_number(k, v) for k, v in c["paper"].items())
        if not c["holds_in_paper"]:
            pap += " (the paper's own numbers do not satisfy this reading)"
        ours = "; ".join(fmt_number(k, v) for k, v in c["ours"].items())
        rows.append([str(c["id"]), c["claim"], pap, ours, c["verdict"]])
    lines = ["**Claims of the paper, checked against this run**", ""]
    lines += markdown_rows(["#", "claim", "paper", "ours", "verdict"], rows)
    counts = {v: sum(c["verdict"] == v for c in claims)
              for v in ("reproduced", "not reproduced", "not evaluable")}
    lines += ["", f"{counts['reproduced']} reproduced, {counts['not reproduced']} not reproduced, "
              f"{counts['not evaluable']} not evaluable (missing rollouts, or '--' cells).", "",
              f"Generated by {stage}.py from the tables it built in {run_dir}/tables.", ""]
    return "\n".join(lines)
