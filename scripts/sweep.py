"""Run a declared experiment (experiments/<name>.toml) as jobs through submitit.

Each job is one 03_train.py (+ 04_rollout.py) invocation with its own run dir and log
(common/sweep.py). Locally (--executor local, submitit's LocalExecutor) at most --concurrency jobs
run at once, by default one per core; on a cluster (--executor slurm) Slurm queues them with the
partition, GPUs, CPUs and time limit given here. Finished jobs are skipped on a rerun; failed
jobs are named with their log, and the sweep exits 1.

Usage:
  python scripts/sweep.py seeds --set run_dir=results/cpu --grid seed=1,2
  python scripts/sweep.py seeds --executor slurm --partition gpu --gpus 1 --time-min 600
  python scripts/sweep.py --list
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import sweep  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiment", nargs="?", help="name of experiments/<name>.toml (or a path)")
    ap.add_argument("--list", action="store_true", help="list the declared experiments")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="override params")
    ap.add_argument("--grid", nargs="*", default=[], metavar="KEY=V1,V2", help="override grid axes")
    ap.add_argument("--executor", choices=sweep.EXECUTORS, default="local")
    ap.add_argument("--concurrency", type=int, default=0,
                    help="jobs at once (local; 0 = the machine's cores)")
    ap.add_argument("--partition", default=None, help="Slurm partition")
    ap.add_argument("--gpus", type=int, default=0, help="GPUs per job (Slurm; local: visible GPUs)")
    ap.add_argument("--cpus", type=int, default=1, help="CPUs per job (Slurm)")
    ap.add_argument("--time-min", type=int, default=240, help="time limit per job, minutes")
    ap.add_argument("--dry-run", action="store_true", help="print the jobs and their commands only")
    ap.add_argument("--only", nargs="*", default=[], metavar="GLOB",
                    help="run only the jobs whose names match one of these patterns (fnmatch)")
    args = ap.parse_args(argv)
    try:
        for flag, value, lowest in (("--concurrency", args.concurrency, 0), ("--gpus", args.gpus, 0),
                                    ("--cpus", args.cpus, 1), ("--time-min", args.time_min, 1)):
            if value < lowest:
                raise sweep.SweepError(f"{flag} must be >= {lowest}"
                                       f"{' (0: every core of the machine)' if flag == '--concurrency' else ''}, got {value}")
        if args.list or not args.experiment:
            for p in sorted(sweep.EXPERIMENTS.glob("*.toml")):
                spec, jobs = sweep.load_experiment(p.stem)
                print(f"{p.stem}: {len(jobs)} jobs by default. {spec.get('description', '')}")
            return 0
        spec, jobs = sweep.load_experiment(args.experiment, sweep.parse_assignments(args.set),
                                           sweep.parse_assignments(args.grid, lists=True))
        if args.only:
            jobs = [j for j in jobs if any(fnmatch.fnmatchcase(j.name, g) for g in args.only)]
            if not jobs:
                raise sweep.SweepError(f"no job of {args.experiment} matches --only {' '.join(args.only)}")
        if args.dry_run:
            for j in jobs:
                print(f"{j.name}: {j.job_dir}" + (" (done)" if j.is_done() else ""))
                for c in j.commands:
                    print("   ", " ".join(c))
            return 0
        folder = ROOT / "runs" / "sweeps" / Path(args.experiment).stem  # submitit's files (not committed)
        executor = sweep.make_executor(args.executor, folder, args.time_min, args.partition,
                                       args.gpus, args.cpus)
        concurrency = args.concurrency or (os.cpu_count() or 1 if args.executor == "local" else len(jobs))
        print(f"sweep {args.experiment}: {len(jobs)} jobs, {args.executor} executor, "
              f"{concurrency} at once")
        out = sweep.run_sweep(jobs, executor, concurrency)
    except sweep.SweepError as err:
        print(f"sweep: {err}", file=sys.stderr)
        return 2
    print(f"sweep {args.experiment}: {len(out['done'])} done, {len(out['skipped'])} skipped, "
          f"{len(out['failed'])} failed")
    for j in out["failed"]:
        print(f"sweep: failed job {j.name}: see {j.log}", file=sys.stderr)
    return 1 if out["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
