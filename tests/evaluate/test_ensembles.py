"""scripts/ensembles.py: the prediction ensemble with real committed weights, and the reading on
synthetic records."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.evaluate.rollout import DEV_SEED0, starts_specs  # noqa: E402
from common.io import load_script  # noqa: E402

MAIN = ROOT / "results" / "cpu"
STARTS = [s.seed for s in starts_specs(DEV_SEED0)]


def _script():
    return load_script(ROOT / "scripts" / "ensembles.py", "ensembles")


def test_ensemble_averages_the_members_chunks_of_real_policies():
    from common.learn.models import load_policy
    mod = _script()
    paths = [MAIN / "checkpoints/pick_and_place/act/weights.pt",
             MAIN / "seeds/seed1/checkpoints/pick_and_place/act/weights.pt"]
    a, b = (load_policy(p) for p in paths)
    rng = np.random.default_rng(0)
    states = a.mean.numpy() + a.std.numpy() * rng.standard_normal((6, a.mean.shape[0])).astype(np.float32)
    z = np.zeros((6, 3), np.float32)
    pa, pb = a.predict(states, z), b.predict(states, z)
    assert not np.allclose(pa, pb)  # two trainings: two functions
    np.testing.assert_array_equal(mod.Ensemble([a]).predict(states, z), pa)
    np.testing.assert_allclose(mod.Ensemble([a, b]).predict(states, z), (pa + pb) / 2, rtol=1e-6)
    assert mod.Ensemble([a, b]).window == a.window
    lstm = load_policy(MAIN / "checkpoints/pick_and_place/cvae_lstm/weights.pt")
    with pytest.raises(ValueError, match="share model"):
        mod.Ensemble([a, lstm])
    with pytest.raises(ValueError, match="at least one"):
        mod.Ensemble([])


def _record(pilots: Path, model: str, name: str, ok: int):
    pilots.mkdir(parents=True, exist_ok=True)
    s = [i < ok for i in range(len(STARTS))]
    pd.DataFrame(dict(task="pick_and_place", model=model, init_seed=STARTS, success=s,
                      failure_reason=["" if v else "block missed" for v in s],
                      grasp_along_hand_mm=[5.0 if v else 20.0 for v in s],
                      height_at_close_mm=[6.0 if v else 25.0 for v in s], command_close_ms=700.0)).to_csv(
        pilots / f"{model}_{name}.csv", index=False)


def test_reading_of_the_ensembles(tmp_path):
    mod = _script()
    pilots, grid = tmp_path / "ens", tmp_path / "grid"
    # ACT: the Latin ensembles within 10 and the twins within 4: narrowed
    for name, ok in dict(E0=40, E1=45, E2=36, E0_threads=43, E0_machine=37, single_seed0_batch1=8).items():
        _record(pilots, "act", name, ok)
    # CVAE-LSTM: a twin 5 away: not narrowed
    for name, ok in dict(E0=20, E1=22, E2=21, E0_threads=25).items():
        _record(pilots, "cvae_lstm", name, ok)
    d = grid / "pick_and_place_act_seed0_batch1/rollouts/pick_and_place/act"
    d.mkdir(parents=True)
    ok = [i < 8 for i in range(50)]
    pd.DataFrame(dict(kind="starts", z1=0.0, z2=0.0, z3=0.0, weighting="invlog", feature_temporal=1.0,
                      feature_spatial=1.0, success=ok, failure_reason=["" if v else "block missed" for v in ok],
                      grasp_along_hand_mm=[9.0 if v else 16.0 for v in ok])).to_csv(d / "rollouts.csv", index=False)
    frame, summary, text = mod.table(pilots, grid)
    assert "**ensembles narrow the spread**" in text and "4 of 5 ensembles rolled out" in text
    assert "a one-member ensemble of (0, 1): 8 against its job's 8 (the same)" in text
    _record(pilots, "cvae_lstm", "E0_machine", 16)
    frame, summary, text = mod.table(pilots, grid)
    assert "**ensembles do not narrow the spread**" in text
    assert len(frame) == 11 and frame.loc[frame["ensemble"] == "E1", "successes"].tolist() == [45, 22]
    assert frame.loc[(frame["model"] == "act") & (frame["ensemble"] == "E0"), "singles"].item() == "8 -- --"
    assert "The extension" not in text
    for name, ok in dict(F0=41, F1=20, F2=44).items():  # six: 40 45 36 41 20 44
        _record(pilots, "act", name, ok)
    frame, summary, text = mod.table(pilots, grid)
    # of the 20 triples of the six, those without the 20 (10 of them) lie within 10
    assert "succeed 40 / 45 / 36 / 41 / 20 / 44 (mean 37.7); every 3 of them lie within 10 in 50% of the triples" in text
    assert "**ensembles do not narrow the spread**" in text and "**ensembles narrow the spread**" in text
    assert frame.loc[frame["ensemble"] == "F1", "members"].item() == "(0, 2) (1, 1) (2, 3)"
    act = summary.set_index("model").loc["act"]
    assert act["within_six"] == 0.5 and act["latin_range"] == 9 and act["twin_gap_max"] == 3
    assert act["check_same"] and act["singles_n"] == 1
    # singles: 42 of 50 missed at 16 mm; ensembles (six): 10 + 5 + 14 + 9 + 30 + 6 of 300 missed
    assert act["singles_missed_share"] == pytest.approx(0.84) and act["singles_along_hand_mm"] == 16.0
    assert act["ensembles_rollouts"] == 300 and act["ensembles_missed_share"] == pytest.approx(74 / 300)
    assert act["ensembles_along_hand_mm"] == 5.0
    assert '"block missed" in 84% of the single trainings\' 50 rollouts and 25% of the ensembles\' 300' in text
    assert "finger's command falls" not in text  # no singles record measured from traces yet
    _record(pilots, "act", "singles", 10)  # 10 of 50 succeed: the median closes at 25 mm
    frame, summary, text = mod.table(pilots, grid)
    assert "The hand is 25.0 and 6.0 mm above the block" in text and "in 700 and 700 ms" in text
    assert summary.set_index("model").loc["act", "singles_missed_share"] == pytest.approx(0.8)
    assert "singles" not in set(frame["ensemble"])


def test_missing_weights_are_skipped_and_said(tmp_path, capsys):
    from common.io import StageError
    mod = _script()
    with pytest.raises(StageError, match="no ensemble recorded"):
        mod.main(["--model", "act", "--pilot-dir", str(tmp_path / "none"), "--main-run-dir",
                  str(tmp_path / "none"), "--pilots", str(tmp_path / "ens"), "--tables", str(tmp_path / "t")])
    out = capsys.readouterr().out
    assert out.count("skipped, weights missing") == 9  # the check, E0-E2, two twins, F0-F2


def test_closing_measures_height_and_the_commands_fall_on_a_synthetic_episode():
    mod = _script()
    t = np.arange(0.0, 4.0, 0.004)
    fall = np.clip((t - 2.0) / 0.5, 0.0, 1.0)  # the finger falls linearly over 2.0-2.5 s
    q8 = 1.0 - 0.95 * fall
    state = np.zeros((len(t), 24))
    state[:, 7] = q8
    command = np.zeros((len(t), 24))
    command[:, 7] = q8
    hand = np.zeros((len(t), 3))
    hand[:, 2] = 0.03 + 0.012  # 12 mm above the object's centre
    obj = np.zeros((len(t), 3))
    obj[:, 2] = 0.03
    ep = dict(time_s=t, state=state, command=command, hand_pos=hand, object_pos=obj,
              held=np.zeros(len(t), bool), grasp_gap=np.tile([0.001, 0.002, 0.009], (len(t), 1)))
    c = mod.closing(ep)
    assert c["height_at_close_mm"] == pytest.approx(12.0)
    assert c["command_close_ms"] == pytest.approx(400.0, abs=8)  # 10-90% of a 500 ms fall
    row = mod.grasp_row(ep)
    assert row["grasp_along_hand_mm"] == pytest.approx(9.0) and not row["grasp_taken"]
    assert row["grasp_close_t_s"] == pytest.approx(2.0 + 0.5 * 0.4 / 0.95, abs=0.005)  # q8 < 0.6
    ep["state"][:, 7] = 1.0  # never closes
    assert np.isnan(mod.closing(ep)["height_at_close_mm"])


def test_committed_seeds_alone_and_as_one(tmp_path):
    mod = _script()
    pilots = tmp_path / "ens"
    for name, ok in dict(committed_seed0=30, committed_seed1=20, committed_seed2=10, committed=45).items():
        _record(pilots, "act_proposed", name, ok)
    _record(pilots, "act", "committed_seed0", 5)  # incomplete: left out
    frame, text = mod.committed_table(pilots)
    row = frame.set_index("model").loc["act_proposed"]
    assert len(frame) == 1 and row["seeds"] == "30 20 10" and row["seeds_mean"] == 20.0
    assert row["ensemble"] == 45 and row["seeds_missed_share"] == pytest.approx(90 / 150)
    assert "| ACT (Proposed) | 30 / 20 / 10 | 20.0 | 45/50 | 60% / 10% |" in text
    assert mod.committed_table(tmp_path / "none")[0].empty
