"""The latent analysis of a trained model: latents.json and latents.png (03_train.py writes them;
05_tables.py and scripts/steer.py read latents.json through common/evaluate/results.py).

Per latent dim on the validation windows: the KL to the prior, sigma and the Spearman of mu with
every directive; for the proposed models also each constrained dim's per-level mean / std, its
weak-label head's orientation and whether the head was dead at initialisation. compare_latents is
how 03_train.py --check-latents holds a latents.json against the weights it came from."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from common import paper
from common.io import StageError, pyplot, save_figure, write_json
from common.learn import models


def dead_heads(net, A: torch.Tensor, label_input: str, seed: int = 0) -> list[bool]:
    """Which weak-label heads get no input gradient on the inputs they would read now.

    A head is dead when d logit / d input is exactly 0 for every window of A (every ReLU path cut),
    so L_modi cannot move its latent. Inputs: mu, or mu + sigma * eps with eps from a private
    generator (the run's RNG streams are untouched). Eval mode, so dropout draws nothing."""
    was_training = net.training
    net.eval()
    with torch.no_grad():
        mu, logvar = net.encode(A)
        if label_input == "sample":
            eps = torch.randn(mu.shape, generator=torch.Generator().manual_seed(seed))
            mu = mu + eps.to(mu.device) * torch.exp(0.5 * logvar)
    dead = []
    for s, head in enumerate(net.label_heads):
        x = mu[:, s:s + 1].clone().requires_grad_(True)
        (g,) = torch.autograd.grad(head(x).sum(), x)
        dead.append(bool((g == 0).all()))
    net.train(was_training)
    return dead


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


def head_orientation(head, levels=paper.Z_LEVELS) -> tuple[int, list[float]]:
    """+1 if a trained weak-label head's logit rises from z = -2 to z = +2, -1 if it falls (0: flat).

    The MDE orients each constrained axis by this (05_tables.py): a head that learned "higher
    label = lower z" mirrors the axis, which is as good a disentanglement as the increasing one."""
    with torch.no_grad():
        x = torch.tensor(levels, dtype=torch.float32).view(-1, 1)
        logits = head(x.to(next(head.parameters()).device)).float().cpu().numpy().tolist()
    d = logits[-1] - logits[0]
    return (1 if d > 0 else -1 if d < 0 else 0), [float(v) for v in logits]


def latent_summary(net, val: dict, labels: np.ndarray, names, dead_at_init) -> dict:
    """latents.json: per latent dim KL and sigma, the Spearman matrix, per-level stats, heads."""
    mu, logvar = val["_mu"], val["_logvar"]
    kl = models.kl_per_dim(torch.from_numpy(mu), torch.from_numpy(logvar)).mean(0).numpy()
    sigma = np.exp(0.5 * logvar).mean(0)
    summary = {"per_dim": {}}
    for k in range(mu.shape[1]):
        summary["per_dim"][f"z{k + 1}"] = dict(
            kl=float(kl[k]), sigma=float(sigma[k]), mu_std=float(mu[:, k].std()),
            spearman={d: spearman(mu[:, k], labels[:, j]) for j, d in enumerate(names)})
    for s, name in enumerate(names[:net.n_constrained]):
        groups = {lv: mu[labels[:, s] == lv, s] for lv in paper.WEAK_LABEL_LEVELS
                  if np.any(labels[:, s] == lv)}
        per_level = {f"{lv:.1f}": dict(mean=float(g.mean()), std=float(g.std()), n=int(g.size))
                     for lv, g in groups.items()}
        orientation, logits = head_orientation(net.label_heads[s])
        summary[f"z{s + 1}"] = dict(directive=name,
                                    spearman=summary["per_dim"][f"z{s + 1}"]["spearman"][name],
                                    per_level=per_level, orientation=orientation,
                                    head_logits_at_z=dict(zip([f"{v:g}" for v in paper.Z_LEVELS],
                                                              logits)),
                                    dead_at_init=bool(dead_at_init[s]) if dead_at_init else None)
    return summary


def write_latents(out_dir: Path, net, val: dict, labels: np.ndarray, names, dead_at_init) -> dict:
    """latents.png (mu_s per label level, box + strip) and latents.json (latent_summary)."""
    plt = pyplot()
    summary = latent_summary(net, val, labels, names, dead_at_init)
    mu = val["_mu"]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    jitter = np.random.default_rng(0)  # plotting only; not part of training randomness
    for s, name in enumerate(names):
        ax = axes[0, s]
        levels = [lv for lv in paper.WEAK_LABEL_LEVELS if np.any(labels[:, s] == lv)]
        groups = [mu[labels[:, s] == lv, s] for lv in levels]
        ax.boxplot(groups, positions=range(len(levels)), widths=0.5, showfliers=False)
        for i, g in enumerate(groups):
            pick = g[jitter.choice(g.size, min(g.size, 300), replace=False)] if g.size else g
            ax.plot(i + jitter.uniform(-0.15, 0.15, pick.size), pick, ".", alpha=0.3, ms=3)
        ax.set_xticks(range(len(levels)),
                      [f"{paper.LEVEL_NAMES.get(name, ('0', '.5', '1'))[paper.WEAK_LABEL_LEVELS.index(lv)]}"
                       f"\n(y={lv})" for lv in levels])
        dim = summary["per_dim"][f"z{s + 1}"]
        ax.set_ylabel(f"mu of z{s + 1} (val windows)")
        ax.set_title(f"z{s + 1} <-> {name}: Spearman {dim['spearman'][name]:.2f}\n"
                     f"sigma {dim['sigma']:.2f}, KL {dim['kl']:.2f}", fontsize=9)
    save_figure(out_dir / "latents.png", fig)
    write_json(out_dir / "latents.json", summary)
    return summary


# The Spearman coefficients are rank statistics over the validation windows: last-bit float
# differences between CPUs reorder near-tied mu and move them by steps, not by rounding. Measured:
# the committed weights' Spearmans recomputed on another host of the same kind (AMD EPYC, AVX512)
# differ by up to 3.4e-5 (wiping and pick-and-place, all eight models), every other number within
# rtol 1e-5 / atol 1e-6. A stale latents.json moves them by hundredths.
SPEARMAN_ATOL = 1e-4


def compare_latents(old: dict, new: dict, path: Path, rtol: float = 1e-5, atol: float = 1e-6) -> float:
    """Largest absolute difference between two latents.json trees; StageError if any number
    differs beyond rtol/atol (float noise across CPUs; a Spearman beyond SPEARMAN_ATOL) or the
    keys differ."""
    worst = 0.0

    def walk(a, b, where):
        nonlocal worst
        if isinstance(a, dict) and isinstance(b, dict):
            if set(a) != set(b):
                raise StageError(f"{path}: keys differ at {where or 'top'}: {sorted(a)} vs {sorted(b)}")
            for k in a:
                walk(a[k], b[k], f"{where}.{k}" if where else k)
        elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
            if not (np.isnan(a) and np.isnan(b)):
                worst = max(worst, abs(a - b))
                tol = max(atol, SPEARMAN_ATOL) if "spearman" in where.split(".") else atol
                if not np.isclose(a, b, rtol=rtol, atol=tol):
                    raise StageError(f"{path}: {where} is {a} in the file, {b} from the model")
        elif a != b:
            raise StageError(f"{path}: {where} is {a!r} in the file, {b!r} from the model")
    walk(old, new, "")
    return worst


def latents_moved(last: dict, evaluated: dict) -> list[str]:
    """The latent dims that open (KL above paper.KL_OPEN) or close under the evaluated weights."""
    out = []
    for dim, e in evaluated["per_dim"].items():
        before, after = last["per_dim"][dim]["kl"], e["kl"]
        if (before > paper.KL_OPEN) != (after > paper.KL_OPEN):
            out.append(f"{dim} {'opens' if after > paper.KL_OPEN else 'closes'} "
                       f"(KL {before:.3g} -> {after:.3g} nats)")
    return out
