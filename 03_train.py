"""Stage 3: train ACT, ACT (Proposed), CVAE-LSTM and CVAE-LSTM (Proposed) on the window datasets.

Loss: eq. (loss) alpha L_rec + beta L_kl (+ gamma L_modi), weights from Table "Loss function
weights"; Adam, lr, clip and batch from Table "Training parameters" (all via common/paper.py).

Inputs:  DIR/datasets/<task>.npz                       (02_label.py; common.dataset.load_dataset)
Outputs: DIR/checkpoints/<task>/<model>/model.pt       self-describing checkpoint (weights, model
                                                       args, config, mean/std, label names, seed,
                                                       git revision, step, optimizer + RNG states)
         DIR/checkpoints/<task>/<model>/log.jsonl      train/val loss terms every log_every steps
         DIR/checkpoints/<task>/<model>/curves.png     learning curves
         DIR/checkpoints/<task>/<model>/latents.png    proposed only: mu_s on val windows per label
         DIR/checkpoints/<task>/<model>/latents.json   proposed only: per-level mean/std, Spearman

Usage:   .venv/bin/python 03_train.py --profile cpu [--task wiping] [--model act] [--resume]
         .venv/bin/python 03_train.py --profile smoke --run-dir /tmp/run
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from common import models, paper
from common.dataset import WindowDataset, dataset_path, load_dataset
from common.io import (PROFILES, StageError, default_run_dir, ensure_writable_dir, git_revision,
                       run_stage, save_figure, write_json, write_text)

# Gradient-step budgets of the `cpu` profile, per architecture. Measured with
# scripts/bench_models.py on this 2-core machine (torch 2.13 CPU, batch 256, machine shared with
# other work, so +-20%), s per training step:
#                       1 thread   2 threads   2 concurrent 1-thread processes (each / aggregate)
#   ACT (dropout 0.1)   0.89       0.68        0.99 / 515 samples/s (vs 378 at 2 threads)
#   ACT (dropout 0)     ~0.55                  ~0.6  (dropout's mask generation was 46% of a step)
#   CVAE-LSTM (fp32)    2.93       1.62        3.06 / 166 samples/s (vs 158 at 2 threads)
# bf16 autocast is not available for the LSTM here: this CPU has no AVX512-BF16, oneDNN refuses
# the bf16 LSTM primitive and the non-oneDNN path is 30x slower, so everything trains in fp32.
# The LSTM step is compute-bound (95% in oneDNN's LSTM forward/backward, ~80 GFLOP/s on one core).
# So the two tasks train in parallel, one process each with 1 thread (`jobs`), and per task
#   2 x 1400 ACT steps x 0.6 s + 2 x 280 LSTM steps x 3.06 s = 1680 + 1714 s = 57 min, plus about
#   2 min of validation and checkpoints: all eight trainings in about 60 min wall (the cap).
# That is ~40 epochs (ACT) and ~8 epochs (LSTM) of ~8.9k training windows: far below the paper's
# 5000 / 1000 epochs, the main reason our models are weaker than the paper's (README).
CPU_STEPS = {"act": 1400, "cvae_lstm": 280}
# Choice: the paper gives no dropout for ACT; the `paper` profile keeps the original ACT's 0.1.
# The `cpu` and `smoke` profiles train far too few epochs to overfit, and dropout's random masks
# cost 40% of an ACT step on this CPU, so they train ACT without dropout.
CPU_ACT_DROPOUT = 0.0
SMOKE_STEPS = 2
SMOKE_BATCH = 16  # the smoke profile checks plumbing only; a paper-size batch would cost minutes
SMOKE_VAL_WINDOWS = 64


@dataclass
class TrainConfig:
    """Configuration of 03_train.py (every field is a CLI flag)."""

    run_dir: str = ""
    """run directory (default results/<profile>)"""
    profile: str = "cpu"
    """smoke (a few steps), cpu (a step budget for 2 cores), paper (the paper's epochs)"""
    task: str = ""
    """one of paper.TASKS; empty = all"""
    model: str = ""
    """one of paper.MODELS; empty = all"""
    seed: int = 0
    """seed of weights, reparameterisation noise, dropout and batch sampling"""
    resume: bool = False
    """continue from the last saved checkpoint (bit-identical to an uninterrupted run)"""
    force: bool = False
    """retrain even when a finished checkpoint exists"""
    steps: int = 0
    """override the profile's gradient-step budget (0 = profile default)"""
    device: str = "auto"
    """cpu, cuda, or auto (cuda if available)"""
    threads: int = 2
    """torch CPU threads"""
    batch_size: int = paper.BATCH_SIZE
    """windows per gradient step (Table "Training parameters")"""
    lr: float = paper.LEARNING_RATE
    """Adam learning rate (Table "Training parameters")"""
    grad_clip: float = paper.GRAD_CLIP_NORM
    """max global gradient norm (Table "Training parameters")"""
    log_every: int = 0
    """steps between train-loss rows in log.jsonl (0 = budget/50, at least 1)"""
    val_every: int = 0
    """steps between validation passes (0 = budget/10, at least 1)"""
    save_every: int = 0
    """steps between checkpoints (0 = budget/5, at least 1); always saved at the end"""
    val_windows: int = 1024
    """validation windows per pass (evenly spaced subset of the val split; 0 = all)"""
    stop_at: int = 0
    """stop (with a saved, unfinished checkpoint) once this step is reached; 0 = run to budget"""
    jobs: int = 0
    """tasks trained at once in separate 1-thread processes (0 = 2 on CPU for cpu/paper, else 1)"""
    bar_position: int = 0
    """tqdm bar row (set for the per-task child processes)"""


def step_budget(cfg: TrainConfig, model_name: str, n_train: int) -> int:
    arch = models.MODEL_ARCH[model_name]
    if cfg.steps > 0:
        return cfg.steps
    if cfg.profile == "smoke":
        return SMOKE_STEPS
    if cfg.profile == "cpu":
        return CPU_STEPS[arch]
    # paper: one epoch = one pass over the train windows in full batches (last partial dropped)
    return paper.EPOCHS[arch] * max(1, n_train // cfg.batch_size)


def every(value: int, budget: int, fraction: int) -> int:
    return value if value > 0 else max(1, budget // fraction)


class BatchSampler:
    """Epoch-wise shuffled batches driven by a saved torch.Generator (exact resume)."""

    def __init__(self, n: int, batch_size: int, seed: int):
        self.n, self.batch_size = n, min(batch_size, n)
        self.per_epoch = max(1, n // self.batch_size)
        self.gen = torch.Generator().manual_seed(seed)
        self.perm = torch.arange(n)

    def batch(self, step: int) -> torch.Tensor:
        pos = step % self.per_epoch
        if pos == 0:
            self.perm = torch.randperm(self.n, generator=self.gen)
        return self.perm[pos * self.batch_size:(pos + 1) * self.batch_size]

    def state(self) -> dict:
        return dict(gen=self.gen.get_state(), perm=self.perm.clone())

    def load(self, state: dict) -> None:
        self.gen.set_state(state["gen"])
        self.perm = state["perm"].clone()


class Windows:
    """All windows of one split as one pre-normalised tensor gather (no per-step numpy copies)."""

    def __init__(self, ds: WindowDataset, idx: np.ndarray, device: torch.device):
        self.states = torch.from_numpy(ds.normalize(ds.states)).to(device)  # (N, 24)
        self.starts = torch.from_numpy(ds.starts[idx]).to(device)  # (M,)
        self.labels = torch.from_numpy(ds.labels[idx]).to(device)  # (M, 2)
        self.offsets = torch.arange(ds.window, device=device)  # (W,)

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def get(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rows = rows.to(self.starts.device)
        # index_select on flat row ids: 2x faster than advanced indexing with a (B, W) index
        flat = (self.starts[rows, None] + self.offsets).view(-1)  # (B*W,)
        windows = self.states.index_select(0, flat).view(rows.shape[0], -1, self.states.shape[1])
        return windows, self.labels[rows]  # (B, W, 24), (B, 2)


def numpy_rng_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return dict(name=name, keys=torch.from_numpy(keys.astype(np.int64)), pos=int(pos),
                has_gauss=int(has_gauss), cached=float(cached))


def set_numpy_rng_state(state: dict) -> None:
    np.random.set_state((state["name"], state["keys"].numpy().astype(np.uint32), state["pos"],
                         state["has_gauss"], state["cached"]))


@torch.no_grad()
def validate(net, val: Windows, weights, batch_size: int, autocast: bool) -> dict:
    """Deterministic pass (eval mode: no dropout, z = mu) over the validation windows."""
    net.eval()
    sums, mus = {}, []
    for start in range(0, len(val), batch_size):
        A, y = val.get(torch.arange(start, min(start + batch_size, len(val))))
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            terms = models.compute_losses(net, A, y, weights)
        for k, v in terms.items():
            if k != "mu":
                sums[k] = sums.get(k, 0.0) + float(v) * A.shape[0]
        mus.append(terms["mu"].float().cpu())
    net.train()
    out = {k: v / len(val) for k, v in sums.items()}
    out["_mu"] = torch.cat(mus).numpy()
    return out


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman rank correlation with average ranks for ties (labels have 3 levels)."""
    def ranks(a):
        order = np.argsort(a, kind="stable")
        r = np.empty(len(a))
        r[order] = np.arange(len(a))
        for v in np.unique(a):  # average ties
            r[a == v] = r[a == v].mean()
        return r
    rx, ry = ranks(x), ranks(y)
    if rx.std() == 0 or ry.std() == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def write_latents(out_dir: Path, mu: np.ndarray, labels: np.ndarray, names) -> dict:
    """latents.png (mu_s per label level, box + strip) and latents.json (per-level stats, Spearman)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    summary = {}
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    jitter = np.random.default_rng(0)  # plotting only; not part of training randomness
    for s, name in enumerate(names):
        ax = axes[0, s]
        levels = [lv for lv in paper.WEAK_LABEL_LEVELS if np.any(labels[:, s] == lv)]
        groups = [mu[labels[:, s] == lv, s] for lv in levels]
        per_level = {f"{lv:.1f}": dict(mean=float(g.mean()), std=float(g.std()), n=int(g.size))
                     for lv, g in zip(levels, groups)}
        rho = spearman(mu[:, s], labels[:, s])
        summary[f"z{s + 1}"] = dict(directive=name, spearman=rho, per_level=per_level)
        ax.boxplot(groups, positions=range(len(levels)), widths=0.5, showfliers=False)
        for i, g in enumerate(groups):
            pick = g[jitter.choice(g.size, min(g.size, 300), replace=False)] if g.size else g
            ax.plot(i + jitter.uniform(-0.15, 0.15, pick.size), pick, ".", alpha=0.3, ms=3)
        ax.set_xticks(range(len(levels)),
                      [f"{paper.LEVEL_NAMES.get(name, ('0', '.5', '1'))[paper.WEAK_LABEL_LEVELS.index(lv)]}"
                       f"\n(y={lv})" for lv in levels])
        ax.set_ylabel(f"mu of z{s + 1} (val windows)")
        ax.set_title(f"z{s + 1} <-> {name}: Spearman {rho:.2f}")
    save_figure(out_dir / "latents.png", fig)
    write_json(out_dir / "latents.json", summary)
    return summary


def write_curves(out_dir: Path, rows: list[dict], title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    keys = [k for k in ("total", "rec", "kl", "modi") if any(k in r for r in rows)]
    fig, axes = plt.subplots(1, len(keys), figsize=(3.6 * len(keys), 3.2), squeeze=False)
    for ax, k in zip(axes[0], keys):
        for split, style in (("train", "-"), ("val", "o-")):
            pts = [(r["step"], r[k]) for r in rows if r["split"] == split and k in r]
            if pts:
                ax.plot(*zip(*pts), style, ms=3, label=split)
        ax.set_title(k)
        ax.set_xlabel("step")
        if k in ("total", "rec"):
            ax.set_yscale("log")
        ax.legend()
    fig.suptitle(title)
    save_figure(out_dir / "curves.png", fig)


def train_one(cfg: TrainConfig, ds: WindowDataset, model_name: str, device: torch.device) -> dict:
    """Train (or resume / skip) one (task, model); returns the summary."""
    task = ds.task
    out_dir = ensure_writable_dir(Path(cfg.run_dir) / "checkpoints" / task / model_name)
    ckpt_path = out_dir / "model.pt"
    train_idx, val_idx = ds.split(True), ds.split(False)
    if len(train_idx) == 0:
        raise StageError(f"{task}: dataset has no training windows")
    if len(val_idx) == 0:
        val_idx = train_idx  # tiny smoke datasets: validate on train windows, said in the log
    n_val = min(cfg.val_windows, SMOKE_VAL_WINDOWS) if cfg.profile == "smoke" else cfg.val_windows
    if n_val and len(val_idx) > n_val:
        val_idx = val_idx[np.linspace(0, len(val_idx) - 1, n_val).astype(np.int64)]
    budget = step_budget(cfg, model_name, len(train_idx))
    log_every, val_every = every(cfg.log_every, budget, 50), every(cfg.val_every, budget, 10)
    save_every = every(cfg.save_every, budget, 5)
    weights = paper.LOSS_WEIGHTS[task][model_name]
    autocast = False  # bf16 measured unusable for the LSTM on this CPU (see CPU_STEPS)

    if ckpt_path.exists() and not cfg.force:
        ckpt, _ = models.load_checkpoint(ckpt_path, model_name, task)
        if ckpt["step"] >= ckpt["budget"] and ckpt["budget"] == budget:
            print(f"{task}/{model_name}: finished checkpoint (step {ckpt['step']}) exists, "
                  f"skipping (--force to retrain)")
            return dict(task=task, model=model_name, skipped=True)
        if not cfg.resume and ckpt["step"] < ckpt["budget"]:
            raise StageError(f"{ckpt_path} is unfinished (step {ckpt['step']}/{ckpt['budget']}); "
                             f"pass --resume to continue or --force to restart")
        if ckpt["budget"] != budget and not cfg.resume:
            print(f"{task}/{model_name}: checkpoint budget {ckpt['budget']} != {budget}, retraining")

    # One seed per run drives everything: weights, dropout + eps (global torch RNG), batches.
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    margs = models.default_model_args(model_name)
    if cfg.profile != "paper" and "dropout" in margs:
        margs["dropout"] = CPU_ACT_DROPOUT
    net = models.build_model(model_name, **margs).to(device).train()
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=paper.ADAM_BETAS)
    train, val = Windows(ds, train_idx, device), Windows(ds, val_idx, device)
    sampler = BatchSampler(len(train), cfg.batch_size, cfg.seed + 1)
    step, rows = 0, []
    if cfg.resume and ckpt_path.exists() and not cfg.force:
        ckpt, net = models.load_checkpoint(ckpt_path, model_name, task, device=str(device))
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=paper.ADAM_BETAS)
        opt.load_state_dict(ckpt["optimizer"])
        torch.set_rng_state(ckpt["rng"]["torch"])
        set_numpy_rng_state(ckpt["rng"]["numpy"])
        sampler.load(ckpt["rng"]["data"])
        step = int(ckpt["step"])
        if (out_dir / "log.jsonl").exists():
            rows = [r for r in map(json.loads, (out_dir / "log.jsonl").read_text().splitlines())
                    if r["step"] <= step]
        print(f"{task}/{model_name}: resuming at step {step}/{budget}")

    revision = git_revision()  # once per run: it spawns two git processes

    def save() -> None:
        ckpt = dict(format=models.CHECKPOINT_FORMAT, model_name=model_name, task=task,
                    model_args=margs, state_dict=net.state_dict(), config=dataclasses.asdict(cfg),
                    mean=torch.from_numpy(ds.mean.copy()), std=torch.from_numpy(ds.std.copy()),
                    label_names=list(ds.label_names), seed=cfg.seed, git_revision=revision,
                    step=step, budget=budget, loss_weights=list(weights), bf16_autocast=autocast,
                    dataset_meta=json.dumps(ds.meta, sort_keys=True, default=str),
                    optimizer=opt.state_dict(),
                    rng=dict(torch=torch.get_rng_state(), numpy=numpy_rng_state(),
                             data=sampler.state()))
        models.save_checkpoint(ckpt_path, ckpt)
        write_text(out_dir / "log.jsonl", "".join(json.dumps(r) + "\n" for r in rows))

    bar = tqdm(total=budget, initial=step, desc=f"{task}/{model_name}", leave=False,
               position=cfg.bar_position, disable=not sys.stderr.isatty())
    acc, n_acc, t_start, start_step, last_val = {}, 0, time.perf_counter(), step, {}
    stop = min(budget, cfg.stop_at) if cfg.stop_at > 0 else budget
    while step < stop:
        A, y = train.get(sampler.batch(step))
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            terms = models.compute_losses(net, A, y, weights)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        step += 1
        for k, v in terms.items():
            if k != "mu":
                acc[k] = acc.get(k, 0.0) + float(v.detach())
        n_acc += 1
        bar.update(1)
        bar.set_postfix({k: f"{v / n_acc:.3g}" for k, v in acc.items()})
        if step % log_every == 0 or step == budget:
            rows.append(dict(step=step, split="train", **{k: v / n_acc for k, v in acc.items()}))
            acc, n_acc = {}, 0
        if step % val_every == 0 or step == budget:
            last_val = validate(net, val, weights, cfg.batch_size, autocast)
            rows.append(dict(step=step, split="val",
                             **{k: v for k, v in last_val.items() if k != "_mu"}))
        if step % save_every == 0 or step == stop:
            save()
    bar.close()
    elapsed = time.perf_counter() - t_start
    if not last_val:  # resumed a finished run with --resume: nothing trained, still summarise
        last_val = validate(net, val, weights, cfg.batch_size, autocast)
    if rows:
        write_curves(out_dir, rows, f"{paper.MODEL_LABELS[model_name]} - {task}")
    summary = dict(task=task, model=model_name, steps=step, budget=budget,
                   samples_per_s=(step - start_step) * cfg.batch_size / max(elapsed, 1e-9),
                   train={k: v for k, v in rows[-2].items() if k not in ("step", "split")}
                   if len(rows) >= 2 else {},
                   val={k: v for k, v in last_val.items() if k != "_mu"})
    if net.n_constrained:
        summary["latents"] = write_latents(out_dir, last_val["_mu"], val.labels.cpu().numpy(),
                                           ds.label_names)
    fmt = lambda d: " ".join(f"{k}={v:.4g}" for k, v in d.items())  # noqa: E731
    print(f"{task}/{model_name}: {step} steps ({step - start_step} now, "
          f"{summary['samples_per_s']:.0f} samples/s) train[{fmt(summary['train'])}] "
          f"val[{fmt(summary['val'])}]")
    return summary


def main(cfg: TrainConfig) -> None:
    if cfg.profile not in PROFILES:
        raise StageError(f"unknown profile {cfg.profile!r}; expected one of {', '.join(PROFILES)}")
    tasks = [cfg.task] if cfg.task else list(paper.TASKS)
    names = [cfg.model] if cfg.model else list(paper.MODELS)
    for t in tasks:
        if t not in paper.TASKS:
            raise StageError(f"unknown task {t!r}; expected one of {', '.join(paper.TASKS)}")
    for m in names:
        if m not in paper.MODELS:
            raise StageError(f"unknown model {m!r}; expected one of {', '.join(paper.MODELS)}")
    cfg.run_dir = str(cfg.run_dir or default_run_dir(cfg.profile))
    if cfg.profile == "smoke" and cfg.batch_size == paper.BATCH_SIZE:
        cfg.batch_size = SMOKE_BATCH
    if cfg.device == "auto":
        cfg.device = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(cfg.device)
    jobs = cfg.jobs or (2 if device.type == "cpu" and cfg.profile != "smoke" else 1)
    t0 = time.perf_counter()
    if jobs > 1 and len(tasks) > 1:
        # One process per task, 1 thread each: 1.1-1.4x the aggregate rate of one 2-thread
        # process on 2 cores (CPU_STEPS). Each child prints its own summary lines.
        for task in tasks:  # fail fast on a missing dataset before starting anything
            load_dataset(dataset_path(Path(cfg.run_dir), task))
        procs = []
        for i, task in enumerate(tasks):
            child = dataclasses.replace(cfg, task=task, jobs=1, threads=1, bar_position=i)
            procs.append(subprocess.Popen([sys.executable, str(Path(__file__).resolve())]
                                          + to_argv(child)))
        codes = [p.wait() for p in procs]
        if any(codes):
            raise StageError(f"training failed for task(s) "
                             f"{[t for t, c in zip(tasks, codes) if c]} (see messages above)")
        print(f"03_train: {len(tasks)} tasks x {len(names)} models in "
              f"{time.perf_counter() - t0:.0f} s -> {Path(cfg.run_dir) / 'checkpoints'}")
        return
    torch.set_num_threads(max(1, cfg.threads))
    done = []
    for task in tasks:
        ds = load_dataset(dataset_path(Path(cfg.run_dir), task))
        if ds.task != task:
            raise StageError(f"{dataset_path(Path(cfg.run_dir), task)} holds task {ds.task!r}")
        for name in names:
            done.append(train_one(cfg, ds, name, device))
    trained = [d for d in done if not d.get("skipped")]
    print(f"03_train: {len(trained)} trained, {len(done) - len(trained)} skipped in "
          f"{time.perf_counter() - t0:.0f} s -> {Path(cfg.run_dir) / 'checkpoints'}")


def to_argv(cfg: TrainConfig) -> list[str]:
    """The CLI flags that reproduce `cfg` (for the per-task child processes)."""
    argv = []
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            argv += [flag] if value else []
        else:
            argv += [flag, str(value)]
    return argv


def field_help() -> dict[str, str]:
    """Each TrainConfig field's docstring line (the string right under it), for --help."""
    import ast
    import inspect
    body = ast.parse(inspect.getsource(TrainConfig)).body[0].body
    return {a.target.id: b.value.value for a, b in zip(body, body[1:])
            if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr)}


def parse_args(argv=None) -> TrainConfig:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    helps = field_help()
    choices = dict(profile=PROFILES, task=("",) + paper.TASKS, model=("",) + paper.MODELS)
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.type in (bool, "bool"):
            ap.add_argument(flag, action="store_true", help=helps.get(f.name))
        else:
            kind = {"int": int, "float": float, "str": str}[f.type if isinstance(f.type, str)
                                                              else f.type.__name__]
            ap.add_argument(flag, type=kind, default=f.default, choices=choices.get(f.name),
                            help=helps.get(f.name))
    return TrainConfig(**vars(ap.parse_args(argv)))


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
