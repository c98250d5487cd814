"""End to end: `bash reproduce_all.sh --profile smoke` into a temporary folder, a rerun that
skips every finished stage and regenerates identical tables, a `--from-checkpoints` rerun over only
what git keeps of a run (as in a fresh clone) that gives the same tables, and a `--seeds 3` run over
only what git keeps, which redoes every stage of seed 0 (the same tables as the first run, but for
those the other seeds add to) and trains and rolls out seeds 1 and 2."""

import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from common import paper
from common.learn.dataset import load_dataset

ROOT = Path(__file__).resolve().parent.parent


def _run(run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "reproduce_all.sh", "--profile", "smoke", "--run-dir", str(run_dir),
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=900)


def test_smoke_pipeline_end_to_end(tmp_path):
    run_dir = tmp_path / "smoke"
    first = _run(run_dir)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    for task in ("wiping", "pick_and_place"):
        meta = json.loads((run_dir / "data" / task / "meta.json").read_text())
        assert meta["n_demos"] == meta["n_demo_success"] == 2  # the smoke profile's two demos
        ds = load_dataset(run_dir / "datasets" / f"{task}.npz")
        assert len(ds.starts) > 0 and set(np.unique(ds.labels)) <= {0.0, 0.5, 1.0}
        for model in paper.MODELS:
            ckpt = torch.load(run_dir / "checkpoints" / task / model / "model.pt", weights_only=True)
            assert ckpt["step"] == ckpt["budget"] > 0 and ckpt["task"] == task
            df = pd.read_csv(run_dir / "rollouts" / task / model / "rollouts.csv")
            grid = df[df["kind"] == "grid"]
            # smoke: the all-zero setting of matched set 0, with its offset and at zero offset ...
            assert len(grid) == 2 and sorted(grid["zero_offset"]) == [False, True]
            assert (grid[["z1", "z2", "z3"]] == 0).all().all()
            # ... and one online-switch trial per weighting (wiping, proposed models)
            n_chunk = 5 if task == "wiping" and model.endswith("_proposed") else 0
            assert (df["kind"] == "chunking").sum() == (df["kind"] == "chunking_control").sum() == n_chunk
            assert (df["kind"] == "starts").sum() == 2  # two independent starts at neutral z
            assert (run_dir / "checkpoints" / task / model / "weights.pt").exists()
            assert (run_dir / "checkpoints" / task / model / "latents.json").exists()
            assert (df["duration_s"] > 0).all()
            assert all((run_dir / "rollouts" / task / model / t).is_file() for t in df["trace"])
    for name in ("wiping_results", "pick_and_place_results"):
        frame = pd.read_csv(run_dir / "tables" / f"{name}.csv")
        tsr = frame[frame["metric"] == "tsr"]
        assert sorted(tsr["model"]) == sorted(paper.MODELS)
        assert (tsr["n"] == 1).all() and tsr["ours"].isin([0.0, 100.0]).all()  # one rollout each
        text = (run_dir / "tables" / f"{name}.md").read_text()
        assert all(paper.MODEL_LABELS[m] in text for m in paper.MODELS)
    chunking = pd.read_csv(run_dir / "tables" / "chunking.csv")
    assert set(chunking["weighting"]) == set(paper.WEIGHTINGS)
    lines = pd.read_csv(run_dir / "tables" / "reference_lines_wiping.csv")
    assert set(lines["directive"]) == {"physical", "temporal"}
    assert "+ .venv/bin/python 01_collect.py" in first.stdout  # each command is printed
    tables = {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()}

    second = _run(run_dir)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "01_collect wiping: done, skipped" in second.stdout
    assert "already done" in second.stdout  # 04_rollout skipped its finished models
    assert {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()} == tables

    # What a fresh clone has of a committed run: everything but the files .gitignore leaves out
    # (the weights-only checkpoints are committed).
    def as_cloned():
        for p in run_dir.rglob("*"):
            if p.is_file() and (p.suffix == ".npz" or p.name == "model.pt"):
                p.unlink()
    as_cloned()
    assert (run_dir / "data" / "wiping" / "meta.json").exists()
    assert (run_dir / "checkpoints" / "wiping" / "act" / "weights.pt").exists()
    # --from-checkpoints: nothing is trained; latents.json is checked against the weights
    reused = _run(run_dir, "--from-checkpoints")
    assert reused.returncode == 0, reused.stdout[-3000:] + reused.stderr[-3000:]
    assert "latents.json matches the weights" in reused.stdout and " steps (" not in reused.stdout
    assert not (run_dir / "checkpoints" / "wiping" / "act" / "model.pt").exists()
    assert {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()} == tables
    # A fresh clone with --seeds 3: every stage of seed 0 is redone and gives the first run's tables
    # (but for those that read the other seeds too), then two more training seeds of all the models
    # on the same data, a four-job sweep (experiments/seeds.toml through submitit's local executor),
    # and tables/seeds.*.
    as_cloned()
    clone = _run(run_dir, "--seeds", "3")
    assert clone.returncode == 0, clone.stdout[-3000:] + clone.stderr[-3000:]
    assert "01_collect wiping: done, skipped" not in clone.stdout
    assert "redoing (records without their traces)" in clone.stdout
    for task in ("wiping", "pick_and_place"):
        assert (run_dir / "checkpoints" / task / "act" / "model.pt").exists()
    after = {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()}
    assert set(tables) <= set(after)
    with_seeds = {"starts.md", "starts.csv", "success_readings.md", "success_readings.csv", "success_readings.png",
                  "manifest.json"}
    assert {n for n in tables if after[n] != tables[n]} <= with_seeds
    old_starts = pd.read_csv(io.BytesIO(tables["starts.csv"]))  # seed 0's rows are among the pooled table's
    new_starts = pd.read_csv(run_dir / "tables" / "starts.csv")
    pd.testing.assert_frame_equal(new_starts[new_starts["kind"] == "starts"][list(old_starts)].reset_index(drop=True),
                                  old_starts[old_starts["kind"] == "starts"].reset_index(drop=True), check_dtype=False)
    assert "sweep seeds: 4 done, 0 skipped, 0 failed" in clone.stdout  # 2 seeds x 2 tasks
    for k in (1, 2):
        seed_dir = run_dir / "seeds" / f"seed{k}"
        for task in paper.TASKS:
            ckpt = torch.load(seed_dir / "checkpoints" / task / "act" / "model.pt", weights_only=True)
            assert ckpt["seed"] == k
            assert (seed_dir / "rollouts" / task / "act" / "rollouts.csv").exists()
    seeds = pd.read_csv(run_dir / "tables" / "results_seeds.csv")
    assert set(seeds["model"]) == set(paper.MODELS) and (seeds["run_dirs"] == 3).all()
    assert set(seeds["task"]) == set(paper.TASKS)
    by_seed = pd.read_csv(run_dir / "tables" / "seeds.csv")
    assert len(by_seed) == 11 and {"run0", "run1", "run2", "pooled_raw"} <= set(by_seed.columns)
    fourth = _run(run_dir, "--seeds", "3")  # a rerun skips the finished jobs
    assert "sweep seeds: 0 done, 4 skipped, 0 failed" in fourth.stdout


def test_failing_stage_is_named(tmp_path):
    bad = tmp_path / "file"
    bad.write_text("not a directory")
    res = _run(bad / "run")
    assert res.returncode != 0
    assert "reproduce_all: stage '01_collect wiping' failed" in res.stderr
