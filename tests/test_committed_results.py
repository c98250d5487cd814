"""The committed tables are what 05_tables.py makes of the committed rollouts: rebuilt from the
committed rollouts.csv, reference features.csv, latents.json (and latents_last.json) and tuned.json of results/cpu (and
its training seeds and tuned rows), every file 05 writes has the committed bytes; the weight
grid's and the objective's tables likewise from their jobs' latents.json and log.jsonl. A table edited by hand, or a change to
05_tables.py that alters a number or a caption without regenerating, fails here."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RUN = ROOT / "results" / "cpu"
INPUTS = ("rollouts.csv", "features.csv", "latents.json", "latents_last.json", "tuned.json")


@pytest.mark.skipif(not (RUN / "tables" / "manifest.json").exists(), reason="no committed results/cpu")
def test_committed_tables_rebuild_byte_for_byte(tmp_path):
    manifest = json.loads((RUN / "tables" / "manifest.json").read_text())
    copy = tmp_path / "results" / "cpu"
    for p in RUN.rglob("*"):
        if p.is_file() and p.name in INPUTS and "tables" not in p.parts:
            dst = copy / p.relative_to(RUN)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, dst)
    cfg = manifest["config"]
    args = ["--profile", cfg["profile"], "--run-dir", cfg["run_dir"]]
    if cfg["extra_run_dirs"]:
        args += ["--extra-run-dirs", *cfg["extra_run_dirs"]]
    proc = subprocess.run([sys.executable, str(ROOT / "05_tables.py"), *args], cwd=tmp_path,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    names = manifest["files"] + ["manifest.json"]
    assert len(names) > 20
    differ = [n for n in names if (copy / "tables" / n).read_bytes() != (RUN / "tables" / n).read_bytes()]
    assert not differ, f"rebuilt tables differ from the committed ones: {differ}"


@pytest.mark.skipif(not (RUN / "tables" / "ablation_latent.md").exists(), reason="no committed ablation")
def test_committed_ablation_table_rebuilds_from_its_experiment(tmp_path):
    """scripts/ablation_latent.py reads the jobs of experiments/ablation_latent.toml and only the
    committed latents.json and log.jsonl of each: it rebuilds the committed table byte for byte."""
    copy = tmp_path / "results" / "cpu"
    for p in (RUN / "ablation").rglob("*"):
        if p.is_file() and p.name in ("latents.json", "log.jsonl"):
            dst = copy / p.relative_to(RUN)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, dst)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "ablation_latent.py"), "--run-dir",
                           str(copy)], cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("ablation_latent.md", "ablation_latent.csv"):
        assert (copy / "tables" / name).read_bytes() == (RUN / "tables" / name).read_bytes(), name


@pytest.mark.skipif(not (RUN / "tables" / "weights_grid.md").exists(), reason="no committed weight grid")
def test_committed_weight_grid_and_objective_tables_rebuild_from_their_records(tmp_path):
    copy = tmp_path / "results" / "cpu"
    for p in RUN.rglob("*"):
        if (p.is_file() and p.name in ("latents.json", "log.jsonl", "tuned.json")
                and ("weights_grid" in p.parts or "tuned" in p.parts or p.parts[-4] == "checkpoints")):
            dst = copy / p.relative_to(RUN)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(p, dst)
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    for script, extra in (("weights_grid.py", []), ("objective.py", ["--task", "wiping", "--model", "act_proposed"])):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--run-dir", "results/cpu", *extra],
                              cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    for name in ("weights_grid.md", "weights_grid.csv", "objective_wiping_act_proposed.md",
                 "objective_wiping_act_proposed.csv"):
        assert (copy / "tables" / name).read_bytes() == (RUN / "tables" / name).read_bytes(), name
