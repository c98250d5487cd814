"""scripts/dev_starts.py: the evaluated weights of each seed on the development starts, recorded
with their weights' digest and kept while those weights are the run's; a real closed loop on two
starts of a short horizon."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from common import paper  # noqa: E402
from common.evaluate import results, rollout  # noqa: E402
from common.io import StageError, load_script  # noqa: E402
from common.learn import models  # noqa: E402

TASK, MODEL = "pick_and_place", "act"


def _weights(run: Path, seed: int) -> Path:
    torch.manual_seed(seed)
    net = models.build_model(MODEL)
    d = models.default_model_args(MODEL)["state_dim"]
    ckpt = dict(format=models.CHECKPOINT_FORMAT, model_name=MODEL, task=TASK,
                model_args=models.default_model_args(MODEL), state_dict=net.state_dict(), config={},
                mean=torch.zeros(d), std=torch.ones(d), label_names=list(paper.DIRECTIVES[TASK]),
                seed=seed, git_revision="test", step=1, budget=1)
    return models.save_checkpoint(results.weights_path(run, TASK, MODEL), ckpt)


def test_records_follow_the_evaluated_weights(tmp_path, monkeypatch):
    ds = load_script(ROOT / "scripts" / "dev_starts.py", "dev_starts")
    calls = []

    run_batch = rollout.run_batch

    def short(task, policy, specs, **kw):  # two development starts, 1 s of closed loop
        calls.append(len(specs))
        return run_batch(task, policy, specs[:2], horizon_s=1.0) * (len(specs) // 2)

    monkeypatch.setattr(rollout, "run_batch", short)
    with pytest.raises(StageError, match="no evaluated weights"):
        ds.main(["--run-dir", str(tmp_path)])
    for seed in (0, 1):
        _weights(results.seed_run_dir(tmp_path, seed), seed)
    ds.main(["--run-dir", str(tmp_path), "--task", TASK, "--model", MODEL])
    assert calls == [rollout.N_STARTS, rollout.N_STARTS]
    rows = pd.read_csv(results.dev_starts_path(tmp_path, TASK, MODEL, 1), keep_default_na=False)
    assert len(rows) == rollout.N_STARTS
    assert rows["start_seed"].tolist() == [s.seed for s in rollout.starts_specs(rollout.START_SPLITS["dev"])]
    assert set(rows["weights_digest"]) == {results.evaluated_digest(tmp_path / "seeds" / "seed1", TASK, MODEL)}
    assert (rows["eval_numerics"] == rollout.eval_numerics()).all()
    assert rows["success"].astype(str).eq("False").all()  # 1 s: nothing is placed
    # the same weights: nothing rolls out again, and the seed spread can read the records
    ds.main(["--run-dir", str(tmp_path), "--task", TASK, "--model", MODEL])
    assert len(calls) == 2
    assert results.dev_outcomes(tmp_path, TASK, MODEL, [0, 1]).shape == (rollout.N_STARTS, 2)
    # seed 1 retrained: its records are stale until rolled out again
    _weights(tmp_path / "seeds" / "seed1", 7)
    assert results.dev_outcomes(tmp_path, TASK, MODEL, [0, 1]) is None
    ds.main(["--run-dir", str(tmp_path), "--task", TASK, "--model", MODEL])
    assert len(calls) == 3 and results.dev_outcomes(tmp_path, TASK, MODEL, [0, 1]) is not None
