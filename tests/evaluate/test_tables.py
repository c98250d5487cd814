"""05_tables.py on a hand-made run dir: cells, '--' and bold, claims read from the tables, determinism.

Fixture features are linear in x_k = (z_k + 2) / 4 around the neutral setting, so each axis's
fitted line is known exactly: feature = base + s_k (x_k - 0.5) gives c = s_k, d = base - 0.5 s_k.
Reference trials lie exactly on: wiping temporal (-6, 12), physical (-1, -1); pick-and-place
temporal (-7, 16), spatial (-0.7, 3.5).
"""

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # repo root, for `common`

from common import paper  # noqa: E402
from common.evaluate import claims  # noqa: E402
from common.io import StageError, load_script  # noqa: E402

tables = load_script(ROOT / "05_tables.py", "tables_stage")

REF = {("wiping", "temporal"): (-6.0, 12.0), ("wiping", "physical"): (-1.0, -1.0),
       ("pick_and_place", "temporal"): (-7.0, 16.0), ("pick_and_place", "spatial"): (-0.7, 3.5)}
# per (task, model): slopes of each directive's feature along z1, z2, z3 (0 = no effect)
SLOPES = {
    ("wiping", "cvae_lstm"): {"temporal": (0, 0, 0), "physical": (0, 0, 0)},
    ("wiping", "cvae_lstm_proposed"): {"temporal": (0, -4.5, 0), "physical": (-1, 0, 0)},
    ("wiping", "act"): {"temporal": (0, 0, 0), "physical": (0, 0, 0)},
    ("wiping", "act_proposed"): {"temporal": (-6, 0, 0), "physical": (0, 0, 0)},
}
CHUNKING = {"cvae_lstm_proposed": {"none": 0, "inv": 5, "exp": 0, "invlog": 5},
            "act_proposed": {"none": 0, "inv": 0, "exp": 5, "invlog": 5}}


def grid_settings(model):
    axes = (1, 2) if model.endswith("proposed") else (1, 2, 3)
    settings = [(0, (0.0, 0.0, 0.0))]
    for a in axes:
        for z in (-2.0, -1.0, 1.0, 2.0):
            zs = [0.0, 0.0, 0.0]
            zs[a - 1] = z
            settings.append((a, tuple(zs)))
    return settings


N_SETS = 3  # matched sets in the fixture
# The sets differ: set k's wiping temporal features are shifted by SET_SHIFT_S[k] (set 0 not), so
# a pooled line has set 0's slope and its intercept + the mean shift, and pooled != set 0.
SET_SHIFT_S = (0.0, 0.3, 0.6)


def write_fixture(run_dir: Path) -> None:
    for task in paper.TASKS:
        ds = paper.DIRECTIVES[task]
        ref_rows = []
        for d in ds:
            a, b = REF[(task, d)]
            for level in (0.0, 0.5, 1.0):
                for trial in range(4):
                    ref_rows.append({"directive": d, "level": level, "trial": trial,
                                     "success": True, "feature": a * level + b})
        ref_rows.append({"directive": ds[0], "level": 0.0, "trial": 4, "success": False,
                         "feature": 1000.0})  # a failed reference trial must not count
        path = run_dir / "data" / task / "reference" / "features.csv"
        path.parent.mkdir(parents=True)
        pd.DataFrame(ref_rows).to_csv(path, index=False)
        for model in paper.MODELS:
            slopes = SLOPES.get((task, model), {d: (0, 0, 0) for d in ds})
            rows = []
            for k, (trial, (axis, z)) in [(k, t) for k in range(N_SETS)
                                          for t in enumerate(grid_settings(model))]:
                x = [(zk + 2) / 4 for zk in z]
                success = not (task == "wiping" and model == "act")
                feats = {}
                for d in ds:
                    a, b = REF[(task, d)]
                    base = a * 0.5 + b  # the reference at x = 0.5
                    feats[d] = base + sum(s * (xk - 0.5) for s, xk in zip(slopes[d], x))
                    feats[d] += SET_SHIFT_S[k] if (task, d) == ("wiping", "temporal") else 0.0
                if not success:
                    feats = {d: math.nan for d in ds}
                if task == "wiping" and model == "act_proposed" and z == (0.0, 2.0, 0.0):
                    success, feats = False, {d: 999.0 for d in ds}  # failed, finite: ignored
                rows.append(row(task, model, "grid", trial, axis, z, "invlog", success, feats, k))
            for i in range(4):  # independent starts at neutral z: 3 of 4 succeed
                rows.append(row(task, model, "starts", i, 0, (0.0, 0.0, 0.0), "invlog", i < 3,
                                {d: math.nan for d in ds}))
            if task == "wiping" and model in CHUNKING:
                for w, k in CHUNKING[model].items():
                    for trial in range(5):
                        rows.append(row(task, model, "chunking", trial, 0, (0.0, 0.0, 0.0), w,
                                        trial < k, {d: math.nan for d in ds}))
            path = run_dir / "rollouts" / task / model / "rollouts.csv"
            path.parent.mkdir(parents=True)
            pd.DataFrame(rows).to_csv(path, index=False)


def row(task, model, kind, trial, axis, z, weighting, success, feats, init_set=0):
    r = {"task": task, "model": model, "kind": kind, "trial": trial, "axis": axis,
         "init_set": init_set, "zero_offset": False, "object_dx_mm": 5.0, "object_dy_mm": 0.0,
         "z1": z[0], "z2": z[1], "z3": z[2], "z_schedule": "" if kind == "grid" else "0->2@5s",
         "weighting": weighting, "seed": 1000 + trial, "success": success,
         "failure_reason": "" if success else "stopped", "duration_s": 10.0}
    r.update({f"feature_{d}": v for d, v in feats.items()})
    r["trace"] = f"traces/{kind}_{init_set}_{trial:03d}.npz"
    return r


def run(run_dir: Path, **kw) -> Path:
    kw.setdefault("no_figures", True)  # test_other_tables draws them once
    tables.main(tables.Config(run_dir=run_dir, **kw))
    return run_dir / "tables"


