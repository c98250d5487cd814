"""scripts/seed_spread.py: Cochran's Q against its other closed forms (McNemar for two seeds), the
permutation null keeping each start's outcomes, and the table on a synthetic run with seed runs;
scripts/budget_arms.py's rule on synthetic pilots."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common.io import StageError, load_script  # noqa: E402


def _load(name: str):
    return load_script(ROOT / "scripts" / f"{name}.py", name)


def test_cochran_q_matches_its_other_forms():
    ss = _load("seed_spread")
    rng = np.random.default_rng(3)
    x = (rng.random((50, 3)) < [0.8, 0.6, 0.3]).astype(int)
    q, p = ss.cochran_q(x)
    k, col, row = 3, x.sum(0), x.sum(1)
    other = k * (k - 1) * ((col - col.sum() / k) ** 2).sum() / (row * (k - row)).sum()
    assert q == pytest.approx(other) and 0 < p < 0.01
    # two seeds: Cochran's Q is McNemar's (b - c)^2 / (b + c)
    y = np.array([[1, 0]] * 9 + [[0, 1]] * 3 + [[1, 1]] * 20 + [[0, 0]] * 18)
    assert ss.cochran_q(y)[0] == pytest.approx((9 - 3) ** 2 / (9 + 3))
    # identical seeds: no start differs, no test
    assert np.isnan(ss.cochran_q(np.ones((5, 3), int))[0])


def test_permutations_keep_each_start_s_outcomes():
    ss = _load("seed_spread")
    x = np.array([[1, 0, 0]] * 10 + [[1, 1, 1]] * 20 + [[0, 0, 0]] * 20)
    perm = ss.permuted_ranges(x, 2000, np.random.default_rng(0))
    # 10 discordant starts, one success each among 3 seeds: the range is at most 20 points
    assert perm.max() <= 20 + 1e-9 and perm.min() >= 0
    assert ss.permuted_ranges(np.ones((50, 3), int), 100, np.random.default_rng(0)).max() == 0


def _run(tmp: Path, successes: dict[int, int], n: int = 50):
    for seed, ok in successes.items():
        run = tmp if seed == 0 else tmp / "seeds" / f"seed{seed}"
        d = run / "rollouts" / "pick_and_place" / "act"
        d.mkdir(parents=True)
        pd.DataFrame(dict(kind=["starts"] * n + ["grid"], z1=0.0, z2=0.0, z3=0.0, weighting="invlog",
                          feature_temporal=1.0, feature_spatial=1.0,
                          init_seed=list(range(11000, 11000 + n)) + [1],
                          success=[i < ok for i in range(n)] + [True])).to_csv(d / "rollouts.csv",
                                                                                index=False)


def test_table_on_a_synthetic_run(tmp_path):
    ss = _load("seed_spread")
    _run(tmp_path, {0: 45, 1: 20, 2: 44})
    ss.main(["--run-dir", str(tmp_path), "--permutations", "500"])
    df = pd.read_csv(tmp_path / "tables" / "seed_spread.csv")
    assert len(df) == 1 and df["successes"].iloc[0] == "45 20 44"
    assert df["range_pts"].iloc[0] == pytest.approx(50.0) and not df["within_criterion"].iloc[0]
    assert df["p_perm_range"].iloc[0] < 0.01 and df["p_cochran"].iloc[0] < 0.001
    assert "ACT" in (tmp_path / "tables" / "seed_spread.md").read_text()
    with pytest.raises(StageError, match="--seeds 3"):
        ss.spread_rows(tmp_path / "nothing", 100)


def _dev_records(tmp: Path, successes: dict[int, int], digest=lambda seed: f"w{seed}", n: int = 50):
    from common.evaluate import results
    from common.evaluate.rollout import eval_numerics
    for seed, ok in successes.items():
        path = results.dev_starts_path(tmp, "pick_and_place", "act", seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(dict(task="pick_and_place", model="act", seed=seed, start=range(n),
                          start_seed=range(71000, 71000 + n), success=[i < ok for i in range(n)],
                          failure_reason=["" if i < ok else "block missed" for i in range(n)],
                          weights_digest=digest(seed), eval_numerics=eval_numerics())).to_csv(path, index=False)


def test_development_starts_table(tmp_path, monkeypatch):
    """The same weights on the development starts: a second table, read only from records whose
    weights digest is the one each seed run evaluates now."""
    ss = _load("seed_spread")
    from common.evaluate import results
    monkeypatch.setattr(results, "evaluated_digest",
                        lambda run, task, model: "w0" if run == tmp_path else f"w{run.name[4:]}")
    _run(tmp_path, {0: 45, 1: 20, 2: 44})
    _dev_records(tmp_path, {0: 43, 1: 21, 2: 40})
    ss.main(["--run-dir", str(tmp_path), "--permutations", "500"])
    r = pd.read_csv(tmp_path / "tables" / "seed_spread.csv").iloc[0]
    assert r["dev_successes"] == "43 21 40" and r["dev_range_pts"] == pytest.approx(44.0)
    assert not r["dev_within_criterion"] and r["same_order_dev"] and r["dev_p_perm_range"] < 0.01
    assert r["both_tsr"] == "88 41 84" and r["both_range_pts"] == pytest.approx(47.0)
    assert r["successes"] == "45 20 44"  # the evaluation starts' columns are as before
    md = (tmp_path / "tables" / "seed_spread.md").read_text()
    assert "The same weights on the 50 development starts" in md and "| 43 / 21 / 40 | 44 | no |" in md
    # seed 1 retrained since its records were made: its digest differs, so no second table
    _dev_records(tmp_path, {1: 21}, digest=lambda seed: "older")
    ss.main(["--run-dir", str(tmp_path), "--permutations", "500"])
    assert "dev_successes" not in pd.read_csv(tmp_path / "tables" / "seed_spread.csv")
    assert "development starts" not in (tmp_path / "tables" / "seed_spread.md").read_text()


def test_weights_digest_names_the_weights_not_the_file():
    import torch
    from common.learn import models
    a = {"w": torch.arange(6.0).reshape(2, 3), "b": torch.zeros(2)}
    same = {"b": torch.zeros(2), "w": torch.arange(6.0).reshape(2, 3).t().contiguous().t()}
    assert models.weights_digest(a) == models.weights_digest(same)
    moved = {"w": a["w"].clone(), "b": a["b"].clone()}
    moved["w"][1, 2] = torch.nextafter(moved["w"][1, 2], torch.tensor(10.0))
    assert models.weights_digest(moved) != models.weights_digest(a)
    assert models.weights_digest({"v": a["w"], "b": a["b"]}) != models.weights_digest(a)


def test_budget_rule(tmp_path):
    ba = _load("budget_arms")

    def per(b1: dict, b2: dict) -> pd.DataFrame:
        rows = [dict(task="pick_and_place", model=m, seed=s, arm="ema", step=step, n=50, successes=v)
                for step, d in ((ba.B1, b1), (ba.B2, b2)) for (m, s), v in d.items()]
        return pd.DataFrame(rows)

    base = {("act", 0): 42, ("act", 1): 40, ("act", 2): 31, ("cvae_lstm", 0): 14,
            ("cvae_lstm", 1): 12, ("cvae_lstm", 2): 4}
    more = {k: v + 2 for k, v in base.items()}  # +12 of 300, ranges unchanged
    assert ba.rule(per(base, more))[0] == "B2"
    assert ba.rule(per(base, {k: v + 1 for k, v in base.items()}))[0] == "B1"  # +6: a tie
    wider = dict(more)  # the same +12, but ACT's seed range 11 -> 23 (grows by more than 5)
    wider[("act", 0)] += 6
    wider[("act", 2)] -= 6
    assert ba.rule(per(base, wider))[0] == "B1"
    chosen, line = ba.rule(per(base, {}))
    assert chosen is None and "not applied yet" in line


def test_budget_table_on_synthetic_pilots(tmp_path):
    """budget_arms.py table: per-seed successes at each step, the pooled row, the rule's line, and
    the validation losses read from each job's log.jsonl."""
    ba = _load("budget_arms")
    for model, seed, b1, b2 in (("act", 0, 42, 44), ("act", 1, 40, 41), ("act", 2, 31, 33),
                                ("cvae_lstm", 0, 14, 21), ("cvae_lstm", 1, 12, 12), ("cvae_lstm", 2, 4, 9)):
        job = tmp_path / ba.PILOTS / f"pick_and_place_{model}_seed{seed}"
        for arm, step, ok in (("ema", ba.B1, b1), ("ema", ba.B2, b2), ("last", ba.B2, b2 - 1)):
            d = job / "dev_starts"
            d.mkdir(parents=True, exist_ok=True)
            pd.DataFrame(dict(task="pick_and_place", model=model, seed=seed, arm=arm, step=step,
                              success=[i < ok for i in range(50)])).to_csv(
                d / f"{arm}_{step:05d}.csv", index=False)
        log = job / "checkpoints" / "pick_and_place" / model / "log.jsonl"
        log.parent.mkdir(parents=True)
        log.write_text('{"step": 320, "split": "train", "rec": 0.4}\n'
                       '{"step": 320, "split": "val", "rec": 0.5}\n{"step": 6400, "split": "val", "rec": 0.6}\n')
    ba.main(["table", "--run-dir", str(tmp_path)])
    md = (tmp_path / "tables" / "budget_arms.md").read_text()
    # 160 against 143 of 300; ACT's seed range 11 -> 11, CVAE-LSTM's 10 -> 12: B2 adopted
    assert "B2, the EMA at 6400 steps adopted" in md and "Rule for S: not applied yet" in md and "| pick_and_place | ACT | 0 | 42/50 | 44/50 | 43/50 |" in md
    val = pd.read_csv(tmp_path / "tables" / "budget_arms_val.csv")
    assert len(val) == 12 and set(val["step"]) == {320, 6400} and (tmp_path / "tables" / "budget_arms.png").exists()
    with pytest.raises(StageError, match="sweep.py budget"):
        ba.collect(tmp_path / "empty")
