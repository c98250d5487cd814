"""Which weights a training hands to evaluation (paper.CHOICES "evaluated_weights"): the last
iterate, an exponential moving average (EMA) of the weights, the mean of the last snapshots, and
a learning rate that decays over the last part of the budget.

Everything here leaves the training trajectory alone: the EMA reads the parameters after each
optimizer step and draws no random numbers, so the last iterate of a run that tracks an EMA is
bit-identical to one that does not (tests/learn/test_averaging.py)."""

from __future__ import annotations

from pathlib import Path

import torch

LR_SCHEDULES = ("constant", "linear_tail")
# The arms of the evaluated-weights study, in the selection rule's order of simplicity.
ARMS = ("last", "mean", "ema", "decay")
ARM_LABELS = {"last": "last iterate", "mean": "mean of the last 4 snapshots",
              "ema": "EMA, time constant budget/10", "decay": "lr linear to 0 over the last 20%"}
# How each arm is trained and which of its weights weights.pt holds: (--weights, --lr-schedule).
ARM_TRAINING = {"last": ("last", "constant"), "mean": ("mean", "constant"),
                "ema": ("ema", "constant"), "decay": ("last", "linear_tail")}
SNAPSHOT_PCTS = (10, 20, 30, 40, 50, 60, 70, 80, 90, 100)  # where a study training saves, % of its budget
SNAPSHOTS = len(SNAPSHOT_PCTS)  # snapshots a study training saves: one at every 10% of its budget
MEAN_LAST = 4  # arm "mean": the last four snapshots (70, 80, 90, 100% of the budget)
EMA_FRACTION = 10  # arm "ema": time constant budget / 10 steps
DECAY_FROM = 0.8  # arm "decay": the lr falls linearly to zero over the last 20% of the budget


def snapshot_steps(n: int, budget: int) -> list[int]:
    """The steps at which a training with n snapshots saves them: every 1/n of the budget."""
    return sorted({max(1, int(round(budget * k / n))) for k in range(1, n + 1)}) if n > 0 else []


def snapshot_path(out_dir: Path, step: int) -> Path:
    """Where a training's checkpoint folder keeps its snapshot of `step`."""
    return out_dir / "snapshots" / f"step_{step:05d}.pt"


def ema_tau(budget: int) -> float:
    """The EMA's time constant in steps: a tenth of the budget (at least one step)."""
    return max(1.0, budget / EMA_FRACTION)


def decay_start(budget: int, fraction: float = DECAY_FROM) -> int:
    """The first step whose learning rate is below the constant one under 'linear_tail'."""
    return int(round(budget * fraction))


def lr_factor(schedule: str, step: int, budget: int, fraction: float = DECAY_FROM) -> float:
    """The multiplier of the base lr for the update that takes `step` to `step + 1`.

    'constant': 1.0 (the paper). 'linear_tail': 1.0 before decay_start(budget), then linearly
    from 1 to 1/(budget - start) at the last update, so that it reaches zero at the budget.
    Before the decay it is exactly 1.0, so the two schedules share their first updates bit for bit
    (a decayed run can branch from a constant-rate run's checkpoint)."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr schedule must be one of {LR_SCHEDULES}, got {schedule!r}")
    start = decay_start(budget, fraction)
    if schedule == "constant" or step < start:
        return 1.0
    return (budget - step) / max(1, budget - start)


def schedules_agree(a: str, b: str, upto: int, budget: int, fraction: float = DECAY_FROM) -> bool:
    """Whether two schedules gave the same lr to every update before step `upto` (a checkpoint at
    step `upto` trained under one may be resumed under the other)."""
    return a == b or upto <= decay_start(budget, fraction)


class EMA:
    """An exponential moving average of a network's state: after each step e += (w - e) / tau.

    Floating-point entries are averaged; others (integer buffers) are copied. Starts at the
    network's weights when made (its initial weights, in training)."""

    def __init__(self, net: torch.nn.Module, tau: float):
        if tau < 1:
            raise ValueError(f"EMA time constant must be >= 1 step, got {tau}")
        self.rate = 1.0 / float(tau)
        self.state = {k: v.detach().clone() for k, v in net.state_dict().items()}

    @torch.no_grad()
    def update(self, net: torch.nn.Module) -> None:
        floats_e, floats_w = [], []
        for k, v in net.state_dict().items():
            if v.is_floating_point():
                floats_e.append(self.state[k])
                floats_w.append(v.detach())
            else:
                self.state[k].copy_(v)
        if floats_e:
            torch._foreach_lerp_(floats_e, floats_w, self.rate)

    def state_dict(self) -> dict:
        return {k: v.clone() for k, v in self.state.items()}

    def load_state_dict(self, state: dict) -> None:
        if state.keys() != self.state.keys():
            raise ValueError("EMA state does not match the network's entries")
        for k, v in state.items():
            self.state[k].copy_(v)


def mean_state(states: list[dict]) -> dict:
    """The entrywise plain mean of state dicts (float64 sums in the given order, cast back);
    non-float entries are taken from the last state."""
    if not states:
        raise ValueError("no state dicts to average")
    keys = states[-1].keys()
    if any(s.keys() != keys for s in states):
        raise ValueError("state dicts to average have different entries")
    out = {}
    for k in keys:
        last = states[-1][k]
        if not last.is_floating_point():
            out[k] = last.clone()
            continue
        total = torch.zeros_like(last, dtype=torch.float64)
        for s in states:
            total += s[k].to(torch.float64)
        out[k] = (total / len(states)).to(last.dtype)
    return out