RESULT_ROWS = {"set 0": 0, "sets": 1, "oriented": 2, "paper": 3, "Δ": 4}


def md_row(text: str, label: str, kind: str = "set 0") -> list[str]:
    """Cells of a results table's row of model `label` (set 0, sets, oriented, paper, Δ), or of
    another table's row `label` | ours (kind 'ours') and the rows after it ('paper', 'Δ')."""
    lines = text.splitlines()
    if kind in RESULT_ROWS:
        i = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {label} | set 0 |"))
        i += RESULT_ROWS[kind]
    else:
        i = next(i for i, ln in enumerate(lines) if ln.startswith(f"| {label} | ours |"))
        i += {"ours": 0, "reached switch": 1, "chunk paper": 2, "chunk Δ": 3}[kind]
    return [c.strip() for c in lines[i].strip("|").split("|")]


def claim(out: Path, i: int) -> dict:
    return json.loads((out / "claims.json").read_text())[i - 1]


@pytest.fixture()
def run_dir(tmp_path):
    d = tmp_path / "run"
    write_fixture(d)
    return d


MDE_Z2 = math.sqrt(0.25**2 + 0.0625**2)  # CVAE-LSTM (Proposed) z2 temporal: c = -4.5, d = 11.25
SHIFT = float(np.mean(SET_SHIFT_S))
MDE_Z2_POOLED = math.sqrt(0.25**2 + ((0.75 - SHIFT) / 12) ** 2)  # d = 11.25 + the mean shift


def test_wiping_cells(run_dir):
    out = run(run_dir)
    md = (out / "wiping_results.md").read_text()
    # columns: model, row, TSR, z1 temp, z1 phys, z2 temp, z2 phys, z3 temp, z3 phys
    prop = md_row(md, "CVAE-LSTM (Proposed)")
    assert prop[2] == "100.0% [9/9]"
    # z2 temp: c = -4.5, d = 9 + 2.25 = 11.25 vs (-6, 12): sqrt(0.25^2 + 0.0625^2) = 0.2577 (bold)
    assert prop[5] == "**0.26**"
    # z1 phys: c = -1, d = -1.5 + 0.5 = -1 = the reference: 0.00 (bold)
    assert prop[4] == "**0.00**"
    # z1 temp: no effect, c = 0, d = 9: sqrt(1 + 0.25^2) = 1.0308
    assert prop[3] == "1.03"
    assert prop[7] == prop[8] == "--"  # proposed: no axis-3 grid, only the neutral point
    # the sets differ in their temporal shift: the pooled line has the mean shift, so its MDE is
    # not set 0's; 5 points per set on the axis
    sets = md_row(md, "CVAE-LSTM (Proposed)", "sets")
    assert sets[1] == f"{N_SETS} sets" and sets[2] == f"100.0% [{9 * N_SETS}/{9 * N_SETS}] [100, 100]"
    assert sets[5].startswith(f"**{MDE_Z2_POOLED:.2f}** [") and sets[5].endswith(f"({5 * N_SETS})")
    assert f"{MDE_Z2_POOLED:.2f}" != f"{MDE_Z2:.2f}"
    assert sets[4].startswith("**0.00** [0.00, 0.00]")  # physical: the sets do not differ there
    assert md_row(md, "CVAE-LSTM (Proposed)", "oriented")[3:7] == ["="] * 4  # no latents.json
    assert md_row(md, "CVAE-LSTM (Proposed)", "paper")[5] == "**0.22**"
    assert md_row(md, "CVAE-LSTM (Proposed)", "Δ")[5] == f"{MDE_Z2_POOLED - 0.22:+.2f}"
    base = md_row(md, "CVAE-LSTM")
    # phys with no effect: c = 0, d = -1.5 vs (-1, -1): sqrt(1 + 0.5^2) = 1.118
    assert base[2] == "100.0% [13/13]" and base[4] == "1.12" and base[8] == "1.12"
    act = md_row(md, "ACT")
    assert act[2] == "0.0% [0/13]" and act[3:] == ["--"] * 6
    actp = md_row(md, "ACT (Proposed)")
    # 8/9; z1 temp exactly the reference -> 0.00; the failed z2 = +2 rollout's feature (999) is
    # left out, so z2 temp is still c = 0, d = 9 -> 1.03
    assert actp[2] == "88.9% [8/9]" and actp[3] == "**0.00**" and actp[5] == "1.03"
    assert md_row(md, "ACT (Proposed)", "Δ")[2] == f"{800 / 9 - 800 / 9:+.1f} pp"
    csv = pd.read_csv(out / "wiping_results.csv")
    cell = csv[(csv.model == "cvae_lstm_proposed") & (csv.metric == "mde") & (csv.axis == 2)
               & (csv.directive == "temporal")].iloc[0]
    per_set = [math.sqrt(0.25**2 + ((0.75 - e) / 12) ** 2) for e in SET_SHIFT_S]
    assert cell.set0 == pytest.approx(MDE_Z2) and per_set[0] == pytest.approx(MDE_Z2)
    assert cell.pooled == cell.ours == pytest.approx(MDE_Z2_POOLED)
    assert min(per_set) <= cell.ci_lo < cell.pooled < cell.ci_hi <= max(per_set)
    assert cell.n_points == 5 * N_SETS and cell.n_points_set0 == 5 and cell.defined_pct == 100
    assert [float(v) for v in cell.per_set.split()] == pytest.approx(per_set, rel=1e-5)
    assert cell.paper == 0.22
    tex = (out / "wiping_results.tex").read_text()
    assert "\\textbf{0.26}" in tex and "88.9\\% [8/9]" in tex


