"""scripts/seed_factors.py: the weights seed x batch seed grid on synthetic job trees: the two-way
decomposition, the reading fixed first, and the twins of the diagonal."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.evaluate import metrics  # noqa: E402
from common.evaluate.rollout import START_SPLITS, starts_specs  # noqa: E402
from common.io import StageError, load_script  # noqa: E402

STARTS = [s.seed for s in starts_specs(START_SPLITS["dev"])]


def _script():
    return load_script(ROOT / "scripts" / "seed_factors.py", "seed_factors")


def _rollouts(d: Path, successes: int, sha: str = "abc") -> None:
    """A job's rollout record: the first `successes` development starts succeed."""
    ok = [i < successes for i in range(len(STARTS))]
    d.mkdir(parents=True)
    pd.DataFrame(dict(kind="starts", z1=0.0, z2=0.0, z3=0.0, weighting="invlog", init_seed=STARTS,
                      success=ok, failure_reason=["" if s else "block missed" for s in ok],
                      feature_temporal=1.0, feature_spatial=1.0)).to_csv(d / "rollouts.csv", index=False)
    (d / "info.json").write_text(json.dumps(dict(checkpoint_sha256=sha)))


def _job(run: Path, model: str, m: int, b: int, successes: int, suffix: str = "", sha: str = "abc"):
    _rollouts(run / f"pick_and_place_{model}_seed{m}_batch{b}{suffix}" / "rollouts" / "pick_and_place"
              / model, successes, sha)


def _tree(tmp_path: Path, successes) -> tuple[Path, Path]:
    """successes(model, m, b) -> count, for the 3 x 3 grid of both models."""
    run, demos = tmp_path / "run", tmp_path / "demos"
    for model in ("act", "cvae_lstm"):
        for m in (0, 1, 2):
            for b in (1, 2, 3):
                _job(run, model, m, b, successes(model, m, b), sha=f"{model}{m}{b}")
    return run, demos


def _main(mod, tmp_path, run, demos):
    mod.main(["--run-dir", str(run), "--demos-run-dir", str(demos), "--tables", str(tmp_path / "t"),
              "--permutations", "200"])
    return pd.read_csv(tmp_path / "t" / "seed_factors_summary.csv").set_index("model")


def test_decompose_splits_an_additive_table_into_its_factors():
    mod = _script()
    rows = mod.decompose(np.array([[10.0, 10, 10], [20, 20, 20], [30, 30, 30]]))
    assert rows["share_rows"] == pytest.approx(1.0) and rows["ss_cols"] == pytest.approx(0.0)
    assert rows["p_rows"] == 0.0 and mod.verdict(rows) == "the weights seed carries the spread"
    y = np.array([[10.0, 30, 12], [31, 11, 29], [12, 28, 33]])
    d = mod.decompose(y)
    assert d["ss_rows"] + d["ss_cols"] + d["ss_resid"] == pytest.approx(((y - y.mean()) ** 2).sum())
    assert mod.verdict(d) == "neither part alone carries the spread"


def test_batch_order_effect_is_found_and_missing_cells_are_said(tmp_path):
    mod = _script()
    # ACT: only the batch order matters (+ a small interaction so the F is finite);
    # CVAE-LSTM: every cell its own draw
    draws = dict(zip([(m, b) for m in (0, 1, 2) for b in (1, 2, 3)], [5, 30, 12, 28, 8, 33, 11, 35, 4]))
    run, demos = _tree(tmp_path, lambda model, m, b: (10 * b + (m == b) if model == "act"
                                                      else draws[m, b]))
    summary = _main(mod, tmp_path, run, demos)
    act, cvae = summary.loc["act"], summary.loc["cvae_lstm"]
    assert act["verdict"] == "the batch order carries the spread" and act["share_cols"] > 0.9
    assert act["range_within_rows"] > act["range_within_cols"]
    assert act["range_diagonal"] == 20  # cells (0, 1), (1, 2), (2, 3): 10, 20, 30
    assert cvae["verdict"] == "neither part alone carries the spread"
    cells = pd.read_csv(tmp_path / "t" / "seed_factors.csv")
    assert len(cells) == 18 and cells["diagonal"].sum() == 6
    text = (tmp_path / "t" / "seed_factors.md").read_text()
    assert "200 shuffles" in text and "Twins: none rolled out yet." in text
    assert (tmp_path / "t" / "seed_factors.png").exists()
    (run / "pick_and_place_cvae_lstm_seed0_batch2/rollouts/pick_and_place/cvae_lstm/rollouts.csv").unlink()
    summary = _main(mod, tmp_path, run, demos)
    assert summary.loc["cvae_lstm", "cells"] == 8
    assert "8 of 9 cells" in (tmp_path / "t" / "seed_factors.md").read_text()
    with pytest.raises(StageError, match="no finished job"):
        mod.main(["--run-dir", str(tmp_path / "none"), "--demos-run-dir", str(tmp_path / "none"),
                  "--tables", str(tmp_path / "t2")])


