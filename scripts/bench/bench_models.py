"""Benchmark of the four policies (not a test): training throughput and inference latency on CPU.

Prints, for ACT and CVAE-LSTM at the paper's sizes:
  * training samples/s at batch 256 (forward, backward, clip, Adam) with 1 and 2 threads, and the
    LSTM under bf16 autocast;
  * the cost of gathering a batch of windows: WindowDataset.windows (numpy fancy-index + normalise
    every step) vs one gather from a pre-normalised torch tensor (what 03_train.py does);
  * batch-1 and batch-13 Policy.predict latency, eager vs traced, 1 vs 2 threads, mkldnn on/off;
  * with --profile, the top ops of one training step (torch.profiler).
With --concurrent N it runs N copies of the 1-thread training measurement at the same time (the
"two tasks in parallel processes" option of the cpu profile) and prints each one's samples/s.

Usage: .venv/bin/python scripts/bench/bench_models.py [--steps 4] [--profile] [--concurrent 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root
from common import paper  # noqa: E402
from common.learn import models  # noqa: E402
from common.learn.dataset import WindowDataset  # noqa: E402


def synthetic_dataset(n_rows=16_000, n_windows=15_000) -> WindowDataset:
    rng = np.random.default_rng(0)
    states = rng.normal(size=(n_rows, paper.STATE_DIM)).astype(np.float32)
    starts = rng.integers(0, n_rows - paper.WINDOW, n_windows).astype(np.int64)
    return WindowDataset(task="wiping", states=states, starts=starts,
                         episode=np.zeros(n_windows, np.int64),
                         labels=rng.choice(paper.WEAK_LABEL_LEVELS, (n_windows, 2)).astype(np.float32),
                         is_train=np.ones(n_windows, bool), mean=states.mean(0), std=states.std(0),
                         label_names=paper.DIRECTIVES["wiping"], window=paper.WINDOW, stride=1)


def train_rate(name: str, threads: int, steps: int, bf16: bool = False) -> float:
    """Samples/s of full training steps at batch 256 (after one warm-up step)."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    net = models.build_model(name).train()
    opt = torch.optim.Adam(net.parameters(), lr=paper.LEARNING_RATE, betas=paper.ADAM_BETAS)
    A = torch.randn(paper.BATCH_SIZE, paper.WINDOW, paper.STATE_DIM)
    y = torch.full((paper.BATCH_SIZE, 2), 0.5)
    weights = paper.LOSS_WEIGHTS["wiping"][name]
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = models.compute_losses(net, A, y, weights)["total"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), paper.GRAD_CLIP_NORM)
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return paper.BATCH_SIZE / float(np.median(times))


def gather_cost(repeats: int = 20) -> tuple[float, float]:
    ds = synthetic_dataset()
    rng = np.random.default_rng(0)
    idx = [rng.integers(0, len(ds), paper.BATCH_SIZE) for _ in range(repeats)]
    t0 = time.perf_counter()
    for i in idx:
        torch.from_numpy(ds.windows(i))
    numpy_ms = (time.perf_counter() - t0) / repeats * 1e3
    states = torch.from_numpy(ds.normalize(ds.states))
    starts = torch.from_numpy(ds.starts)
    offsets = torch.arange(ds.window)
    states[starts[torch.from_numpy(idx[0])][:, None] + offsets]  # warm-up
    t0 = time.perf_counter()
    for i in idx:
        flat = (starts[torch.from_numpy(i)][:, None] + offsets).view(-1)
        states.index_select(0, flat).view(len(i), ds.window, -1)
    torch_ms = (time.perf_counter() - t0) / repeats * 1e3
    return numpy_ms, torch_ms