def test_bootstrap_interval_over_sets_and_an_inconclusive_verdict(run_dir):
    """Sets 1.. lose the z2 effect: set 0's MDE stays 0.26, each other set's is 1.03, the pooled
    line has the mean slope; the bootstrap over sets spans both, so 'below 0.50' is inconclusive."""
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    sel = (df.kind == "grid") & (df.init_set > 0) & (df.z1 == 0) & (df.z3 == 0)
    df.loc[sel, "feature_temporal"] = -6 * 0.5 + 12  # the reference at x = 0.5: no effect
    df.to_csv(path, index=False)
    out = run(run_dir)
    csv = pd.read_csv(out / "wiping_results.csv")
    cell = csv[(csv.model == "cvae_lstm_proposed") & (csv.metric == "mde") & (csv.axis == 2)
               & (csv.directive == "temporal")].iloc[0]
    per_set = [float(v) for v in cell.per_set.split()]
    assert per_set == pytest.approx([MDE_Z2] + [math.sqrt(1 + 0.25**2)] * (N_SETS - 1), rel=1e-5)
    c = -4.5 / N_SETS  # balanced sets: the pooled slope is the mean of the sets' slopes
    d = 9 - 0.5 * c
    assert cell.pooled == pytest.approx(math.sqrt(((-6 - c) / -6) ** 2 + ((12 - d) / 12) ** 2))
    # P(a resample has only set 0) = 1/27 > 2.5%, P(no set 0) = 8/27: the interval's ends
    assert cell.ci_lo == pytest.approx(MDE_Z2) and cell.ci_hi == pytest.approx(per_set[1], rel=1e-5)
    c2 = claim(out, 2)
    assert c2["verdict_raw"] == "inconclusive" and c2["verdict_set0"] == "reproduced"
    assert f"[{MDE_Z2:.2f}, {per_set[1]:.2f}]" in c2["ours_raw"]["MDE z2-temp"]


def test_other_tables(run_dir):
    out = run(run_dir, no_figures=False)
    pp = (out / "pick_and_place_results.md").read_text()
    # temporal, no effect: c = 0, d = 12.5 vs (-7, 16): sqrt(1 + (3.5/16)^2) = 1.0237
    assert md_row(pp, "ACT")[3] == "1.02"
    assert md_row(pp, "ACT (Proposed)")[2] == "100.0% [9/9]"
    ch = (out / "chunking.md").read_text()
    # Wilson 95%: 0/5 -> [0, 43.4], 5/5 -> [56.6, 100]
    assert md_row(ch, "CVAE-LSTM (Proposed)", "ours")[2:] == [
        "0.0% [0/5] [0, 43]", "**100.0% [5/5]** [57, 100]", "0.0% [0/5] [0, 43]",
        "**100.0% [5/5]** [57, 100]"]
    starts = pd.read_csv(out / "starts.csv")
    assert list(starts.columns[:8]) == ["task", "model", "kind", "n", "successes", "tsr", "ci_lo", "ci_hi"]
    s = starts[(starts.task == "wiping") & (starts.model == "act") & (starts.kind == "starts")].iloc[0]
    assert (s.n, s.successes, s.tsr) == (4, 3, 75.0)
    assert (s.ci_lo, s.ci_hi) == pytest.approx((30.06, 95.44), abs=0.01)  # Wilson 3/4
    g = starts[(starts.task == "wiping") & (starts.model == "act") & (starts.kind == "grid_neutral")].iloc[0]
    assert (g.n, g.successes) == (N_SETS, 0)
    ref = pd.read_csv(out / "reference_lines_wiping.csv").set_index("directive")
    assert ref.loc["temporal", "slope"] == pytest.approx(-6.0)  # failed 1000.0 trial ignored
    assert ref.loc["temporal", "intercept"] == pytest.approx(12.0)
    assert ref.loc["temporal", "paper_slope"] == -6.379
    assert ref.loc["physical", "n_trials"] == 12
    assert (out / "response_wiping_cvae_lstm_proposed.png").stat().st_size > 10_000


def test_claims_follow_the_tables(run_dir):
    out = run(run_dir)
    claims_ = json.loads((out / "claims.json").read_text())
    for variant in ("raw", "oriented"):
        assert [c[f"verdict_{variant}"] for c in claims_] == ["reproduced"] * len(claims_)
    # the chunking claims (6, 7) have no set 0: their trials are independent starts, not sets
    assert [c["verdict_set0"] for c in claims_] == ["reproduced"] * 5 + ["—"] * 2 + ["reproduced"] * 4
    assert "2 — (chunking trials: no matched set 0)" in (out / "claims.md").read_text()
    assert all(c["holds_in_paper"] for c in claims_)  # each claim's reading fits the paper's numbers
    assert claim(out, 2)["ours_raw"]["MDE z2-temp"].startswith(f"MDE z2-temp {MDE_Z2_POOLED:.2f} [")
    # 20 of 20 cells above 1.00: margin 20 - 0; the paper's 12 of 20: 12 - 8
    assert claim(out, 9)["ours_raw"]["cells > 1.00 minus the others"].endswith(" 20 [20, 20]")
    assert claim(out, 9)["paper"] == {"cells > 1.00 minus the others": 4.0, "evaluable cells": 20.0,
                                      "cells": 20.0}
    # one invlog chunking failure for ACT (Proposed) flips claim 7: Wilson of 4/5 excludes 100%
    path = run_dir / "rollouts" / "wiping" / "act_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    df.loc[df.index[(df.kind == "chunking") & (df.weighting == "invlog")][0], "success"] = False
    df.to_csv(path, index=False)
    out = run(run_dir)
    assert claim(out, 7)["verdict"] == "not reproduced"
    assert claim(out, 7)["ours_raw"]["TSR ACT (Proposed) [invlog]"].endswith("80.0% [37.6, 96.4]")
    # a steeper z2 temporal line for the proposed CVAE-LSTM in every set: claim 2 flips
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    df.loc[(df.kind == "grid") & (df.z2 == 2.0), "feature_temporal"] = 20.0
    df.to_csv(path, index=False)
    out = run(run_dir)
    assert claim(out, 2)["verdict"] == "not reproduced"
    assert "not reproduced" in (out / "claims.md").read_text()


def test_missing_model_and_determinism(run_dir):
    (run_dir / "rollouts" / "pick_and_place" / "act" / "rollouts.csv").unlink()
    out = run(run_dir)
    first = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    assert md_row((out / "pick_and_place_results.md").read_text(), "ACT")[2:] == ["not run"] * 7
    assert claim(out, 8)["verdict"] == "not evaluable"
    assert json.loads((out / "manifest.json").read_text())["warnings"]
    out = run(run_dir)
    assert {p.name: p.read_bytes() for p in sorted(out.iterdir())} == first