def test_twins_are_read_against_the_diagonal_trained_here(tmp_path):
    mod = _script()
    run, demos = _tree(tmp_path, lambda model, m, b: 20 + m + b)  # the diagonal: 21, 23, 25
    for model, shift in (("act", 7), ("cvae_lstm", 1)):
        for m in (0, 1, 2):
            here = 21 + 2 * m
            _job(run, model, m, m + 1, here + (shift if m != 1 else -shift), "_threads2", "other")
            _rollouts(demos / "person" / f"pick_and_place_{model}_seed{m}" / "rollouts"
                      / "pick_and_place" / model, here, sha=f"{model}{m}{m + 1}")
    _main(mod, tmp_path, run, demos)
    tw = pd.read_csv(tmp_path / "t" / "seed_factors_twins.csv")
    threads = tw[(tw["kind"] == "threads") & (tw["model"] == "act")]
    assert list(threads["diff"]) == [7, -7, 7] and list(threads["starts_flipped"]) == [7, 7, 7]
    assert not tw.loc[tw["kind"] == "threads", "same_weights"].any()
    machine = tw[tw["kind"] == "machine"]
    assert len(machine) == 6 and (machine["diff"] == 0).all() and machine["same_weights"].all()
    text = (tmp_path / "t" / "seed_factors.md").read_text()
    assert "2 torch threads, this machine, ACT: mean |difference| 7.0 successes" in text
    assert text.count("the last bits alone give a new draw") == 1
    assert "2 torch threads, this machine, CVAE-LSTM: mean |difference| 1.0" in text
    assert text.count("the last bits alone move it less than that") == 3


def test_weight_distances_by_kind_of_pair_and_none_without_weights(tmp_path):
    import torch
    mod = _script()
    a, b = {"w": torch.tensor([3.0, 4.0]), "n": torch.tensor([1])}, {"w": torch.tensor([3.0, 0.0])}
    assert mod.relative_distance(a, b) == pytest.approx(4.0 / np.sqrt((25 + 9) / 2))
    run, main = tmp_path / "run", tmp_path / "main"
    assert mod.distances(run, main) is None
    for model in ("act", "cvae_lstm"):
        for m in (0, 1, 2):
            for c in (1, 2, 3):  # the weights seed moves the weights 10x more than the batch order
                w = torch.tensor([1.0 + 10 * m + c, 1.0])
                d = run / f"pick_and_place_{model}_seed{m}_batch{c}" / "checkpoints/pick_and_place" / model
                d.mkdir(parents=True)
                torch.save(dict(state_dict={"w": w}), d / "weights.pt")
            d = (main if m == 0 else main / "seeds" / f"seed{m}") / "checkpoints/pick_and_place" / model
            d.mkdir(parents=True)
            torch.save(dict(state_dict={"w": torch.tensor([1.0 + 10 * m + m + 1, 1.0])}), d / "weights.pt")
    dist = mod.distances(run, main).set_index(["model", "pair"])
    act = dist.loc["act"]
    assert act.loc["machine_twin", "mean"] == 0.0 and act.loc["machine_twin", "n"] == 3
    assert act.loc["batch_order", "n"] == 9
    assert act.loc["weights_seed", "mean"] > 3 * act.loc["batch_order", "mean"]
    assert "thread_twin" not in act.index


def test_trainings_for_a_pooled_interval_of_given_half_width():
    from scipy.stats import t as student_t
    assert metrics.trainings_for_halfwidth(0.0, 10) == 2
    assert metrics.trainings_for_halfwidth(10.0, 10) == 7  # t(6) = 2.447 <= sqrt 7; t(5) = 2.571 > sqrt 6
    for sd in (5.0, 26.0, 40.0):
        n = metrics.trainings_for_halfwidth(sd, 10)
        assert student_t.ppf(0.975, n - 1) * sd / np.sqrt(n) <= 10 < student_t.ppf(0.975, n - 2) * sd / np.sqrt(n - 1)
    # at n = 3 it agrees with the interval every pooled table uses
    lo, hi = metrics.t_interval([40.0, 50.0, 60.0])
    assert metrics.trainings_for_halfwidth(10.0, (hi - lo) / 2 + 1e-9) == 3
    with pytest.raises(ValueError):
        metrics.trainings_for_halfwidth(10.0, 0)


def test_chance_that_three_trainings_meet_the_criterion(tmp_path):
    mod = _script()
    assert metrics.chance_within([10, 15, 20, 40], 10) == pytest.approx(1 / 4)  # only {10, 15, 20}
    assert metrics.chance_within([5, 5, 5, 5, 5], 10) == 1.0 and metrics.chance_within([0, 11, 22], 10) == 0.0
    assert np.isnan(metrics.chance_within([3, 4], 10))
    # the grid 20 + m + b lies within 4 of itself; the ACT thread twins sit 20 above it
    run, demos = _tree(tmp_path, lambda model, m, b: 20 + m + b)
    for m in (0, 1, 2):
        _job(run, "act", m, m + 1, 21 + 2 * m + 20, "_threads2", "other")
    summary = _main(mod, tmp_path, run, demos)
    act, cvae = summary.loc["act"], summary.loc["cvae_lstm"]
    assert act["within_grid"] == 1.0 and act["n_all"] == 12 and act["twins_threads_mean_abs_diff"] == 20
    # of the 220 triples of 12, those with no twin (84) or only twins (1) meet it
    assert act["within_all"] == pytest.approx(85 / 220)
    assert cvae["n_all"] == 9 and cvae["twins_threads_n"] == 0 and np.isnan(cvae["twins_threads_mean_abs_diff"])
    assert "every 3 of the grid's trainings" in (tmp_path / "t" / "seed_factors.md").read_text()