def latency(policy: models.Policy, batch: int, repeats: int = 200) -> float:
    """Median ms per Policy.predict call."""
    rng = np.random.default_rng(0)
    s = rng.normal(size=(batch, paper.STATE_DIM)).astype(np.float32)
    z = np.zeros((batch, paper.LATENT_DIM), np.float32)
    for _ in range(10):
        policy.predict(s, z)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy.predict(s, z)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def make_policy(name: str, folder: Path, trace: bool) -> models.Policy:
    torch.manual_seed(0)
    net = models.build_model(name)
    ckpt = dict(format=models.CHECKPOINT_FORMAT, model_name=name, task="wiping",
                model_args=models.default_model_args(name), state_dict=net.state_dict(),
                config={}, mean=torch.zeros(paper.STATE_DIM), std=torch.ones(paper.STATE_DIM),
                label_names=list(paper.DIRECTIVES["wiping"]), seed=0, git_revision="bench",
                step=0, budget=0)
    path = models.save_checkpoint(folder / f"{name}.pt", ckpt)
    return models.load_policy(path, trace=trace)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4, help="timed training steps per setting")
    ap.add_argument("--profile", action="store_true", help="print torch.profiler top ops of a step")
    ap.add_argument("--concurrent", type=int, default=0, help="run N 1-thread trainings at once")
    ap.add_argument("--only-train", default="", help="(internal) one training measurement: name")
    ap.add_argument("--threads", type=int, default=1, help="(internal) threads for --only-train")
    ap.add_argument("--bf16", action="store_true", help="(internal) bf16 for --only-train")
    args = ap.parse_args()

    if args.only_train:
        print(f"{train_rate(args.only_train, args.threads, args.steps, args.bf16):.1f}")
        return
    if args.concurrent:
        for name, bf16 in (("act", False), ("cvae_lstm", False)):
            cmd = [sys.executable, __file__, "--only-train", name, "--threads", "1",
                   "--steps", str(args.steps)] + (["--bf16"] if bf16 else [])
            procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
                     for _ in range(args.concurrent)]
            rates = [float(p.communicate()[0].strip()) for p in procs]
            print(f"train {name:10s} {args.concurrent} concurrent 1-thread processes"
                  f"{' bf16' if bf16 else ''}: " + ", ".join(f"{r:.0f}" for r in rates)
                  + f" samples/s (sum {sum(rates):.0f})")
        return

    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads available, "
          f"mkldnn {torch.backends.mkldnn.is_available()}")
    numpy_ms, torch_ms = gather_cost()
    print(f"batch gather (256 windows): WindowDataset.windows {numpy_ms:.2f} ms, "
          f"pre-normalised torch gather {torch_ms:.2f} ms")
    for name in ("act", "cvae_lstm"):
        for threads in (1, 2):
            for bf16 in ((False, True) if name == "cvae_lstm" else (False,)):
                try:
                    rate = train_rate(name, threads, args.steps, bf16)
                except RuntimeError as err:
                    print(f"train {name:10s} threads={threads} bf16 : unavailable "
                          f"({str(err).splitlines()[0][:60]})")
                    continue
                print(f"train {name:10s} threads={threads}{' bf16' if bf16 else '     '}: "
                      f"{rate:6.0f} samples/s = {paper.BATCH_SIZE / rate:.3f} s/step")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("act", "cvae_lstm"):
            for trace in (False, True):
                policy = make_policy(name, Path(tmp), trace)
                for threads in (1, 2):
                    torch.set_num_threads(threads)
                    for mkldnn in (True, False):
                        torch.backends.mkldnn.enabled = mkldnn
                        b1, b13 = latency(policy, 1), latency(policy, 13, 100)
                        print(f"predict {name:10s} {'traced' if trace else 'eager '} "
                              f"threads={threads} mkldnn={'on ' if mkldnn else 'off'}: "
                              f"batch 1 {b1:.2f} ms, batch 13 {b13:.2f} ms "
                              f"({b13 / 13:.2f} ms/env)")
                    torch.backends.mkldnn.enabled = True
    if args.profile:
        from torch.profiler import ProfilerActivity, profile
        torch.set_num_threads(2)
        for name in ("act", "cvae_lstm"):
            train_rate(name, 2, 1)
            with profile(activities=[ProfilerActivity.CPU]) as prof:
                train_rate(name, 2, 1)
            print(f"--- profile of 2 training steps, {name}")
            print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))


if __name__ == "__main__":
    main()