def seed_run(run_dir, tmp_path, name="run_seed1"):
    """Another training seed's run dir: the same data and rollouts (edited by the test)."""
    other = tmp_path / name
    shutil.copytree(run_dir / "data", other / "data")
    shutil.copytree(run_dir / "rollouts", other / "rollouts")
    return other


def test_seeds_aggregate(run_dir, tmp_path):
    other = seed_run(run_dir, tmp_path)
    path = other / "rollouts" / "wiping" / "act_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    df.loc[df.kind == "grid", "success"] = True  # 9/9 in the second seed; its z2=+2 feature is 999
    df.to_csv(path, index=False)
    out = run(run_dir, extra_run_dirs=(other,))
    seeds = pd.read_csv(out / "results_seeds.csv")
    assert set(seeds["task"]) == set(paper.TASKS)  # both tasks, every model
    tsr = seeds[(seeds.task == "wiping") & (seeds.model == "act_proposed") & (seeds.metric == "tsr")].iloc[0]
    assert tsr["mean"] == pytest.approx((800 / 9 + 100) / 2)  # each run pooled over its sets
    assert tsr["std"] == pytest.approx(np.std([800 / 9, 100], ddof=1))
    assert tsr["n"] == 2
    assert tsr["values"].split() == [f"{800 / 9:.6g}", "100"]
    # Pooled over seeds x sets: 2 runs x 3 sets = 6 clusters; 24/27 + 27/27 rollouts.
    pooled = pd.read_csv(out / "results_pooled_seeds.csv")
    assert (pooled["n_sets"] == 2 * N_SETS).all()
    p_tsr = pooled[(pooled.task == "wiping") & (pooled.model == "act_proposed") & (pooled.metric == "tsr")].iloc[0]
    assert (p_tsr["k"], p_tsr["n"]) == (51, 54) and p_tsr["pooled"] == pytest.approx(100 * 51 / 54)
    assert p_tsr["ci_lo"] < 100 * 51 / 54 < p_tsr["ci_hi"] <= 100  # the sets differ: a real interval
    assert p_tsr["set0"] == pytest.approx(800 / 9)  # run 0's set 0
    # The same points in both runs: the pooled line equals one run's.
    z2 = pooled[(pooled.task == "wiping") & (pooled.model == "cvae_lstm_proposed") & (pooled.axis == 2)
                & (pooled.directive == "temporal")].iloc[0]
    assert z2["pooled"] == pytest.approx(MDE_Z2_POOLED) and z2["n_points"] == 2 * 5 * N_SETS
    md = (out / "seeds.md").read_text()
    assert f"{100 * 51 / 54:.1f} [{p_tsr['ci_lo']:.1f}, {p_tsr['ci_hi']:.1f}]" in md
    assert f"{800 / 9:.1f} / 100.0" in md
    # The chunking rollouts are the same in both runs: every cell has two equal values, and the
    # pooled trials are both runs' (twice as many, the same rate).
    chunk = pd.read_csv(out / "chunking_seeds.csv")
    assert len(chunk) == 2 * 4 and (chunk["n"] == 2).all() and (chunk["std"] == 0).all()
    main = pd.read_csv(out / "chunking.csv")
    pooled_chunk = pd.read_csv(out / "chunking_pooled_seeds.csv")
    for _, r in chunk.iterrows():
        m = main[(main.model == r.model) & (main.weighting == r.weighting)].iloc[0]
        pc = pooled_chunk[(pooled_chunk.model == r.model) & (pooled_chunk.weighting == r.weighting)].iloc[0]
        assert r["mean"] == pytest.approx(m["ours"]) and pc["ours"] == pytest.approx(m["ours"])
        assert pc["n"] == 2 * m["n"]
    # Per-run claims: every claim of both tasks; run0 has the main claims check's raw verdicts.
    claims_ = pd.read_csv(out / "seeds.csv")
    main_claims = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    assert list(claims_["id"]) == list(main_claims)
    for _, c in claims_.iterrows():
        assert c["run0"] == main_claims[c["id"]]["verdict_raw"]
        assert c["reproduced_in"] == (c["run0"] == "reproduced") + (c["run1"] == "reproduced")
    # Claim 4 (ACT (Proposed) above ACT, which fails everywhere) is read from the pooled cells.
    c4 = claims_[claims_.id == 4].iloc[0]
    assert c4["pooled_raw"] == "reproduced" and f"{100 * 51 / 54:.1f}%" in c4["pooled_values"]
    assert "Every claim over 2 training seeds" in md
    # A later run without the seeds removes their tables: none is left looking like its own.
    with_seeds = set(json.loads((out / "manifest.json").read_text())["files"])
    out = run(run_dir)
    manifest = json.loads((out / "manifest.json").read_text())
    assert not [n for n in tables.SEEDS_FILES if (out / n).exists()]
    assert set(tables.SEEDS_FILES) == with_seeds - set(manifest["files"])
    assert manifest["config"]["extra_run_dirs"] == []


