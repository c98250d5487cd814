"""Roll the evaluated weights of every (task, model) and training seed out on the 50 development starts.

A second set of starts, drawn independently of the evaluation starts, for the seed spread.
`tables/seed_spread.md` asks whether a model's three training seeds spread further than their 50
evaluation starts allow. A second set of 50 starts rolled out with the same weights says whether
that spread, and the seeds' order, belong to the weights or to the starts drawn. This script
rolls the weights every table evaluates (`weights.pt` of seed 0 and of each seed run) out on the
development starts (rollout.START_SPLITS["dev"], the pilots' starts, which no table's choice
reads here: the records are descriptive), one batch per (task, model, seed), exactly as the
evaluated-weights study rolled its EMA weights out (scripts/weights_arms.py). Each record keeps
its weights' digest (models.weights_digest) and the evaluation numerics, so a file whose weights
are no longer the run's is recognised and rolled out again, and `scripts/seed_spread.py` reads
only files whose digest is the run's own.

Inputs:  DIR/checkpoints/<task>/<model>/weights.pt, DIR/seeds/seed<k>/checkpoints/<task>/<model>/weights.pt
Outputs: DIR/dev_starts/<task>_<model>_seed<k>.csv   one row per development start
Usage:   .venv/bin/python scripts/dev_starts.py [--run-dir results/cpu] [--task T] [--model M] [--jobs 2]
         (reproduce_all.sh runs it before seed_spread; a current file is kept, so on the committed
         weights it rolls nothing out)
"""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common import cli, paper  # noqa: E402
from common.evaluate import results  # noqa: E402
from common.io import StageError, check_choice, run_stage  # noqa: E402
from common.learn import models  # noqa: E402


def roll(run_dir: Path, task: str, model: str, seed: int) -> pd.DataFrame:
    """Roll training seed `seed`'s evaluated weights out on the development starts, unless its
    records are current (the same weights' digest, the same evaluation numerics)."""
    ckpt, net = models.load_checkpoint(
        results.weights_path(results.seed_run_dir(run_dir, seed), task, model), model, task)
    path = results.dev_starts_path(run_dir, task, model, seed)
    rows, secs = results.roll_dev_starts(path, task, lambda: models.Policy(ckpt, net),
                                         dict(task=task, model=model, seed=seed),
                                         models.weights_digest(ckpt["state_dict"]))
    done = int(results.as_bool(rows["success"]).sum())
    print(f"{path.name}: " + (f"up to date ({done}/{len(rows)})" if secs is None else
                              f"{done}/{len(rows)} development starts ({secs:.0f} s)"), flush=True)
    return rows


@dataclass
class Config:
    run_dir: Path = Path("results/cpu")
    """run directory (its seed runs under DIR/seeds/seed<k>)"""
    tasks: tuple = paper.TASKS
    """tasks to roll out"""
    models: tuple = paper.MODELS
    """models to roll out"""
    jobs: int = 2
    """tasks rolled out at once in separate 1-thread processes"""

    def __post_init__(self):
        self.run_dir = Path(self.run_dir)
        for t in self.tasks:
            check_choice("task", t, paper.TASKS)
        for m in self.models:
            check_choice("model", m, paper.MODELS)
        if self.jobs < 1:
            raise StageError(f"--jobs must be at least 1, got {self.jobs}")


REPEAT = {"tasks": "task", "models": "model"}


def main(argv=None) -> None:
    cfg = cli.parse(Config, argv, __doc__.splitlines()[0], repeat=REPEAT)
    runs = results.seed_run_dirs(cfg.run_dir)
    todo = [(t, m, s) for t in cfg.tasks for m in cfg.models
            for s in runs if results.weights_path(runs[s], t, m).exists()]
    if not todo:
        raise StageError(f"no evaluated weights under {cfg.run_dir} (03_train.py first)")
    tasks = sorted({t for t, _, _ in todo}, key=paper.TASKS.index)
    if cfg.jobs > 1 and len(tasks) > 1:  # one task per core, as 04_rollout.py does
        cli.run_per_task(__file__, {t: dataclasses.replace(cfg, tasks=(t,), jobs=1) for t in tasks},
                         "development-start rollouts", REPEAT)
        return
    torch.set_num_threads(1)
    for task, model, seed in todo:
        roll(cfg.run_dir, task, model, seed)


if __name__ == "__main__":
    run_stage(main)
