"""Declared experiments (experiments/<name>.toml), run as jobs through submitit.

An experiment is data: parameters, a grid over some of them, and one job template (its run dir
and the stage commands it runs, with {placeholders}). Each grid point becomes one job: one
03_train.py (+ 04_rollout.py ...) invocation in its own run dir, with its own log. submitit runs
the jobs: its LocalExecutor on this machine (at most `concurrency` at once, default the cores), or
Slurm on a cluster (partition, GPUs, CPUs and time limit from the command line). A job that
finished is skipped on a rerun (its run dir's sweep_job.json says done for the same commands); a
failed job is named with its log. scripts/sweep.py is the command line.

    # experiments/seeds.toml
    description = "..."
    [params]                        # defaults; --set key=value overrides
    profile = "cpu"
    run_dir = "results/cpu"
    [grid]                          # one job per combination; --grid key=v1,v2 overrides
    seed = [1, 2]
    [[case]]                        # optional: listed jobs (each case x each grid point)
    variant = "a"
    flags = ["--batch-size", "32"]  # spliced into a command by the element "{*flags}"
    [[case]]                        # a case with a grid of its own: one case per combination
    variant = "b"
    grid = {batch = [32, 64], lr = [1e-4, 3e-4]}
    [job]
    name = "seed{seed}"
    run_dir = "{run_dir}/seeds/seed{seed}"
    share_data_from = "{run_dir}"   # optional: hard-link its data/ and datasets/ (same demos)
    commands = [["03_train.py", "--run-dir", "{job_dir}", "--seed", "{seed}"], ...]
"""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXPERIMENTS = ROOT / "experiments"
# In each job's run dir (two jobs may share one): sweep_<name>.json (status, commands, wall time)
# and sweep_<name>.log (the commands' output).
EXECUTORS = ("local", "slurm")


class SweepError(Exception):
    """A declared experiment that cannot be read or expanded (one line, no traceback)."""


def job_seed(job_dir: Path | str) -> int:
    """The training seed of a job folder, from the name the experiments give it ('<...>_seed<N>',
    e.g. pick_and_place_act_seed2); SweepError where the name ends in no seed."""
    m = re.search(r"seed(\d+)$", Path(job_dir).name)
    if not m:
        raise SweepError(f"{job_dir}: a job folder's name ends in seed<N>")
    return int(m.group(1))