def test_pooled_oriented_mde_mirrors_each_run_by_its_own_latents(run_dir, tmp_path):
    """Seed 1 learnt z1 the other way round (its rollouts from a mirrored z1, its Spearman
    negative); seed 0 the paper's way. Raw, pooled: the two runs' lines disagree. Oriented:
    each run's sets are mirrored by its own latents, and the pooled line is the reference."""
    other = seed_run(run_dir, tmp_path)
    for d, rho in ((run_dir, 0.9), (other, -0.9)):
        lat = d / "checkpoints" / "wiping" / "cvae_lstm_proposed" / "latents.json"
        lat.parent.mkdir(parents=True)
        lat.write_text(latents({1: {"physical": rho, "temporal": 0.5}}))
    for d, sign in ((run_dir, -1.0), (other, 1.0)):  # physical along z1: exactly the reference
        path = d / "rollouts" / "wiping" / "cvae_lstm_proposed" / "rollouts.csv"
        df = pd.read_csv(path)
        df["z1"] = sign * df["z1"]  # seed 1's features come from the mirrored command
        on = (df.kind == "grid") & (df.z2 == 0)
        x = (-df.loc[on, "z1"] * sign + 2) / 4
        df.loc[on, "feature_physical"] = -1.0 * x - 1.0
        df.to_csv(path, index=False)
    out = run(run_dir, extra_run_dirs=(other,))
    pooled = pd.read_csv(out / "results_pooled_seeds.csv")
    c = pooled[(pooled.task == "wiping") & (pooled.model == "cvae_lstm_proposed") & (pooled.metric == "mde")
               & (pooled.axis == 1) & (pooled.directive == "physical")].iloc[0]
    assert c["orientation"] == 0  # the runs disagree: no single orientation
    assert c["oriented_pooled"] == pytest.approx(0.0, abs=1e-9)
    assert c["pooled"] > 0.5  # raw: half the points rise, half fall
    one = pd.read_csv(out / "wiping_results.csv")  # run 0 alone, already the paper's way
    c0 = one[(one.model == "cvae_lstm_proposed") & (one.metric == "mde") & (one.axis == 1)
             & (one.directive == "physical")].iloc[0]
    assert c0["orientation"] == 1 and c0["pooled"] == pytest.approx(0.0, abs=1e-9)


def test_missing_run_dir(tmp_path):
    with pytest.raises(StageError, match="does not exist"):
        run(tmp_path / "nowhere")


def test_verdict_rule_on_hand_built_conditions():
    Q, Cond = claims.Q, claims.Cond
    assert claims.judge(Cond(Q(0.3, 0.2, 0.45), "<", 0.5))[0] == "reproduced"
    assert claims.judge(Cond(Q(0.3, 0.2, 0.6), "<", 0.5)) == ("inconclusive", True)
    assert claims.judge(Cond(Q(0.7, 0.55, 0.9), "<", 0.5))[0] == "not reproduced"
    assert claims.judge(Cond(Q(0.0, 0.0, 43.4), "==", 0.0))[0] == "reproduced"
    assert claims.judge(Cond(Q(10.0, 1.8, 40.4), "==", 0.0))[0] == "not reproduced"
    assert claims.judge(Cond(None, "<", 0.5))[0] == "not evaluable"
    # paired replicates: a difference whose every replicate is negative, though the two
    # quantities' own intervals overlap
    a = Q(1.0, 0.5, 1.5, np.linspace(0.5, 1.5, 101))
    b = Q(1.2, 0.7, 1.7, np.linspace(0.7, 1.7, 101))
    assert claims.judge(Cond(a, "<", b))[0] == "reproduced"
    assert claims.judge(Cond(a, "<", Q(1.2, 0.7, 1.7)))[0] == "inconclusive"  # unpaired: ends
    # an all-conditions claim: one failure decides, an unknown cell leaves it not evaluable
    assert claims.combine(["reproduced", "not evaluable", "not reproduced"]) == "not reproduced"
    assert claims.combine(["reproduced", "not evaluable"]) == "not evaluable"
    assert claims.combine(["reproduced", "inconclusive"]) == "inconclusive"


def latents(spearman: dict) -> str:
    """A latents.json with the given Spearman per (dim, directive)."""
    return json.dumps({"per_dim": {f"z{k}": {"kl": 0.5, "sigma": 0.5, "mu_std": 1.0,
                                             "spearman": spearman.get(k, {"physical": 0.1,
                                                                          "temporal": 0.1})}
                                   for k in (1, 2, 3)}})


def test_oriented_mde_follows_the_validation_spearman_for_every_model(run_dir):
    """The same motions commanded from a mirrored z1: raw MDE as the paper's formula reads it;
    where mu_1 falls with the label on the validation windows, the oriented variant mirrors x."""
    for model in ("cvae_lstm_proposed", "cvae_lstm"):
        path = run_dir / "rollouts" / "wiping" / model / "rollouts.csv"
        df = pd.read_csv(path)
        df["z1"] = -df["z1"]
        df.to_csv(path, index=False)
        lat = run_dir / "checkpoints" / "wiping" / model / "latents.json"
        lat.parent.mkdir(parents=True)
        lat.write_text(latents({1: {"physical": -0.9, "temporal": 0.05}}))
    out = run(run_dir)
    csv = pd.read_csv(out / "wiping_results.csv")
    cell = csv[(csv.model == "cvae_lstm_proposed") & (csv.metric == "mde") & (csv.axis == 1)
               & (csv.directive == "physical")].iloc[0]
    # raw: c = +1, d = -2 against (-1, -1): sqrt(2^2 + 1^2); oriented: exactly the reference
    assert cell.orientation == -1 and cell.pooled == pytest.approx(math.sqrt(5))
    assert cell.oriented_pooled == pytest.approx(0.0, abs=1e-9)
    md = (out / "wiping_results.md").read_text()
    assert md_row(md, "CVAE-LSTM (Proposed)", "sets")[4] == f"2.24 [2.24, 2.24] ({5 * N_SETS})"
    assert md_row(md, "CVAE-LSTM (Proposed)", "oriented")[4] == "**0.00** [0.00, 0.00]"
    # temporal: |rho| = 0.05 is below the orientation threshold: left raw, undetermined
    assert md_row(md, "CVAE-LSTM (Proposed)", "oriented")[3] == "undetermined"
    base = csv[(csv.model == "cvae_lstm") & (csv.metric == "mde") & (csv.axis == 1)
               & (csv.directive == "physical")].iloc[0]
    assert base.orientation == -1  # the same rule for a baseline
    act = csv[(csv.model == "act") & (csv.metric == "mde")]
    assert (act.orientation == 1).all()  # no latents.json: raw (warned)
    c1 = claim(out, 1)
    assert (c1["verdict_raw"], c1["verdict_oriented"]) == ("not reproduced", "reproduced")


