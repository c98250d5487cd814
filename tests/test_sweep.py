"""The sweep engine (common/sweep.py, scripts/sweep.py): a declared experiment expands into one
job per grid point, runs through submitit's LocalExecutor, skips finished jobs on a rerun and names
a failed job with its log. The two-job smoke sweep of the real stages runs in test_pipeline.py
(reproduce_all.sh --seeds 3)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import sweep  # noqa: E402

TOY = '''
description = "toy"
[params]
out = "OUT"
fail_at = -1
[grid]
k = [1, 2]
[job]
name = "job{k}"
run_dir = "{out}/job{k}"
commands = [["-c", "import sys; k = {k}; sys.exit(3 if k == {fail_at} else 0)"],
            ["-c", "open('{job_dir}/made', 'w').write('{k}')"]]
'''


def experiment(tmp_path) -> Path:
    path = tmp_path / "toy.toml"
    path.write_text(TOY.replace("OUT", str(tmp_path / "runs")))
    return path


def test_declared_experiment_expands_into_jobs(tmp_path):
    spec, jobs = sweep.load_experiment(str(experiment(tmp_path)), grid={"k": [1, 2, 5]})
    assert [j.name for j in jobs] == ["job1", "job2", "job5"]
    assert jobs[2].job_dir == tmp_path / "runs" / "job5"
    assert jobs[2].commands[1][1] == f"open('{tmp_path / 'runs' / 'job5'}/made', 'w').write('5')"
    with pytest.raises(sweep.SweepError, match="unknown param"):
        sweep.load_experiment(str(experiment(tmp_path)), params={"nope": 1})
    with pytest.raises(sweep.SweepError, match="no experiment"):
        sweep.load_experiment("no_such_experiment")
    # the committed experiments expand
    _, seeds = sweep.load_experiment("seeds", grid={"seed": [1, 2]})
    assert [j.job_dir for j in seeds] == [Path("results/cpu/seeds/seed1"), Path("results/cpu/seeds/seed2")]
    assert seeds[0].commands[0][0] == "03_train.py" and "--seed" in seeds[0].commands[0]


def run_cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "sweep.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_local_sweep_runs_skips_finished_jobs_and_names_a_failure(tmp_path):
    toml = str(experiment(tmp_path))
    first = run_cli(toml, "--concurrency", "2")
    assert first.returncode == 0, first.stdout + first.stderr
    assert "2 done, 0 skipped, 0 failed" in first.stdout
    assert (tmp_path / "runs" / "job2" / "made").read_text() == "2"
    assert '"status": "done"' in (tmp_path / "runs" / "job1" / "sweep_job1.json").read_text()
    again = run_cli(toml)
    assert "0 done, 2 skipped, 0 failed" in again.stdout
    # a changed job (other commands) is not "done"; its first command fails: named, with its log
    failed = run_cli(toml, "--set", "fail_at=2")
    assert failed.returncode == 1
    assert "failed job job2" in failed.stderr and "job2/sweep_job2.log" in failed.stderr
    assert "exited 3" in failed.stdout
    assert "1 done, 0 skipped, 1 failed" in failed.stdout  # job1 reran with its new commands
