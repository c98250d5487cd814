"""What a training run needs besides its loop (03_train.py): the optimizer and the forward its
config asks for (cfg: 03_train.py's TrainConfig), the windows of a split as one tensor gather,
epoch-wise shuffled batches that resume exactly, the validation pass and the learning curves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from common import paper
from common.io import pyplot, save_figure
from common.learn import models
from common.learn.dataset import WindowDataset


def make_optimizer(cfg, net, device: torch.device) -> torch.optim.Adam:
    """Adam with the paper's betas; fused on CUDA when asked (the GPU check measures it)."""
    fused = cfg.fused_adam and device.type == "cuda"
    return torch.optim.Adam(net.parameters(), lr=cfg.lr, betas=paper.ADAM_BETAS,
                            **({"fused": True} if fused else {}))


def training_forward(cfg, net, device: torch.device):
    """The module the training loss calls: net itself, or torch.compile(net) on CUDA when asked.

    The compiled module shares net's parameters, so checkpoints keep saving net's state_dict.
    Elsewhere the request falls back to eager mode with a note (compilation on this CPU was
    measured slower for training, docs/DESIGN.md)."""
    if cfg.compile == "none":
        return net
    if device.type != "cuda":
        print(f"note: --compile {cfg.compile} applies to CUDA only; training eagerly on {device.type}")
        return net
    return torch.compile(net, mode=None if cfg.compile == "default" else cfg.compile)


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

    def __init__(self, ds: WindowDataset, idx: np.ndarray, device: torch.device,
                 target: np.ndarray | None = None):
        """`target`: (N, 24) raw rows beside ds.states that the windows hold (dataset.target_rows;
        default the follower states, A_t = [s_t .. s_{t+W-1}]); the decoder's condition s_t is
        always the follower's state at the window's first row."""
        self.states = torch.from_numpy(ds.normalize(ds.states)).to(device)  # (N, 24)
        self.targets = (None if target is None or target is ds.states
                        else torch.from_numpy(ds.normalize(target)).to(device))
        self.starts = torch.from_numpy(ds.starts[idx]).to(device)  # (M,)
        self.labels = torch.from_numpy(ds.labels[idx]).to(device)  # (M, 2)
        self.offsets = torch.arange(ds.window, device=device)  # (W,)

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def get(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """(A (B, W, 24), labels (B, 2), s_t (B, 24) or None where A[:, 0] is s_t)."""
        rows = rows.to(self.starts.device)
        # index_select on flat row ids: 2x faster than advanced indexing with a (B, W) index
        flat = (self.starts[rows, None] + self.offsets).view(-1)  # (B*W,)
        source = self.states if self.targets is None else self.targets
        windows = source.index_select(0, flat).view(rows.shape[0], -1, source.shape[1])
        s_t = None if self.targets is None else self.states.index_select(0, self.starts[rows])
        return windows, self.labels[rows], s_t


@torch.no_grad()
def validate(net, val: Windows, weights, batch_size: int, cfg) -> dict:
    """Deterministic pass (eval mode: no dropout, z = mu) over the validation windows, with the
    losses read as cfg (03_train.py's TrainConfig) reads them: its label_input and rec_reduction."""
    net.eval()
    sums, mus, logvars = {}, [], []
    for start in range(0, len(val), batch_size):
        A, y, s_t = val.get(torch.arange(start, min(start + batch_size, len(val))))
        terms = models.compute_losses(net, A, y, weights, cfg.label_input, cfg.rec_reduction, s_t)
        for k, v in terms.items():
            if k not in ("mu", "logvar"):
                sums[k] = sums.get(k, 0.0) + float(v) * A.shape[0]
        mus.append(terms["mu"].float().cpu())
        logvars.append(terms["logvar"].float().cpu())
    net.train()
    out = {k: v / len(val) for k, v in sums.items()}
    out["_mu"] = torch.cat(mus).numpy()
    out["_logvar"] = torch.cat(logvars).numpy()
    return out


def write_curves(out_dir: Path, rows: list[dict], title: str) -> None:
    plt = pyplot()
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