def test_a_collapsed_latent_is_left_raw_as_undetermined(run_dir):
    """A latent whose KL is ~0 (collapsed) has a Spearman, but its sign is noise: the oriented
    variant keeps the raw axis and says 'undetermined'; an open latent with that sign mirrors."""
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm" / "rollouts.csv"
    df = pd.read_csv(path)
    df["z1"] = -df["z1"]
    df.loc[df.z1 != 0, "feature_physical"] = -1.5 + 0.25 * df.loc[df.z1 != 0, "z1"]  # a z1 slope
    df.to_csv(path, index=False)
    lat = run_dir / "checkpoints" / "wiping" / "cvae_lstm" / "latents.json"
    lat.parent.mkdir(parents=True)
    spearman = {k: {"physical": -0.9, "temporal": 0.5} for k in (1, 2, 3)}
    summary = json.loads(latents(spearman))
    summary["per_dim"]["z1"]["kl"] = 1e-5  # collapsed
    lat.write_text(json.dumps(summary))
    csv = pd.read_csv(run(run_dir) / "wiping_results.csv")
    mde = csv[(csv.model == "cvae_lstm") & (csv.metric == "mde")].set_index(["axis", "directive"])
    z1 = mde.loc[(1, "physical")]
    assert z1.orientation == 0 and z1.oriented_pooled == z1.pooled  # left raw
    assert mde.loc[(2, "physical")].orientation == -1  # KL 0.5, rho -0.9: mirrored
    md = (run_dir / "tables" / "wiping_results.md").read_text()
    assert md_row(md, "CVAE-LSTM", "oriented")[4] == "undetermined"


def test_a_claim_over_many_cells_with_most_undefined_is_not_evaluable(run_dir):
    """Claim 9 reads all 20 pick-and-place MDE cells: with most of them undefined (their
    rollouts failed) it is not evaluable, whatever the evaluable ones say."""
    for model in ("cvae_lstm", "act", "cvae_lstm_proposed"):
        path = run_dir / "rollouts" / "pick_and_place" / model / "rollouts.csv"
        df = pd.read_csv(path)
        df.loc[(df.kind == "grid") & ((df.z1 != 0) | (df.z2 != 0) | (df.z3 != 0)), "success"] = False
        df.to_csv(path, index=False)
    c9 = claim(run(run_dir), 9)
    assert c9["verdict_raw"] == c9["verdict_oriented"] == c9["verdict_set0"] == "not evaluable"
    assert c9["ours_raw"]["evaluable cells"] == "evaluable cells 4"
    assert c9["ours_raw"]["cells"] == "cells 20"


def test_paper_table_uses_matched_set_0_and_the_sets_row_all_sets(run_dir):
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm" / "rollouts.csv"
    df = pd.read_csv(path)
    df.loc[df.init_set > 0, "success"] = False  # the other matched sets fail everywhere
    df.to_csv(path, index=False)
    out = run(run_dir)
    md = (out / "wiping_results.md").read_text()
    assert md_row(md, "CVAE-LSTM")[2] == "100.0% [13/13]"
    # per-set TSR 100, 0, 0: a resample without set 0 (8/27) gives 0, one of set 0 only (1/27) 100
    assert md_row(md, "CVAE-LSTM", "sets")[2] == f"33.3% [13/{13 * N_SETS}] [0, 100]"


def test_switch_table_measures_the_switch_against_its_control(run_dir):
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    chunk = df["kind"] == "chunking"
    extra = {"exp_m": paper.EXP_WEIGHT_M, "grasp_t_s": 2.5, "switch_t_s": 7.5,
             "switch_jump_rad": 0.01, "pre_switch_jump_rad": 0.005, "z1_after": 0.0,
             "z2_after": 1.0, "z3_after": 0.0, "pre_half_period_s": 2.0, "post_half_period_s": 1.75,
             "pre_tau4_min": -1.2, "post_tau4_min": -1.2, "cmd_osc_rad": 0.002,
             "cmd_osc_pre_rad": 0.001, "cmd_osc_post_rad": 0.003}
    for k, v in extra.items():
        df[k] = np.where(chunk, v, np.nan)
    df.loc[chunk, "z2"] = -1.0  # slow -> fast: x 0.25 -> 0.75
    control = df[chunk].copy()
    control["kind"], control["post_half_period_s"] = "chunking_control", 2.0  # z held: no change
    control.loc[control.trial == 4, "switch_t_s"] = np.nan  # one control never grasped
    control.loc[control.trial == 4, "success"] = False
    pd.concat([df, control]).to_csv(path, index=False)
    sw = pd.read_csv(run(run_dir) / "chunking_switch.csv")
    row = sw[(sw.model == "cvae_lstm_proposed") & (sw.weighting == "inv") & ~sw.control].iloc[0]
    # reference temporal line a = -6 s per unit x over three cycles: -3 s for dx = 0.5, i.e.
    # -0.5 s per half-cycle; observed -0.25 s -> followed half way
    assert row.follow_temporal == pytest.approx(0.5) and row.follow_temporal_n == 5
    assert np.isnan(row.follow_physical)  # z1 did not change: nothing to follow
    assert row.reached_switch == 5 and row.switch_jump_rad == pytest.approx(0.01)
    assert row.cmd_osc_pre_rad == pytest.approx(0.001) and row.cmd_osc_post_rad == pytest.approx(0.003)
    ctl = sw[(sw.model == "cvae_lstm_proposed") & (sw.weighting == "inv") & sw.control].iloc[0]
    assert ctl.follow_temporal == pytest.approx(0.0) and ctl.follow_temporal_n == 5
    assert (ctl.k, ctl.reached_switch, ctl.failed_before_switch, ctl.failed_after_switch) == (4, 4, 1, 0)
    assert sw[sw.model == "act_proposed"].status.eq("not run").all()  # no switch columns there


def test_nothing_to_tabulate_is_refused_in_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(StageError, match="nothing to tabulate"):
        tables.main(tables.Config(run_dir=tmp_path / "empty"))
    assert not (tmp_path / "empty" / "tables").exists()


