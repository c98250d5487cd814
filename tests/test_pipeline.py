"""End to end: `bash reproduce_all.sh --profile smoke` into a temporary folder, a rerun that
skips every finished stage and regenerates identical tables, a rerun over only what git keeps of a
run (as in a fresh clone) that redoes every stage and gives the same tables, and a `--seeds 2` run."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(run_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "reproduce_all.sh", "--profile", "smoke", "--run-dir", str(run_dir),
                           *extra], cwd=ROOT, capture_output=True, text=True, timeout=900)


def test_smoke_pipeline_end_to_end(tmp_path):
    run_dir = tmp_path / "smoke"
    first = _run(run_dir)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    for task in ("wiping", "pick_and_place"):
        assert (run_dir / "data" / task / "meta.json").exists()
        assert (run_dir / "datasets" / f"{task}.npz").exists()
        for model in ("act", "act_proposed", "cvae_lstm", "cvae_lstm_proposed"):
            assert (run_dir / "checkpoints" / task / model / "model.pt").exists()
            assert (run_dir / "rollouts" / task / model / "rollouts.csv").exists()
    for name in ("wiping_results", "pick_and_place_results", "chunking", "reference_lines_wiping"):
        assert (run_dir / "tables" / f"{name}.md").exists()
        assert (run_dir / "tables" / f"{name}.csv").exists()
    assert "+ .venv/bin/python 01_collect.py" in first.stdout  # each command is printed
    tables = {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()}

    second = _run(run_dir)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "01_collect wiping: done, skipped" in second.stdout
    assert "already done" in second.stdout  # 04_rollout skipped its finished models
    assert {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()} == tables

    # What a fresh clone has of a committed run: everything but the files .gitignore leaves out.
    kept = [p for p in run_dir.rglob("*") if p.is_file() and p.suffix not in (".npz", ".pt")]
    for p in run_dir.rglob("*"):
        if p.is_file() and p.suffix in (".npz", ".pt"):
            p.unlink()
    assert kept and (run_dir / "data" / "wiping" / "meta.json").exists()
    clone = _run(run_dir)
    assert clone.returncode == 0, clone.stdout[-3000:] + clone.stderr[-3000:]
    assert "01_collect wiping: done, skipped" not in clone.stdout
    assert "redoing (records without their traces)" in clone.stdout
    for task in ("wiping", "pick_and_place"):
        assert (run_dir / "checkpoints" / task / "act" / "model.pt").exists()
    assert {p.name: p.read_bytes() for p in (run_dir / "tables").iterdir()} == tables

    # --seeds 2: one more training seed of the wiping models on the same data, and the spread table.
    third = _run(run_dir, "--seeds", "2")
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    seed_dir = run_dir / "seeds" / "seed1"
    assert (seed_dir / "checkpoints" / "wiping" / "act" / "model.pt").exists()
    assert not (seed_dir / "checkpoints" / "pick_and_place").exists()
    assert (run_dir / "tables" / "wiping_results_seeds.md").exists()


def test_failing_stage_is_named(tmp_path):
    bad = tmp_path / "file"
    bad.write_text("not a directory")
    res = _run(bad / "run")
    assert res.returncode != 0
    assert "reproduce_all: stage '01_collect wiping' failed" in res.stderr
