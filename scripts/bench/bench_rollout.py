"""Benchmark of the closed-loop rollouts (not a test): simulated seconds per wall second.

For each architecture (an untrained network of the paper's size: the cost does not depend on the
weights) and for 1 environment and a batch of environments, runs `common.evaluate.rollout.run_batch` (one
batched policy call per 40 ms, eq. (WAC), the 2 ms follower controller) on the wiping scene and
prints the throughput and the split between policy calls and physics.

Usage: .venv/bin/python scripts/bench/bench_rollout.py [--horizon 4] [--batch 13] [--threads 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root
from common import paper  # noqa: E402
from common.learn import models  # noqa: E402
from common.evaluate import rollout  # noqa: E402


class TimedPolicy:
    """Wraps a Policy and accumulates the wall time of its predict calls."""

    def __init__(self, policy):
        self.policy, self.window, self.seconds = policy, policy.window, 0.0

    def predict(self, states, z):
        t0 = time.perf_counter()
        out = self.policy.predict(states, z)
        self.seconds += time.perf_counter() - t0
        return out


def untrained_policy(name: str) -> models.Policy:
    args = models.default_model_args(name)
    net = models.build_model(name, **args)
    ckpt = dict(model_name=name, task="wiping", model_args=args, label_names=list(paper.DIRECTIVES["wiping"]),
                step=0, mean=torch.zeros(paper.STATE_DIM), std=torch.ones(paper.STATE_DIM))
    return models.Policy(ckpt, net)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=float, default=4.0, help="simulated seconds per rollout")
    ap.add_argument("--batch", type=int, default=13, help="environments in the batched run")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    for name in ("act_proposed", "cvae_lstm_proposed"):
        for batch in (1, a.batch):
            policy = TimedPolicy(untrained_policy(name))
            policy.predict(np.zeros((batch, paper.STATE_DIM)), np.zeros((batch, 3)))  # trace once
            policy.seconds = 0.0
            specs = [rollout.RolloutSpec(f"b{k}", "grid", 0, (0.0, 0.0, 0.0), "invlog", seed=k)
                     for k in range(batch)]
            t0 = time.perf_counter()
            rollout.run_batch("wiping", policy, specs, horizon_s=a.horizon)
            wall = time.perf_counter() - t0
            sim_s = batch * a.horizon
            print(f"{name:20s} batch {batch:3d}: {sim_s / wall:6.1f} sim-s per wall-s "
                  f"({wall:.2f} s wall; policy {policy.seconds / wall:4.0%}, physics and control "
                  f"{1 - policy.seconds / wall:4.0%})")


if __name__ == "__main__":
    main()