def test_followed_is_the_paired_difference_from_the_control(run_dir):
    """Switched slow -> fast trials and their controls: the switched row's own mean says 'moved
    the wrong way' (one trial drifts, and its control has no value), while paired by trial every
    switched trial sped up against its control. The paired difference reads the pairs only."""
    path = run_dir / "rollouts" / "wiping" / "cvae_lstm_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    df = df[df.kind != "chunking"]
    sw = pd.DataFrame([row("wiping", "cvae_lstm_proposed", "chunking", k, 0, (0.0, -1.0, 0.0), "inv",
                           True, {"temporal": math.nan, "physical": math.nan}) for k in range(5)])
    sw = sw.assign(exp_m=paper.EXP_WEIGHT_M, grasp_t_s=2.5, switch_t_s=7.5, z1_after=0.0,
                   z2_after=1.0, z3_after=0.0, pre_half_period_s=2.0,
                   post_half_period_s=[1.75, 1.75, 3.0, np.nan, np.nan],
                   pre_tau4_min=-1.2, post_tau4_min=-1.2)
    ctl = sw.assign(kind="chunking_control", z2_after=-1.0,  # z held: what was commanded
                    post_half_period_s=[2.0, 2.0, np.nan, 2.0, 2.0])
    pd.concat([df, sw, ctl]).to_csv(path, index=False)
    out = run(run_dir)
    frame = pd.read_csv(out / "chunking_switch.csv")
    r = frame[(frame.model == "cvae_lstm_proposed") & (frame.weighting == "inv") & ~frame.control].iloc[0]
    c = frame[(frame.model == "cvae_lstm_proposed") & (frame.weighting == "inv") & frame.control].iloc[0]
    # -0.5 s per half-cycle predicted: ratios 0.5, 0.5, -2 (switched), 0 (controls)
    assert r.follow_temporal == pytest.approx(-1 / 3) and c.follow_temporal == 0.0
    assert r.follow_temporal - c.follow_temporal < 0  # unpaired: the wrong sign
    assert (r.follow_temporal_paired, r.follow_temporal_paired_n) == (pytest.approx(0.5), 2)
    assert (r.follow_temporal_paired_lo, r.follow_temporal_paired_hi) == pytest.approx((0.5, 0.5))
    assert r.follow_temporal_paired_per_trial == "0:0.5 1:0.5"
    assert "0.50 [0.50, 0.50] (2)" in (out / "chunking_switch.md").read_text()


def test_chunking_table_adds_the_tsr_of_the_trials_that_reached_the_switch(run_dir):
    path = run_dir / "rollouts" / "wiping" / "act_proposed" / "rollouts.csv"
    df = pd.read_csv(path)
    chunk = df.kind == "chunking"
    df["switch_t_s"] = np.where(chunk & df.success, 7.5, np.nan)  # every failure before the switch
    df.loc[chunk & (df.weighting == "inv") & (df.trial == 0), "switch_t_s"] = 7.5  # one after it
    df.to_csv(path, index=False)
    out = run(run_dir)
    ch = pd.read_csv(out / "chunking.csv").set_index(["model", "weighting"])
    inv, exp = ch.loc[("act_proposed", "inv")], ch.loc[("act_proposed", "exp")]
    assert (inv.k, inv.n, inv.k_reached, inv.n_reached) == (0, 5, 0, 1)
    assert (exp.k_reached, exp.n_reached, exp.tsr_reached) == (5, 5, 100.0)
    none = ch.loc[("act_proposed", "none")]
    assert none.n_reached == 0 and np.isnan(none.tsr_reached)  # none reached the switch
    assert np.isnan(ch.loc[("cvae_lstm_proposed", "inv")].tsr_reached)  # no switch times recorded
    md = (out / "chunking.md").read_text()
    lines = md.splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.startswith("| ACT (Proposed) | ours |"))
    assert lines[i + 1].split("|")[2:7] == [" reached switch ", " -- ", " 0.0% [0/1] [0, 79] ",
                                            " 100.0% [5/5] [57, 100] ", " 100.0% [5/5] [57, 100] "]


def write_tuned(run_dir: Path, model="act_proposed", beta=0.3, gamma=2.5) -> Path:
    """A tuned run dir (scripts/tuned.py's layout) holding one tuned wiping model: every grid
    rollout succeeds, and its temporal feature no longer follows z1 (the reference at x = 0.5)."""
    from common.evaluate import results as R
    tdir = run_dir / R.TUNED_DIR  # no data/: its references are the main run's
    src = pd.read_csv(run_dir / "rollouts" / "wiping" / model / "rollouts.csv")
    grid = src.kind == "grid"
    src.loc[grid, "success"] = True
    a, b = REF[("wiping", "temporal")]
    src.loc[grid, "feature_temporal"] = a * 0.5 + b
    src.loc[grid, "feature_physical"] = src.loc[grid, "feature_physical"].fillna(-1.5).clip(upper=0)
    out = tdir / "rollouts" / "wiping" / model / "rollouts.csv"
    out.parent.mkdir(parents=True)
    src.to_csv(out, index=False)
    rec = {"beta": beta, "gamma": gamma, "task": "wiping", "model": model}
    rec["label"] = R.tuned_label(model, rec)
    ck = tdir / "checkpoints" / "wiping" / model / R.TUNED_RECORD
    ck.parent.mkdir(parents=True)
    ck.write_text(json.dumps(rec))
    return tdir


