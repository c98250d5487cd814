"""Stage 3: train ACT, ACT (Proposed), CVAE-LSTM and CVAE-LSTM (Proposed) on the window datasets.

Loss: eq. (loss) alpha L_rec + beta L_kl (+ gamma L_modi), weights from Table "Loss function
weights"; Adam, lr, clip and batch from Table "Training parameters" (all via common/paper.py).

Inputs:  DIR/datasets/<task>.npz                       (02_label.py; common.learn.dataset.load_dataset)
Outputs: DIR/checkpoints/<task>/<model>/model.pt       self-describing checkpoint (weights, model
                                                       args, config, mean/std, label names, seed,
                                                       git revision, machine, step, optimizer + RNG
                                                       states)
         DIR/checkpoints/<task>/<model>/log.jsonl      train/val loss terms every log_every steps
         DIR/checkpoints/<task>/<model>/curves.png     learning curves
         DIR/checkpoints/<task>/<model>/weights.pt     the same without optimizer and RNG states
                                                       (committed; all 04_rollout needs)
         DIR/checkpoints/<task>/<model>/latents.png    mu of z1, z2 on val windows per label level
         DIR/checkpoints/<task>/<model>/latents.json   every model: KL, sigma and Spearman (vs every
                                                       directive) per latent dim; proposed models also
                                                       per-level mean/std, each head's orientation and
                                                       dead-at-init flag

Usage:   .venv/bin/python 03_train.py --profile cpu [--task wiping] [--model act] [--resume]
         .venv/bin/python 03_train.py --profile smoke --run-dir /tmp/run
         .venv/bin/python 03_train.py --check-latents     # recompute latents.json from weights.pt
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from common import cli, paper
from common.io import (PROFILES, StageError, check_at_least, check_choice, default_run_dir,
                       ensure_writable_dir, git_revision, machine, read_jsonl, run_stage, write_atomic,
                       write_json, write_text)
from common.learn import averaging, models
from common.learn.dataset import VAL_WINDOWS, WindowDataset, dataset_path, load_dataset, target_rows
from common.learn.latents import (compare_latents, dead_heads, latent_summary, latents_moved,
                                  write_latents)
from common.learn.training import (BatchSampler, Windows, make_optimizer, training_forward, validate,
                                  write_curves)

# The `cpu` profile: a training protocol chosen by measurement for 2 cores (paper.py CHOICES
# "cpu_protocol"; timings and the comparison in tables/ablation_latent.md). The paper's CVAE-LSTM
# (hidden 256) at batch 256 is compute-bound near one core's peak (~3 s a step here, so the old
# budget of 280 steps was 0.8% of the paper's 35k and left L_modi at chance); at hidden 128 and
# batch 64 a step takes 0.17 s (1 thread, the other core busy), ~17x more steps in the same time.
# ACT keeps the paper's width (d = 48); batch 64 gives it 4x the steps of batch 256 in the same
# time (0.12 against 0.49 s a step). Depth, W, latent size and heads are the paper's throughout;
# the `paper` profile keeps every paper size and batch 256. Budgets: 3200 steps (~23 epochs of the
# ~8.9k training windows) per model, 8-11 min on one core (per-step timings of every size:
# scripts/bench/bench_models.py), so both tasks (two 1-thread processes,
# `jobs`) train all eight models in about 40 min.
CPU_STEPS = {"act": 3200, "cvae_lstm": 3200}
CPU_BATCH = 64
CPU_LSTM_HIDDEN = 128
# Choice: the paper gives no dropout for ACT; the `paper` profile keeps the original ACT's 0.1.
# The `cpu` and `smoke` profiles train ACT without dropout: dropout's random masks cost 40% of an
# ACT step on this CPU, and their few epochs were thought too few to overfit. The validation loss
# says otherwise (lowest at 20-40% of the cpu budget), so --act-dropout tested the original's 0.1 as
# a lever on the seed spread, by a rule fixed first (paper.CHOICES["act_dropout"]): it narrowed
# ACT's seeds 0-2 (not 3-5) and raised both ACT models on average, but the trainings still
# spread, so 0 stays.
CPU_ACT_DROPOUT = 0.0
SMOKE_STEPS = 2
SMOKE_BATCH = 16  # the smoke profile checks plumbing only; a paper-size batch would cost minutes
SMOKE_VAL_WINDOWS = 64


DEVICES = ("auto", "cpu", "cuda")
EVALUATED_WEIGHTS = ("last", "ema", "mean")
# (what, field, allowed values) of TrainConfig's choice fields ("" = all, for task and model).
CHOICES_OF = (("task", "task", paper.TASKS), ("model", "model", paper.MODELS),
              ("label input", "label_input", paper.LABEL_INPUTS),
              ("reduction", "rec_reduction", paper.REC_REDUCTIONS),
              ("decoder output", "decoder_output", paper.DECODER_OUTPUTS),
              ("target", "target", paper.TARGETS),
              ("compile mode", "compile", ("none", "default", "reduce-overhead")))


@dataclass
class TrainConfig:
    """Configuration of 03_train.py (every field is a CLI flag)."""

    run_dir: Path | None = None
    """run directory (default results/<profile>)"""
    profile: str = "cpu"
    """smoke (a few steps), cpu (a step budget for 2 cores), paper (the paper's epochs)"""
    task: str = ""
    """one of paper.TASKS; empty = all"""
    model: str = ""
    """one of paper.MODELS; empty = all"""
    seed: int = 0
    """seed of weights, reparameterisation noise, dropout and (unless --batch-seed) batch sampling"""
    batch_seed: int = -1
    """seed of the batch order alone (-1 = seed + 1, as every committed run). Set only by the
    seed-factors study (experiments/seed_factors.toml), which varies the weights' seed and the
    batch order's apart"""
    resume: bool = False
    """continue from the last saved checkpoint (bit-identical to an uninterrupted run); a
    checkpoint of other settings or other data (its normalisation statistics) is retrained"""
    force: bool = False
    """retrain even when a finished checkpoint exists"""
    steps: int = 0
    """override the profile's gradient-step budget (0 = profile default)"""
    device: str = "auto"
    """cpu, cuda, or auto (cuda if available)"""
    threads: int = 2
    """torch CPU threads"""
    batch_size: int = 0
    """windows per gradient step (0 = profile default: paper 256 (Table "Training parameters"), cpu 64, smoke 16)"""
    lstm_hidden: int = 0
    """CVAE-LSTM hidden size (0 = profile default: paper 256, cpu 128, smoke 256)"""
    act_dropout: float = -1.0
    """ACT's transformer dropout (-1 = profile default: paper 0.1, the original ACT's; cpu and smoke
    0; paper.CHOICES["act_dropout"])"""
    label_input: str = paper.LABEL_INPUT
    """what the weak-label MLPs read in training: sample (the paper) or mu"""
    rec_reduction: str = paper.REC_REDUCTION
    """how eq. (L_rec) reduces the 24 state dims: sum (squared norm) or mean"""
    decoder_output: str = paper.DECODER_OUTPUT
    """what the decoder emits: absolute states, or offsets from s_t"""
    target: str = paper.TARGET
    """what the decoder predicts from the follower's s_t: the follower's next states (the paper) or
    the leader's as the follower's command (a pilot variant; paper.CHOICES["target"])"""
    fused_adam: bool = False
    """fused Adam (one kernel for all parameters; CUDA only, plain Adam elsewhere)"""
    compile: str = "none"
    """torch.compile the training forward: none, default or reduce-overhead (CUDA graphs; CUDA only)"""
    deterministic: bool = False
    """deterministic kernels where torch has them (cuDNN, cuBLAS workspace; warns on the others)"""
    lr: float = paper.LEARNING_RATE
    """Adam learning rate (Table "Training parameters")"""
    grad_clip: float = paper.GRAD_CLIP_NORM
    """max global gradient norm (Table "Training parameters")"""
    log_every: int = 0
    """steps between train-loss rows in log.jsonl (0 = budget/50, at least 1)"""
    val_every: int = 0
    """steps between validation passes (0 = budget/10, at least 1)"""
    save_every: int = 0
    """steps between checkpoints (0 = budget/20, at least 1); always saved at the end. Saving
    changes no weights (a resume is bit-identical), so it is frequent: an interrupted slow
    training (CVAE-LSTM at hidden or batch 256 takes 1-2 h here) loses at most a twentieth"""
    val_windows: int = VAL_WINDOWS
    """validation windows per pass (evenly spaced subset of the val split; 0 = all)"""
    stop_at: int = 0
    """stop (with a saved, unfinished checkpoint) once this step is reached; 0 = run to budget"""
    jobs: int = 0
    """tasks trained at once in separate 1-thread processes (0 = 2 on CPU for cpu/paper, else 1)"""
    bar_position: int = 0
    """tqdm bar row (set for the per-task child processes)"""
    beta: float = -1.0
    """KL weight; -1 = the paper's for this task and model (Table "Loss function weights"). Set by
    the weight-tuning experiment (experiments/weights_grid.toml), never by the headline run"""
    gamma: float = -1.0
    """weak-label weight (proposed models); -1 = the paper's"""
    snapshots: int = -1
    """save the weights at every 1/N of the budget into snapshots/step_<n>.pt, with the EMA's
    (0 = none; -1 = 10 (averaging.SNAPSHOTS) where paper.EVALUATED_ARM is mean, else none). With
    snapshots, or with --weights ema, an EMA of the weights (time constant budget/10) is tracked"""
    ema_tau: float = 0.0
    """the EMA's time constant in steps (0 = a tenth of the budget, averaging.ema_tau). Set only
    by the step-budget pilot (paper.CHOICES["step_budget"]), which keeps 320 steps at twice the budget"""
    lr_schedule: str = ""
    """constant (the paper) or linear_tail (the lr falls linearly to zero over the last fifth);
    empty = paper.EVALUATED_ARM's (averaging.ARM_TRAINING)"""
    weights: str = ""
    """what weights.pt holds, the weights every table evaluates: last (the last iterate), ema, or
    mean (of the last four snapshots; needs --snapshots 10); empty = paper.EVALUATED_ARM's
    (paper.CHOICES["evaluated_weights"])"""
    check_latents: bool = False
    """train nothing: recompute each latents.json from weights.pt on the validation windows and
    fail if it differs from the file (how anyone checks the committed latents against the model)"""

    def __post_init__(self) -> None:
        check_choice("profile", self.profile, PROFILES)
        for kind, value, allowed in CHOICES_OF:
            if getattr(self, value):
                check_choice(kind, getattr(self, value), allowed)
        check_choice("device", self.device, DEVICES)
        arm_weights, arm_schedule = averaging.ARM_TRAINING[paper.EVALUATED_ARM]
        self.weights = self.weights or arm_weights
        self.lr_schedule = self.lr_schedule or arm_schedule
        if self.snapshots < 0:
            self.snapshots = averaging.SNAPSHOTS if self.weights == "mean" else 0
        if self.ema_tau != 0 and self.ema_tau < 1:
            raise StageError(f"--ema-tau must be 0 (a tenth of the budget) or >= 1 step, got {self.ema_tau}")
        check_choice("lr schedule", self.lr_schedule, averaging.LR_SCHEDULES)
        check_choice("weights", self.weights, EVALUATED_WEIGHTS)
        if self.weights == "mean" and self.snapshots != averaging.SNAPSHOTS:
            raise StageError(f"--weights mean averages the last {averaging.MEAN_LAST} of "
                             f"{averaging.SNAPSHOTS} snapshots: pass --snapshots {averaging.SNAPSHOTS}")
        if self.act_dropout != -1.0 and not 0.0 <= self.act_dropout < 1.0:
            raise StageError(f"--act-dropout must be in [0, 1) (or -1 = the profile's), got {self.act_dropout}")
        check_at_least(self, 1, "threads")
        check_at_least(self, 0, "seed")
        check_at_least(self, 0, "steps", "batch_size", "lstm_hidden", "log_every", "val_every",
                       "save_every", "val_windows", "stop_at", "jobs", note=" (0 = the default)")
        if self.lr <= 0 or self.grad_clip <= 0:
            raise StageError(f"--lr and --grad-clip must be > 0, got {self.lr} and {self.grad_clip}")
        for name in ("beta", "gamma"):
            if getattr(self, name) != -1.0 and getattr(self, name) < 0:
                raise StageError(f"--{name} must be >= 0 (or -1 = the paper's), got {getattr(self, name)}")
        if self.batch_seed < -1:
            raise StageError(f"--batch-seed must be >= 0 (or -1 = seed + 1), got {self.batch_seed}")
        if self.batch_seed == -1:
            self.batch_seed = self.seed + 1
        self.run_dir = cli.as_path(self.run_dir, default_run_dir(self.profile))

    @property
    def tasks(self) -> list[str]:
        return [self.task] if self.task else list(paper.TASKS)

    @property
    def models(self) -> list[str]:
        return [self.model] if self.model else list(paper.MODELS)


def checkpoint_config(cfg: TrainConfig) -> dict:
    """The config as primitives (checkpoints load with weights_only=True)."""
    return {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(cfg).items()}


def step_budget(cfg: TrainConfig, model_name: str, n_train: int) -> int:
    arch = models.MODEL_ARCH[model_name]
    if cfg.steps > 0:
        return cfg.steps
    if cfg.profile == "smoke":
        return SMOKE_STEPS
    if cfg.profile == "cpu":
        return CPU_STEPS[arch]
    # paper: one epoch = one pass over the train windows in full batches (last partial dropped)
    return paper.EPOCHS[arch] * max(1, n_train // profile_batch(cfg))


def profile_batch(cfg: TrainConfig) -> int:
    if cfg.batch_size > 0:
        return cfg.batch_size
    return {"smoke": SMOKE_BATCH, "cpu": CPU_BATCH}.get(cfg.profile, paper.BATCH_SIZE)


def model_args(cfg: TrainConfig, model_name: str) -> dict:
    """Constructor arguments: the paper's sizes with the profile's CPU trades (CPU_*)."""
    margs = models.default_model_args(model_name)
    margs["output"] = cfg.decoder_output
    if "dropout" in margs:
        if cfg.act_dropout >= 0:
            margs["dropout"] = cfg.act_dropout
        elif cfg.profile != "paper":
            margs["dropout"] = CPU_ACT_DROPOUT
    if "hidden" in margs:
        if cfg.lstm_hidden > 0:
            margs["hidden"] = cfg.lstm_hidden
        elif cfg.profile == "cpu":
            margs["hidden"] = CPU_LSTM_HIDDEN
    return margs


def every(value: int, budget: int, fraction: int) -> int:
    return value if value > 0 else max(1, budget // fraction)


def loss_weights(cfg: TrainConfig, task: str, model_name: str) -> tuple:
    """(alpha, beta, gamma): the paper's for (task, model) unless --beta / --gamma override them."""
    alpha, beta, gamma = paper.LOSS_WEIGHTS[task][model_name]
    if cfg.beta >= 0:
        beta = cfg.beta
    if cfg.gamma >= 0:
        if gamma is None:
            raise StageError(f"{model_name} has no weak-label loss: --gamma does not apply")
        gamma = cfg.gamma
    return alpha, beta, gamma


def split_indices(cfg: TrainConfig, ds: WindowDataset) -> tuple[np.ndarray, np.ndarray]:
    """Training windows, and the validation windows every pass (and latents.json) reads."""
    train_idx, val_idx = ds.split(True), ds.split(False)
    if len(train_idx) == 0:
        raise StageError(f"{ds.task}: dataset has no training windows")
    if len(val_idx) == 0:
        val_idx = train_idx  # tiny smoke datasets: validate on train windows, said in the log
    n_val = min(cfg.val_windows, SMOKE_VAL_WINDOWS) if cfg.profile == "smoke" else cfg.val_windows
    if n_val and len(val_idx) > n_val:
        val_idx = val_idx[np.linspace(0, len(val_idx) - 1, n_val).astype(np.int64)]
    return train_idx, val_idx


WEIGHTS_ONLY_DROP = ("optimizer", "rng", "ema", "train_acc")  # what weights.pt leaves out of model.pt


def tracks_ema(cfg: TrainConfig) -> bool:
    return cfg.snapshots > 0 or cfg.weights == "ema"


def run_ema_tau(cfg: TrainConfig, budget: int) -> float:
    """The EMA time constant a run of this config tracks: --ema-tau, or a tenth of the budget."""
    return float(cfg.ema_tau) if cfg.ema_tau > 0 else averaging.ema_tau(budget)


def checkpoint_ema_tau(ckpt: dict) -> float:
    """The EMA time constant a checkpoint was trained with (its config's ema_tau, or a tenth of its
    budget: checkpoints from before --ema-tau carry no key)."""
    tau = float(ckpt["config"].get("ema_tau", 0) or 0)
    return tau if tau > 0 else averaging.ema_tau(int(ckpt["budget"]))


def write_snapshot(out_dir: Path, step: int, state: dict, ema: dict | None) -> None:
    """snapshots/step_<n>.pt: the last iterate's weights at that step, and the EMA's."""
    path = averaging.snapshot_path(out_dir, step)
    path.parent.mkdir(exist_ok=True)
    write_atomic(path, lambda p: torch.save(dict(step=step, state_dict=state, ema_state_dict=ema), p))


def evaluated_state(cfg: TrainConfig, out_dir: Path, ckpt: dict) -> dict:
    """The weights --weights asks for, from a finished checkpoint dict (and its snapshots)."""
    if cfg.weights == "last":
        return ckpt["state_dict"]
    if cfg.weights == "ema":
        if ckpt.get("ema") is None:
            raise StageError(f"{out_dir}: the checkpoint has no EMA (train with --weights ema)")
        return ckpt["ema"]
    steps = averaging.snapshot_steps(cfg.snapshots, int(ckpt["budget"]))[-averaging.MEAN_LAST:]
    paths = [averaging.snapshot_path(out_dir, s) for s in steps]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise StageError(f"--weights mean needs the snapshots {', '.join(missing)} (train with "
                         f"--snapshots {averaging.SNAPSHOTS})")
    return averaging.mean_state([torch.load(p, weights_only=True)["state_dict"] for p in paths])


def write_weights(out_dir: Path, ckpt: dict, cfg: TrainConfig | None = None) -> Path:
    """weights.pt: the checkpoint without its optimizer, RNG and EMA states (what a rollout
    needs), holding the weights cfg.weights names (the last iterate without a cfg)."""
    out = {k: v for k, v in ckpt.items() if k not in WEIGHTS_ONLY_DROP}
    if cfg is not None and cfg.weights != "last":
        out.update(state_dict=evaluated_state(cfg, out_dir, ckpt), evaluated_weights=cfg.weights)
    return models.save_checkpoint(out_dir / "weights.pt", out)


def weights_kind(path: Path) -> str:
    """What a weights.pt holds (last, ema or mean)."""
    return torch.load(path, weights_only=True).get("evaluated_weights", "last")


def validate_finished(cfg: TrainConfig, ds: WindowDataset, model_name: str, out_dir: Path,
                      device: torch.device) -> tuple:
    """(net, validation pass, windows, dead heads at init) of a finished checkpoint, on the same
    validation windows training used: what its latents.json is computed from, for checkpoints
    trained before the end of training wrote latents for every model, and for --check-latents.
    Writes weights.pt (the weights cfg.weights names) when it is missing or holds others."""
    weights_path = out_dir / "weights.pt"
    if (out_dir / "model.pt").exists() and (not weights_path.exists()
                                            or weights_kind(weights_path) != cfg.weights):
        ckpt, _ = models.load_checkpoint(out_dir / "model.pt", model_name, ds.task)
        write_weights(out_dir, ckpt, cfg)
    ckpt, net = models.load_checkpoint(weights_path, model_name, ds.task, device=str(device))
    if ckpt.get("evaluated_weights", "last") != cfg.weights:
        raise StageError(f"{weights_path} holds the {ckpt.get('evaluated_weights', 'last')} weights, "
                         f"and this run evaluates the {cfg.weights} weights (paper.EVALUATED_ARM or "
                         f"--weights): retrain (03_train.py --force) or pass --weights")
    _, val_idx = split_indices(cfg, ds)
    val = Windows(ds, val_idx, device, target_rows(ds, cfg.target))
    weights = tuple(ckpt.get("loss_weights") or paper.LOSS_WEIGHTS[ds.task][model_name])
    last_val = validate(net, val, weights, int(ckpt.get("batch_size") or profile_batch(cfg)), cfg)
    return net, last_val, val, list(ckpt.get("dead_heads_at_init", []))


def write_latents_last(cfg: TrainConfig, out_dir: Path, last: dict, evaluated: dict) -> None:
    """latents_last.json (the last iterate's latents, beside the evaluated weights' latents.json)
    and a line for each latent the evaluated weights open or close against it."""
    write_json(out_dir / "latents_last.json", last)
    for line in latents_moved(last, evaluated):
        print(f"{out_dir.parent.name}/{out_dir.name}: {line} ({cfg.weights} weights against the "
              f"last iterate)")


def check_latents(cfg: TrainConfig, ds: WindowDataset, model_name: str, device: torch.device) -> dict:
    out_dir = cfg.run_dir / "checkpoints" / ds.task / model_name
    path = out_dir / "latents.json"
    if not path.exists():
        raise StageError(f"{path} missing: nothing to check (train first)")
    if not (out_dir / "weights.pt").exists() and not (out_dir / "model.pt").exists():
        raise StageError(f"{out_dir}: neither weights.pt nor model.pt to check latents.json against")
    net, last_val, val, dead = validate_finished(cfg, ds, model_name, out_dir, device)
    new = latent_summary(net, last_val, val.labels.cpu().numpy(), ds.label_names, dead)
    worst = compare_latents(json.loads(path.read_text()), json.loads(json.dumps(new)), path)
    print(f"{ds.task}/{model_name}: latents.json matches the weights (largest difference {worst:.2g})")
    return dict(task=ds.task, model=model_name, skipped=True)


def train_one(cfg: TrainConfig, ds: WindowDataset, model_name: str, device: torch.device) -> dict:
    """Train (or resume / skip) one (task, model); returns the summary."""
    task = ds.task
    out_dir = ensure_writable_dir(cfg.run_dir / "checkpoints" / task / model_name)
    ckpt_path = out_dir / "model.pt"
    train_idx, val_idx = split_indices(cfg, ds)
    budget = step_budget(cfg, model_name, len(train_idx))
    log_every, val_every = every(cfg.log_every, budget, 50), every(cfg.val_every, budget, 10)
    save_every = every(cfg.save_every, budget, 20)
    weights = loss_weights(cfg, task, model_name)
    batch = profile_batch(cfg)

    resume = False  # continue from ckpt_path
    if ckpt_path.exists() and not cfg.force:
        ckpt, _ = models.load_checkpoint(ckpt_path, model_name, task)
        same = (all(ckpt["config"].get(k) == getattr(cfg, k) for k in ("label_input", "rec_reduction"))
                and ckpt.get("seed") == cfg.seed
                # checkpoints from before --batch-seed drew their batches with seed + 1
                and ckpt["config"].get("batch_seed", ckpt.get("seed", 0) + 1) == cfg.batch_seed
                and ckpt["config"].get("target", paper.TARGET) == cfg.target
                and ckpt["model_args"] == model_args(cfg, model_name)
                and ckpt.get("batch_size") == batch
                and list(ckpt.get("loss_weights") or []) == list(weights)
                # snapshots only add files (the trajectory is the same): a run that asks for
                # none takes a checkpoint that saved them (the weights study's trainings)
                and (cfg.snapshots == 0 or ckpt["config"].get("snapshots", 0) == cfg.snapshots)
                and (ckpt.get("ema") is not None) == tracks_ema(cfg)
                and (not tracks_ema(cfg) or checkpoint_ema_tau(ckpt) == run_ema_tau(cfg, budget))
                and averaging.schedules_agree(ckpt["config"].get("lr_schedule", "constant"),
                                              cfg.lr_schedule, int(ckpt["step"]), budget))
        # the normalisation statistics fingerprint the training data: new demos or labels move them
        same_data = all(torch.equal(ckpt[k], torch.from_numpy(getattr(ds, k).copy()))
                        for k in ("mean", "std"))
        if not same:
            print(f"{task}/{model_name}: checkpoint was trained with other settings (seeds, readings, "
                  f"target, sizes, batch, loss weights, snapshots, EMA, its time constant or lr "
                  f"schedule), retraining")
        elif not same_data:
            print(f"{task}/{model_name}: checkpoint was trained on other data (its normalisation "
                  f"statistics differ from {dataset_path(cfg.run_dir, task)}'s), retraining")
        elif ckpt["step"] >= ckpt["budget"] and ckpt["budget"] == budget:
            print(f"{task}/{model_name}: finished checkpoint (step {ckpt['step']}) exists, "
                  f"skipping (--force to retrain)")
            if (not (out_dir / "weights.pt").exists() or not (out_dir / "latents.json").exists()
                    or weights_kind(out_dir / "weights.pt") != cfg.weights):
                net, last_val, val, dead = validate_finished(cfg, ds, model_name, out_dir,
                                                             torch.device("cpu"))
                labels = val.labels.cpu().numpy()
                evaluated = write_latents(out_dir, net, last_val, labels, ds.label_names, dead)
                print(f"{task}/{model_name}: wrote weights.pt ({cfg.weights}) and latents.json from it")
                if cfg.weights != "last":  # as a run that ends here writes them
                    net.load_state_dict(ckpt["state_dict"])
                    last = latent_summary(net, validate(net, val, weights, batch, cfg), labels,
                                          ds.label_names, dead)
                    write_latents_last(cfg, out_dir, last, evaluated)
            return dict(task=task, model=model_name, skipped=True)
        elif ckpt["budget"] != budget:
            print(f"{task}/{model_name}: checkpoint budget {ckpt['budget']} != {budget}, retraining")
        elif not cfg.resume:
            raise StageError(f"{ckpt_path} is unfinished (step {ckpt['step']}/{ckpt['budget']}); "
                             f"pass --resume to continue or --force to restart")
        else:
            resume = True

    # One seed per run drives the weights, dropout + eps (global torch RNG) and, as seed + 1 unless
    # --batch-seed sets it apart, the batch order.
    torch.manual_seed(cfg.seed)
    margs = model_args(cfg, model_name)
    net = models.build_model(model_name, **margs).to(device).train()
    opt = make_optimizer(cfg, net, device)
    target = target_rows(ds, cfg.target)
    train, val = Windows(ds, train_idx, device, target), Windows(ds, val_idx, device, target)
    sampler = BatchSampler(len(train), batch, cfg.batch_seed)
    step, rows, dead_at_init = 0, [], []
    ema = averaging.EMA(net, run_ema_tau(cfg, budget)) if tracks_ema(cfg) else None
    if resume:
        ckpt, net = models.load_checkpoint(ckpt_path, model_name, task, device=str(device))
        net.train()
        opt = make_optimizer(cfg, net, device)
        opt.load_state_dict(ckpt["optimizer"])
        torch.set_rng_state(ckpt["rng"]["torch"])
        sampler.load(ckpt["rng"]["data"])
        if ema is not None:
            ema.load_state_dict(ckpt["ema"])
        step = int(ckpt["step"])
        if (out_dir / "log.jsonl").exists():
            rows = [r for r in read_jsonl(out_dir / "log.jsonl") if r["step"] <= step]
        dead_at_init = list(ckpt.get("dead_heads_at_init", []))
        print(f"{task}/{model_name}: resuming at step {step}/{budget}")
    elif net.n_constrained:  # the freshly initialised heads, on the inputs they would read now
        dead_at_init = dead_heads(net, val.get(torch.arange(min(len(val), 256)))[0], cfg.label_input)

    revision, where = git_revision(), machine()  # once per run: git spawns two processes

    def save() -> None:
        ckpt = dict(format=models.CHECKPOINT_FORMAT, model_name=model_name, task=task,
                    model_args=margs, state_dict=net.state_dict(), config=checkpoint_config(cfg),
                    mean=torch.from_numpy(ds.mean.copy()), std=torch.from_numpy(ds.std.copy()),
                    label_names=list(ds.label_names), seed=cfg.seed, git_revision=revision,
                    machine=where,
                    step=step, budget=budget, loss_weights=list(weights), batch_size=batch,
                    dead_heads_at_init=dead_at_init,
                    dataset_meta=json.dumps(ds.meta, sort_keys=True, default=str),
                    optimizer=opt.state_dict(),
                    rng=dict(torch=torch.get_rng_state(), data=sampler.state()))
        if ema is not None:
            ckpt["ema"] = ema.state_dict()
        # the open train-loss window's float64 sums, so that a resume inside it logs what an
        # uninterrupted run logs (float64 -> Python float -> float64 is exact)
        ckpt["train_acc"] = dict(sums={k: float(v) for k, v in acc.items()}, n=n_acc)
        if step in snap_steps:
            write_snapshot(out_dir, step, ckpt["state_dict"], ckpt.get("ema"))
        models.save_checkpoint(ckpt_path, ckpt)
        if step >= budget:
            write_weights(out_dir, ckpt, cfg)
        write_text(out_dir / "log.jsonl", "".join(json.dumps(r) + "\n" for r in rows))

    bar = tqdm(total=budget, initial=step, desc=f"{task}/{model_name}", leave=False,
               position=cfg.bar_position, disable=not sys.stderr.isatty())
    acc, n_acc, t_start, start_step, last_val = {}, 0, time.perf_counter(), step, {}
    if resume:  # a checkpoint from before the window was saved resumes with an empty one
        window = ckpt.get("train_acc", {})
        acc = {k: torch.tensor(v, dtype=torch.float64, device=device) for k, v in window.get("sums", {}).items()}
        n_acc = int(window.get("n", 0))
    stop = min(budget, cfg.stop_at) if cfg.stop_at > 0 else budget
    fwd = training_forward(cfg, net, device)
    snap_steps = set(averaging.snapshot_steps(cfg.snapshots, budget))
    while step < stop:
        if cfg.lr_schedule != "constant":
            for group in opt.param_groups:
                group["lr"] = cfg.lr * averaging.lr_factor(cfg.lr_schedule, step, budget)
        A, y, s_t = train.get(sampler.batch(step))
        terms = models.compute_losses(fwd, A, y, weights, cfg.label_input, cfg.rec_reduction, s_t)
        opt.zero_grad(set_to_none=True)
        terms["total"].backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        if ema is not None:
            ema.update(net)
        step += 1
        for k, v in terms.items():
            if k not in ("mu", "logvar"):
                # float64 sums kept on the device: no host sync per step (float32 -> float64 is
                # exact, so the sums equal those of Python floats)
                acc[k] = acc.get(k, 0.0) + v.detach().double()
        n_acc += 1
        bar.update(1)
        if step % log_every == 0 or step == budget:
            means = {k: float(v) / n_acc for k, v in acc.items()}
            bar.set_postfix({k: f"{v:.3g}" for k, v in means.items()})
            rows.append(dict(step=step, split="train", **means))
            acc, n_acc = {}, 0
        if step % val_every == 0 or step == budget:
            last_val = validate(net, val, weights, batch, cfg)
            rows.append(dict(step=step, split="val",
                             **{k: v for k, v in last_val.items() if not k.startswith("_")}))
        if step % save_every == 0 or step == stop or step in snap_steps:
            save()
            if bar.disable and step < budget:  # a log file, not a terminal: a line per save instead
                done = time.perf_counter() - t_start
                left = done / (step - start_step) * (budget - step)
                print(f"{task}/{model_name}: saved step {step}/{budget}, {done / 60:.1f} min so far, "
                      f"about {left / 60:.0f} min left", flush=True)
    bar.close()
    elapsed = time.perf_counter() - t_start
    if not last_val:  # resumed a finished run with --resume: nothing trained, still summarise
        last_val = validate(net, val, weights, batch, cfg)
    if rows:
        write_curves(out_dir, rows, f"{paper.MODEL_LABELS[model_name]} - {task}")
    last_iterate = None
    if step >= budget and cfg.weights != "last":
        # latents.json and the summary describe the evaluated weights (weights.pt), not the last
        # iterate that model.pt keeps for resuming; latents_last.json keeps the last iterate's
        last_iterate = (net, last_val)
        net = copy.deepcopy(net).eval()
        net.load_state_dict(torch.load(out_dir / "weights.pt", weights_only=True)["state_dict"])
        last_val = validate(net, val, weights, batch, cfg)
    summary = dict(task=task, model=model_name, steps=step, budget=budget,
                   samples_per_s=(step - start_step) * batch / max(elapsed, 1e-9),
                   train={k: v for k, v in rows[-2].items() if k not in ("step", "split")}
                   if len(rows) >= 2 else {},
                   val={k: v for k, v in last_val.items() if not k.startswith("_")})
    # every model: the baselines' latents are read too (KL per dim, orientation)
    summary["latents"] = write_latents(out_dir, net, last_val, val.labels.cpu().numpy(),
                                       ds.label_names, dead_at_init)
    if last_iterate is not None:
        last = latent_summary(*last_iterate, val.labels.cpu().numpy(), ds.label_names, dead_at_init)
        write_latents_last(cfg, out_dir, last, summary["latents"])
    fmt = lambda d: " ".join(f"{k}={v:.4g}" for k, v in d.items())  # noqa: E731
    print(f"{task}/{model_name}: {step} steps ({step - start_step} now, "
          f"{summary['samples_per_s']:.0f} samples/s) train[{fmt(summary['train'])}] "
          f"val[{fmt(summary['val'])}]")
    return summary


def main(cfg: TrainConfig) -> None:
    tasks, names = cfg.tasks, cfg.models
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if cfg.device == "auto"
                          else cfg.device)
    jobs = cfg.jobs or (2 if device.type == "cpu" and cfg.profile != "smoke" else 1)
    t0 = time.perf_counter()
    if jobs > 1 and len(tasks) > 1 and not cfg.check_latents:
        # One process per task, 1 thread each: 1.1-1.4x the aggregate rate of one 2-thread
        # process on 2 cores (CPU_STEPS). Each child prints its own summary lines.
        for task in tasks:  # fail fast on a missing dataset before starting anything
            load_dataset(dataset_path(cfg.run_dir, task))
        cli.run_per_task(__file__, {task: dataclasses.replace(cfg, task=task, jobs=1, threads=1,
                                                              bar_position=i, device=device.type)
                                    for i, task in enumerate(tasks)}, "training")
        print(f"03_train: {len(tasks)} tasks x {len(names)} models in "
              f"{time.perf_counter() - t0:.0f} s -> {cfg.run_dir / 'checkpoints'}")
        return
    torch.set_num_threads(max(1, cfg.threads))
    if cfg.deterministic:
        # On the CPU training is bit-reproducible anyway (tests/test_train.py). On CUDA, cuBLAS
        # needs a fixed workspace and cuDNN its deterministic algorithms; torch warns (does not
        # fail) on ops without a deterministic kernel, e.g. index_select's backward
        # scatter-add on CUDA, so a CUDA run is reproducible only up to those ops.
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
        torch.use_deterministic_algorithms(True, warn_only=True)
    done = []
    for task in tasks:
        ds = load_dataset(dataset_path(cfg.run_dir, task))
        if ds.task != task:
            raise StageError(f"{dataset_path(cfg.run_dir, task)} holds task {ds.task!r}")
        for name in names:
            done.append(check_latents(cfg, ds, name, device) if cfg.check_latents
                        else train_one(cfg, ds, name, device))
    trained = [d for d in done if not d.get("skipped")]
    print(f"03_train: {len(trained)} trained, {len(done) - len(trained)} skipped in "
          f"{time.perf_counter() - t0:.0f} s -> {cfg.run_dir / 'checkpoints'}")


def parse_args(argv=None) -> TrainConfig:
    choices = {"profile": PROFILES, "device": DEVICES, "lr_schedule": ("",) + averaging.LR_SCHEDULES,
               "weights": ("",) + EVALUATED_WEIGHTS}
    choices.update({f: ("",) + tuple(allowed) if f in ("task", "model") else allowed
                    for _, f, allowed in CHOICES_OF})
    return cli.parse(TrainConfig, argv, __doc__.splitlines()[0], choices)


if __name__ == "__main__":
    run_stage(lambda: main(parse_args()))