@dataclass
class Job:
    name: str
    job_dir: Path
    commands: list[list[str]]  # argv of each stage script, relative to the repo root
    share_data_from: Path | None = None
    params: dict = field(default_factory=dict)

    @property
    def log(self) -> Path:
        return self.job_dir / f"sweep_{self.name}.log"

    @property
    def record_path(self) -> Path:
        return self.job_dir / f"sweep_{self.name}.json"

    def record(self) -> dict | None:
        return json.loads(self.record_path.read_text()) if self.record_path.exists() else None

    def is_done(self) -> bool:
        rec = self.record()
        return bool(rec) and rec.get("status") == "done" and rec.get("commands") == self.commands


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def parse_assignments(items: list[str], lists: bool = False) -> dict:
    """key=value (lists: key=v1,v2,...) from the command line, numbers parsed."""
    out = {}
    for item in items:
        if "=" not in item:
            raise SweepError(f"expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        out[key] = [_parse_value(v) for v in value.split(",") if v] if lists else _parse_value(value)
    return out


def _fill(template, values: dict):
    """Fill {placeholders}; in a list, an element "{*key}" is replaced by the list values[key]."""
    if isinstance(template, list):
        out = []
        for t in template:
            if isinstance(t, str) and t.startswith("{*") and t.endswith("}"):
                key = t[2:-1]
                if key not in values:
                    raise SweepError(f"placeholder {t} is neither a param nor a case key")
                out += [_fill(str(v), values) for v in values[key]]
            else:
                out.append(_fill(t, values))
        return out
    if isinstance(template, str):
        try:
            return template.format(**values)
        except KeyError as err:
            raise SweepError(f"placeholder {err} is neither a param nor a grid key") from None
    return template


def _case_points(case: dict, axes: dict, path: Path) -> list[dict]:
    """A [[case]] with a `grid` table of its own (key -> list of values) stands for one case per
    combination of that grid, in the order it is written (the last key varies fastest), each with
    the case's other values; a case without one stands for itself."""
    grid = case.get("grid")
    if grid is None:
        return [case]
    if not isinstance(grid, dict) or not all(isinstance(v, list) for v in grid.values()):
        raise SweepError(f"{path}: a case's grid is a table of lists (key = [v1, v2, ...])")
    fixed = {k: v for k, v in case.items() if k != "grid"}
    clash = set(grid) & (set(fixed) | set(axes))
    if clash:
        raise SweepError(f"{path}: {', '.join(sorted(clash))} both in a case's grid and in its "
                         f"values or the experiment's [grid]")
    return [{**fixed, **dict(zip(grid, combo))} for combo in itertools.product(*grid.values())]


def _check_grid_override(spec: dict, grid: dict, path: Path) -> None:
    """--grid may only replace an axis the experiment declares, with values of the same kind (whole
    numbers where it lists whole numbers): a typo would add an axis, or a job fail on `--seed a`."""
    declared = spec.get("grid", {})
    unknown = set(grid) - set(declared)
    if unknown:
        raise SweepError(f"{path}: --grid {', '.join(sorted(unknown))}: not an axis of its [grid] "
                         f"({', '.join(declared) or 'none'})")
    for key, values in grid.items():
        if not values:
            raise SweepError(f"--grid {key}: no values")
        kinds = {type(v) for v in declared[key]}
        wrong = [v for v in values if type(v) not in kinds and not (kinds == {float} and type(v) is int)]
        if wrong:
            names = "/".join(sorted(k.__name__ for k in kinds))
            raise SweepError(f"--grid {key}: {', '.join(map(repr, wrong))} is not of its axis' kind ({names})")


def load_experiment(name: str, params: dict | None = None, grid: dict | None = None,
                    folder: Path = EXPERIMENTS) -> tuple[dict, list[Job]]:
    """The experiment's spec and its jobs, with --set params and --grid lists applied."""
    path = Path(name) if name.endswith(".toml") else folder / f"{name}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise SweepError(f"no experiment {name!r} (declared: {known})")
    try:
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not valid TOML ({err})") from None
    for key in ("job",):
        if key not in spec:
            raise SweepError(f"{path}: no [{key}] table")
    base = {**spec.get("params", {}), **(params or {})}
    _check_grid_override(spec, grid or {}, path)
    axes = {**spec.get("grid", {}), **(grid or {})}
    # [[case]] tables: listed jobs, each its own values (a case's own grid: one case per point)
    cases = [point for case in spec.get("case", [{}]) for point in _case_points(case, axes, path)]
    unknown = set(params or {}) - set(spec.get("params", {})) - set(axes)
    if unknown:
        raise SweepError(f"{path}: unknown param(s) {', '.join(sorted(unknown))}")
    keys = list(axes)
    jobs = []
    for case, combo in itertools.product(cases, itertools.product(*(axes[k] for k in keys))):
        values = {**base, **case, **dict(zip(keys, combo))}
        job_dir = Path(_fill(spec["job"]["run_dir"], values))
        values["job_dir"] = str(job_dir)
        share = spec["job"].get("share_data_from")
        jobs.append(Job(name=_fill(spec["job"].get("name", "job"), values), job_dir=job_dir,
                        commands=[_fill(c, values) for c in spec["job"]["commands"]],
                        share_data_from=Path(_fill(share, values)) if share else None,
                        params=values))
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise SweepError(f"{path}: job names repeat ({names}); put a grid key into [job] name")
    return spec, jobs


def share_data(src: Path, dst: Path) -> None:
    """Hard-link src's data/ and datasets/ into dst (the same demos for another training), when
    dst has no dataset yet (a fresh clone has only the committed reference features)."""
    import fcntl
    dst.mkdir(parents=True, exist_ok=True)
    with open(dst / ".share_data.lock", "w") as lock:  # jobs sharing a run dir link it once
        fcntl.flock(lock, fcntl.LOCK_EX)
        if any((dst / "datasets").glob("*.npz")):
            return
        for sub in ("data", "datasets"):
            if not (src / sub).exists():
                raise RuntimeError(f"{src / sub} missing: run the main pipeline's stages 01-02 first")
            shutil.rmtree(dst / sub, ignore_errors=True)
            shutil.copytree(src / sub, dst / sub, copy_function=os.link)


def run_job(job: Job, python: str, root: str) -> dict:
    """What one submitit job does: run its commands in order (stdout and stderr to its log),
    then write its record. Raises on the first failing command, naming it and the log."""
    os.chdir(root)  # job paths are relative to the repository root
    job.job_dir.mkdir(parents=True, exist_ok=True)
    if job.share_data_from is not None:
        share_data(job.share_data_from, job.job_dir)
    rec = {"name": job.name, "status": "running", "commands": job.commands, "log": str(job.log)}
    job.record_path.write_text(json.dumps(rec, indent=1))
    t0 = time.time()
    env = {**os.environ, "PYTHONPATH": root}
    with open(job.log, "a") as log:
        for cmd in job.commands:
            log.write(f"+ {' '.join(cmd)}\n")
            log.flush()
            rc = subprocess.call([python, *cmd], cwd=root, stdout=log, stderr=subprocess.STDOUT, env=env)
            if rc != 0:
                rec.update(status="failed", failed_command=cmd, returncode=rc, wall_s=time.time() - t0)
                job.record_path.write_text(json.dumps(rec, indent=1))
                raise RuntimeError(f"{job.name}: {' '.join(cmd)} exited {rc}; log: {job.log}")
    rec.update(status="done", wall_s=time.time() - t0)
    job.record_path.write_text(json.dumps(rec, indent=1))
    return rec


def make_executor(kind: str, folder: Path, timeout_min: int, partition: str | None = None,
                  gpus: int = 0, cpus: int = 1, array_parallelism: int = 64):
    """submitit's LocalExecutor (kind 'local') or SlurmExecutor ('slurm') with our parameters."""
    import submitit
    if kind not in EXECUTORS:
        raise SweepError(f"unknown executor {kind!r}; valid: {', '.join(EXECUTORS)}")
    if kind == "local":
        ex = submitit.LocalExecutor(folder=folder)
        ex.update_parameters(timeout_min=timeout_min, gpus_per_node=gpus)
    else:
        ex = submitit.AutoExecutor(folder=folder, cluster="slurm")
        extra = {"slurm_partition": partition} if partition else {}
        ex.update_parameters(timeout_min=timeout_min, gpus_per_node=gpus, cpus_per_task=cpus,
                             slurm_array_parallelism=array_parallelism, **extra)
    return ex


def run_sweep(jobs: list[Job], executor, concurrency: int, python: str = sys.executable,
              root: Path = ROOT, poll_s: float = 2.0, echo=print) -> dict[str, list[Job]]:
    """Submit the jobs that are not done, at most `concurrency` at a time (local; Slurm queues
    them itself), wait for all; returns {'done': [...], 'skipped': [...], 'failed': [...]}."""
    if concurrency < 1:
        raise SweepError(f"run_sweep: concurrency must be >= 1, got {concurrency}")
    out = {"done": [], "skipped": [], "failed": []}
    todo = []
    for job in jobs:
        if job.is_done():
            echo(f"sweep: {job.name}: done before, skipped ({job.record_path})")
            out["skipped"].append(job)
        else:
            todo.append(job)
    running: list = []

    def reap(block: bool) -> None:
        while running:
            for pair in list(running):
                j, sj = pair
                if sj.done():
                    running.remove(pair)
                    try:
                        sj.result()
                        echo(f"sweep: {j.name}: done ({j.log})")
                        out["done"].append(j)
                    except Exception as err:  # the job's record names its failing command
                        rec = j.record() or {}
                        why = (f"{' '.join(rec['failed_command'])} exited {rec['returncode']}"
                               if rec.get("status") == "failed" else
                               (str(err).strip().splitlines() or [type(err).__name__])[0])
                        echo(f"sweep: {j.name}: FAILED ({why}); log: {j.log}")
                        out["failed"].append(j)
            if not block or len(running) < concurrency:
                return
            time.sleep(poll_s)

    for job in todo:
        while len(running) >= concurrency:
            reap(block=True)
        echo(f"sweep: {job.name}: submitted -> {job.job_dir}")
        running.append((job, executor.submit(run_job, job, python, str(root))))
    while running:
        reap(block=False)
        if running:
            time.sleep(poll_s)
    return out