def test_a_tuned_row_is_labelled_beside_the_paper_weights_row_and_judged_apart(run_dir):
    headline = {n: (run_dir / "tables" / n) for n in ("wiping_results.md", "claims.json")}
    run(run_dir)
    before = {n: p.read_text() for n, p in headline.items()}
    write_tuned(run_dir)
    out = run(run_dir)
    label = "ACT (Proposed), tuned β = 0.3, γ = 2.5"
    md = (out / "wiping_results.md").read_text()
    lines = md.splitlines()
    i_paper = next(i for i, ln in enumerate(lines) if ln.startswith("| ACT (Proposed) | set 0 |"))
    assert lines[i_paper + 5].startswith(f"| {label} | set 0 |")  # right after the model's 5 rows
    assert md_row(md, label, "sets")[2] == f"100.0% [{9 * N_SETS}/{9 * N_SETS}] [100, 100]"
    # The paper-weights rows are untouched.
    for label0 in ("CVAE-LSTM", "ACT (Proposed)"):
        for kind in RESULT_ROWS:
            assert md_row(md, label0, kind) == md_row(before["wiping_results.md"], label0, kind)
    csv = pd.read_csv(out / "wiping_results.csv", keep_default_na=False)
    assert set(csv["row_label"]) == {"", label}
    assert (csv[csv.row_label == label]["model"] == "act_proposed").all()
    # Claims: the paper-weights verdicts are the same; the tuned column judges claim 11 (ACT
    # (Proposed) z1 temporal, which the tuned model no longer follows) apart, and says that claim 8
    # (pick-and-place) reads no tuned row.
    now = json.loads((out / "claims.json").read_text())
    for c, c0 in zip(now, json.loads(before["claims.json"])):
        assert c["verdict_raw"] == c0["verdict_raw"] and c["ours_raw"] == c0["ours_raw"]
    assert (now[10]["verdict_raw"], now[10]["verdict_tuned"]) == ("reproduced", "not reproduced")
    assert now[7]["verdict_tuned"] == "no tuned row" and now[7]["ours_tuned"] is None
    assert now[3]["verdict_tuned"] == "reproduced" and "100.0%" in now[3]["ours_tuned"]["TSR ACT (Proposed)"]
    cmd = (out / "claims.md").read_text()
    assert "verdict (tuned)" in cmd and "Tuned weights, where a claim reads a tuned row (raw): " in cmd
    # The other tables with a row per model carry it too.
    starts = (out / "starts.md").read_text()
    assert starts.index("| wiping | ACT (Proposed) | grid_neutral |") < starts.index(
        f"| wiping | {label} | starts |") < starts.index("| pick_and_place | CVAE-LSTM | starts |")
    assert f"| {label} | ours |" in (out / "chunking.md").read_text()
    assert json.loads((out / "manifest.json").read_text())["tuned"]["wiping"] == {"act_proposed": label}


def test_tuned_reads_the_grid_selection(tmp_path):
    import subprocess
    (tmp_path / "tables").mkdir()
    rows = [{"task": "wiping", "model": "act_proposed", "beta": 0.3, "gamma": 2.5, "steps": 800,
             "val_rec": 0.3, "selected": True},
            {"task": "wiping", "model": "act_proposed", "beta": 1.0, "gamma": 0.5, "steps": 800,
             "val_rec": 0.2, "selected": False},
            {"task": "wiping", "model": "act", "beta": 4.0, "gamma": float("nan"), "steps": 800,
             "val_rec": 0.2, "selected": True}]
    pd.DataFrame(rows).to_csv(tmp_path / "tables" / "weights_grid.csv", index=False)
    tuned = load_script(ROOT / "scripts" / "tuned.py", "tuned_script")
    assert tuned.selected(tmp_path, "wiping", "act_proposed")["beta"] == 0.3
    assert tuned.selected(tmp_path, "wiping", "act")["gamma"] is None  # a baseline: no gamma
    assert tuned.selected(tmp_path, "pick_and_place", "act") is None
    from common.evaluate.results import tuned_label
    assert tuned_label("act", {"beta": 4.0, "gamma": None}) == "ACT, tuned β = 4"
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "tuned.py"), "--run-dir", str(tmp_path),
                          "--task", "pick_and_place", "--model", "act"], capture_output=True, text=True)
    assert res.returncode == 0 and "selected no setting" in res.stdout
    rows.append({"task": "wiping", "model": "cvae_lstm_proposed", "beta": 0.3, "gamma": 2.5,
                 "steps": 800, "val_rec": 0.2, "selected": True})  # the paper's own weights
    pd.DataFrame(rows).to_csv(tmp_path / "tables" / "weights_grid.csv", index=False)
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "tuned.py"), "--run-dir", str(tmp_path),
                          "--task", "wiping", "--model", "cvae_lstm_proposed"], capture_output=True, text=True)
    assert res.returncode == 0 and "the paper's own weights" in res.stdout
    assert not (tmp_path / "tuned").exists()  # nothing trained


def test_starts_per_seed_and_pooled_over_seeds(run_dir, tmp_path):
    """Seed runs that rolled out the independent starts add a row per seed and the pool over the
    seeds (every start of every seed; interval a t over the seeds' TSRs); without them starts.md
    is the main run's alone."""
    alone = (run(run_dir) / "starts.md").read_text()
    assert "starts_pooled" not in alone and "starts_seed" not in alone
    others = [seed_run(run_dir, tmp_path, f"run_seed{k}") for k in (1, 2)]
    path = others[0] / "rollouts" / "pick_and_place" / "act" / "rollouts.csv"
    df = pd.read_csv(path)
    df.loc[df.kind == "starts", "success"] = False  # seed 1: 0 of 4 starts
    df.to_csv(path, index=False)
    frame = pd.read_csv(run(run_dir, extra_run_dirs=tuple(others)) / "starts.csv")
    act = frame[(frame.task == "pick_and_place") & (frame.model == "act")]
    assert list(act["kind"]) == ["starts", "starts_seed1", "starts_seed2", "starts_pooled", "grid_neutral"]
    by = act.set_index("kind")
    assert list(by.loc[["starts", "starts_seed1", "starts_seed2"], "successes"]) == [3, 0, 3]
    assert (by.loc["starts_pooled", "successes"], by.loc["starts_pooled", "n"]) == (6, 12)
    tsrs = [75.0, 0.0, 75.0]
    half = 4.303 * np.std(tsrs, ddof=1) / np.sqrt(3)
    assert by.loc["starts_pooled", "ci_lo"] == pytest.approx(max(0.0, 50 - half))
    assert by.loc["starts_pooled", "ci_hi"] == pytest.approx(min(100.0, 50 + half))
    # a seed run without starts (as the seeds' runs before) adds nothing for that seed
    for o in others:
        for p in (o / "rollouts").glob("*/*/rollouts.csv"):
            d = pd.read_csv(p)
            d[d.kind != "starts"].to_csv(p, index=False)
    frame = pd.read_csv(run(run_dir, extra_run_dirs=tuple(others)) / "starts.csv")
    assert set(frame["kind"]) == {"starts", "grid_neutral"}
