"""The four policies: CVAE-LSTM, ACT and their "Proposed" variants with weak-label predictors.

All four are CVAEs over an action sequence A_t = [s_t .. s_{t+W-1}] (B, W=50, 24) of *normalised*
states, conditioned on s_t = A_t[:, 0] (Section "Policy Learning"). The encoder gives (mu, logvar)
of z (dim 3); the decoder reconstructs A_t from (z, s_t). The proposed variants add one small MLP
per constrained latent z^c_s that predicts the weak label y_s (Section "Disentangled
Representation Learning", Table "Hyperparameters of the weak-label predictor").

Public API
    MODEL_ARCH                      model name -> "act" | "cvae_lstm"
    default_model_args(name)        dict of constructor arguments (paper sizes)
    build_model(name, **args)       -> CVAEPolicyNet (CVAELSTM or ACT)
    compute_losses(net, A, labels, weights, label_input, rec_reduction) -> loss terms (eq. (loss))
    kl_divergence(mu, logvar), kl_per_dim(mu, logvar), reconstruction_loss(A_hat, A, reduction),
    modifier_loss(logits, labels)
    save_checkpoint(path, ckpt) / load_checkpoint(path, model_name=None, task=None)
    load_policy(path, device="cpu") -> Policy;  Policy.predict(states (B,24) raw, z (B,3)) -> (B,W,24) raw
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from common import paper
from common.io import StageError, write_atomic

CHECKPOINT_FORMAT = "corl25-disentangled-policy/1"
MODEL_ARCH = {"act": "act", "act_proposed": "act", "cvae_lstm": "cvae_lstm",
              "cvae_lstm_proposed": "cvae_lstm"}


def is_proposed(model_name: str) -> bool:
    return model_name.endswith("_proposed")


def default_model_args(model_name: str) -> dict:
    """Constructor arguments with the paper's sizes (Tables "Hyperparameters of ACT"/"of CVAE-LSTM")."""
    if model_name not in MODEL_ARCH:
        raise StageError(f"unknown model {model_name!r}; expected one of {', '.join(paper.MODELS)}")
    common = dict(state_dim=paper.STATE_DIM, window=paper.WINDOW, latent_dim=paper.LATENT_DIM,
                  n_constrained=paper.N_CONSTRAINED if is_proposed(model_name) else 0,
                  output=paper.DECODER_OUTPUT)
    if MODEL_ARCH[model_name] == "act":
        return dict(common, d_model=paper.ACT_HIDDEN_DIM, n_heads=paper.ACT_HEADS,
                    ff_dim=paper.ACT_FEEDFORWARD_DIM, enc_layers=paper.ACT_ENCODER_LAYERS,
                    dec_layers=paper.ACT_DECODER_LAYERS, dropout=paper.ACT_DROPOUT)
    return dict(common, hidden=paper.LSTM_HIDDEN_DIM, enc_layers=paper.LSTM_ENCODER_LAYERS,
                dec_layers=paper.LSTM_DECODER_LAYERS)


class LabelPredictor(nn.Module):
    """One weak-label MLP per constrained latent: 1 -> 3 -> 3 -> 1 with ReLU, outputs a logit."""

    def __init__(self):
        super().__init__()
        h1, h2 = paper.LABEL_MLP_HIDDEN
        self.net = nn.Sequential(nn.Linear(paper.LABEL_MLP_INPUT, h1), nn.ReLU(),
                                 nn.Linear(h1, h2), nn.ReLU(), nn.Linear(h2, paper.LABEL_MLP_OUTPUT))

    def forward(self, z_s: torch.Tensor) -> torch.Tensor:  # (B, 1) -> (B,)
        return self.net(z_s).squeeze(-1)


class CVAEPolicyNet(nn.Module):
    """Shared CVAE logic; subclasses define encode(A) -> (mu, logvar) and decode(z, s_t) -> A_hat."""

    def __init__(self, latent_dim: int, n_constrained: int, output: str = paper.DECODER_OUTPUT):
        super().__init__()
        if output not in paper.DECODER_OUTPUTS:
            raise ValueError(f"decoder output {output!r}; valid: {', '.join(paper.DECODER_OUTPUTS)}")
        self.latent_dim = latent_dim
        self.n_constrained = n_constrained
        self.output = output
        # Only the constrained coordinates z^c_1..z^c_S get a predictor; z^u has none (eq. (z)).
        self.label_heads = nn.ModuleList(LabelPredictor() for _ in range(n_constrained))

    def decode_module(self) -> nn.Module:
        """The decoder (z, s_t) -> A_hat as a module of its own (what Policy traces)."""
        return _Decode(self).eval()

    def emit(self, s_t: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The decoder's last layer y (B, W, D) as A_hat: the states themselves ("absolute") or an
        offset from the conditioning state s_t ("offset"); paper.CHOICES["decoder_output"]."""
        return y if self.output == "absolute" else s_t.unsqueeze(1) + y

    def label_logits(self, mu: torch.Tensor) -> torch.Tensor:
        """(B, latent) -> (B, S) logits y_hat_s, one MLP per constrained coordinate."""
        return torch.stack([head(mu[:, s:s + 1]) for s, head in enumerate(self.label_heads)], -1)

    def forward(self, A: torch.Tensor, label_input: str = paper.LABEL_INPUT,
                s_t: torch.Tensor | None = None) -> dict:
        """A: (B, W, D) normalised -> dict(A_hat (B,W,D), mu, logvar (B,Z), z (B,Z), logits (B,S)).
        The decoder's condition is s_t (B, D), by default A[:, 0] (A_t starts at s_t).

        In training z is sampled (reparameterisation), in eval mode z = mu. `label_input` says
        what the weak-label MLPs read in training: "sample" (z^c_s, the paper's text) or "mu"
        (the earlier reading, kept for the ablation); in eval mode both are mu.
        """
        if label_input not in paper.LABEL_INPUTS:
            raise ValueError(f"label_input {label_input!r}; valid: {', '.join(paper.LABEL_INPUTS)}")
        mu, logvar = self.encode(A)  # (B, Z) each
        if self.training:  # reparameterisation; eps from the torch RNG seeded by the run
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        else:
            z = mu
        A_hat = self.decode(z, A[:, 0] if s_t is None else s_t)
        out = dict(A_hat=A_hat, mu=mu, logvar=logvar, z=z)
        if self.n_constrained:
            # "Each constrained latent variable z_s^c is fed into a multi-layer perceptron"
            # (Section "Disentangled Representation Learning"), and z is the sample the decoder
            # reconstructs from (Section "Policy Learning"): paper.CHOICES["label_mlp_input"].
            out["logits"] = self.label_logits(z if label_input == "sample" else mu)
        return out


class CVAELSTM(CVAEPolicyNet):
    """CVAE-LSTM: 3-layer LSTM encoder, 3-layer LSTM decoder, hidden 256, one FC output layer."""

    def __init__(self, state_dim=24, window=50, latent_dim=3, n_constrained=0, hidden=256,
                 enc_layers=3, dec_layers=3, output=paper.DECODER_OUTPUT):
        super().__init__(latent_dim, n_constrained, output)
        self.window, self.hidden, self.dec_layers = window, hidden, dec_layers
        self.encoder = nn.LSTM(state_dim, hidden, enc_layers, batch_first=True)
        self.to_latent = nn.Linear(hidden + state_dim, 2 * latent_dim)  # [h_T, s_t] -> mu, logvar
        # Choice: [z, s_t] enters the decoder twice: a linear map gives the initial (h0, c0) of
        # every decoder layer, and [z, s_t] is also the input at every one of the W steps. The
        # decoder is not autoregressive (no exposure bias, one LSTM call per chunk, so batch-1
        # inference stays a few ms); the constant input keeps the condition from fading over 50
        # steps, the initial state lets the very first outputs depend on it.
        self.init_state = nn.Linear(latent_dim + state_dim, 2 * dec_layers * hidden)
        self.decoder = nn.LSTM(latent_dim + state_dim, hidden, dec_layers, batch_first=True)
        self.out = nn.Linear(hidden, state_dim)  # the one fully connected output layer

    def encode(self, A):
        h, _ = self.encoder(A)  # (B, W, H)
        stats = self.to_latent(torch.cat([h[:, -1], A[:, 0]], -1))  # (B, 2Z)
        return stats.chunk(2, -1)

    def decode(self, z, s_t):
        b = z.shape[0]
        cond = torch.cat([z, s_t], -1)  # (B, Z+D)
        h0, c0 = self.init_state(cond).view(b, 2, self.dec_layers, self.hidden).permute(
            1, 2, 0, 3).contiguous().unbind(0)  # each (L, B, H)
        y, _ = self.decoder(cond.unsqueeze(1).expand(b, self.window, cond.shape[-1]), (h0, c0))
        return self.emit(s_t, self.out(y))  # (B, W, D)


class ACT(CVAEPolicyNet):
    """ACT (Zhao et al. 2023) at the paper's sizes: d_model 48, FF 192, 4 heads, 2 enc / 3 dec layers."""

    def __init__(self, state_dim=24, window=50, latent_dim=3, n_constrained=0, d_model=48,
                 n_heads=4, ff_dim=192, enc_layers=2, dec_layers=3, dropout=0.1,
                 output=paper.DECODER_OUTPUT):
        super().__init__(latent_dim, n_constrained, output)
        self.window = window

        def enc_layer():
            return nn.TransformerEncoderLayer(d_model, n_heads, ff_dim, dropout, batch_first=True)

        # CVAE encoder over [CLS, s_t, A_t] (as in original ACT: [CLS, qpos, actions]).
        # Choice: the paper gives one "Encoder layers" value; we use it for the CVAE encoder too.
        self.cls = nn.Parameter(torch.zeros(1, 1, d_model))
        self.enc_state_proj = nn.Linear(state_dim, d_model)
        self.enc_action_proj = nn.Linear(state_dim, d_model)
        self.enc_pos = nn.Parameter(torch.randn(1, window + 2, d_model) * 0.02)
        self.cvae_encoder = nn.TransformerEncoder(enc_layer(), enc_layers, enable_nested_tensor=False)
        self.to_latent = nn.Linear(d_model, 2 * latent_dim)
        # Policy: memory tokens from z and s_t -> transformer encoder -> decoder with W queries.
        self.z_proj = nn.Linear(latent_dim, d_model)
        self.state_proj = nn.Linear(state_dim, d_model)
        self.mem_pos = nn.Parameter(torch.randn(1, 2, d_model) * 0.02)
        self.encoder = nn.TransformerEncoder(enc_layer(), enc_layers, enable_nested_tensor=False)
        self.queries = nn.Parameter(torch.randn(1, window, d_model) * 0.02)  # DETR-style, learned
        # Note: the original ACT code builds a 7-layer decoder but returns only the first layer's
        # output (its decoder bug); nn.TransformerDecoder here runs all 3 layers in sequence.
        # Note: DETR adds the query embedding as a positional term in every layer with tgt = 0;
        # we feed the learned queries once as tgt, which is equivalent in capacity and simpler.
        self.decoder = nn.TransformerDecoder(
            nn.TransformerDecoderLayer(d_model, n_heads, ff_dim, dropout, batch_first=True),
            dec_layers)
        self.head = nn.Linear(d_model, state_dim)

    def encode(self, A):
        b = A.shape[0]
        tokens = torch.cat([self.cls.expand(b, -1, -1), self.enc_state_proj(A[:, :1]),
                            self.enc_action_proj(A)], 1) + self.enc_pos  # (B, W+2, d)
        h = self.cvae_encoder(tokens)  # (B, W+2, d)
        return self.to_latent(h[:, 0]).chunk(2, -1)  # CLS token -> mu, logvar (B, Z)

    def decode(self, z, s_t):
        b = z.shape[0]
        memory = torch.stack([self.z_proj(z), self.state_proj(s_t)], 1) + self.mem_pos  # (B, 2, d)
        memory = self.encoder(memory)
        y = self.decoder(self.queries.expand(b, -1, -1), memory)  # (B, W, d)
        return self.emit(s_t, self.head(y))  # (B, W, D)


def build_model(model_name: str, **args) -> CVAEPolicyNet:
    if model_name not in MODEL_ARCH:
        raise StageError(f"unknown model {model_name!r}; expected one of {', '.join(paper.MODELS)}")
    cls = ACT if MODEL_ARCH[model_name] == "act" else CVAELSTM
    return cls(**(args or default_model_args(model_name)))


# --------------------------------------------------------------------------------------------
# Losses, eq. (L_rec), (L_kl), (cel1), (cel2), (loss)
# --------------------------------------------------------------------------------------------
def reconstruction_loss(A_hat: torch.Tensor, A: torch.Tensor,
                        reduction: str = paper.REC_REDUCTION) -> torch.Tensor:
    """eq. (L_rec) (1/W) sum_j (s_{t+j} - s_hat_{t+j})^2 on normalised states, mean over the batch.

    reduction "sum": the square of a state vector is its squared norm, summed over the 24 dims;
    "mean": averaged over them (24x smaller). paper.CHOICES["rec_reduction"] says which is used.
    """
    if reduction not in paper.REC_REDUCTIONS:
        raise ValueError(f"rec reduction {reduction!r}; valid: {', '.join(paper.REC_REDUCTIONS)}")
    sq = (A_hat - A).pow(2)  # (B, W, D)
    return sq.sum(-1).mean() if reduction == "sum" else sq.mean()


def kl_per_dim(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu_k, sigma_k^2) || N(0, 1)) per latent dim k: (B, Z)."""
    return -0.5 * (1 + logvar - mu.pow(2) - logvar.exp())


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """eq. (L_kl) KL(N(mu, sigma^2) || N(0, I)): summed over latent dims, mean over the batch."""
    return kl_per_dim(mu, logvar).sum(-1).mean()


def modifier_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """eq. (cel2): sum over the S constrained latents of the BCE-with-logits (each mean over batch)."""
    return F.binary_cross_entropy_with_logits(logits, labels, reduction="none").mean(0).sum()


def compute_losses(net: CVAEPolicyNet, A: torch.Tensor, labels: torch.Tensor | None,
                   weights: tuple, label_input: str = paper.LABEL_INPUT,
                   rec_reduction: str = paper.REC_REDUCTION,
                   s_t: torch.Tensor | None = None) -> dict:
    """Forward + eq. (loss) = alpha L_rec + beta L_kl (+ gamma L_modi). Returns tensors by name.
    s_t: the decoder's condition where A does not start with it (paper.TARGETS' "leader")."""
    alpha, beta, gamma = weights
    out = net(A, label_input=label_input, s_t=s_t)
    rec = reconstruction_loss(out["A_hat"], A, rec_reduction)
    kl = kl_divergence(out["mu"], out["logvar"])
    terms = dict(rec=rec, kl=kl)
    total = alpha * rec + beta * kl
    if net.n_constrained:
        if gamma is None or labels is None:
            raise ValueError("a proposed model needs gamma and weak labels")
        terms["modi"] = modifier_loss(out["logits"], labels[:, :net.n_constrained])
        total = total + gamma * terms["modi"]
    terms["total"] = total
    terms["mu"] = out["mu"]
    terms["logvar"] = out["logvar"]
    return terms


# --------------------------------------------------------------------------------------------
# Checkpoints: only tensors and primitive containers, so torch.load(weights_only=True) reads them
# --------------------------------------------------------------------------------------------
REQUIRED_KEYS = ("format", "model_name", "task", "model_args", "state_dict", "config", "mean",
                 "std", "label_names", "seed", "git_revision", "step", "budget")


def save_checkpoint(path: Path, ckpt: dict) -> Path:
    """Write a checkpoint dict atomically (temporary name in the same folder, then rename)."""
    return write_atomic(path, lambda p: torch.save(ckpt, p))


def weights_digest(state: dict) -> str:
    """A short sha256 of a state dict's names and tensor bytes: which weights a record was made
    with (the same weights give the same digest whatever file holds them)."""
    h = hashlib.sha256()
    for k in sorted(state):
        h.update(k.encode())
        h.update(state[k].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def load_checkpoint(path: Path, model_name: str | None = None, task: str | None = None,
                    device: str = "cpu") -> tuple[dict, CVAEPolicyNet]:
    """Read and validate a checkpoint; return (ckpt dict, model with its weights). StageError if bad."""
    path = Path(path)
    if not path.exists():
        raise StageError(f"missing checkpoint {path} (run 03_train.py first)")
    try:
        ckpt = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # unpickling error, truncated zip, foreign object: all "not ours"
        first = str(err).splitlines()[0][:160] if str(err) else type(err).__name__
        raise StageError(f"{path}: not a readable checkpoint ({first}); re-run 03_train.py") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise StageError(f"{path}: not a {CHECKPOINT_FORMAT} checkpoint; re-run 03_train.py")
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise StageError(f"{path}: checkpoint lacks {', '.join(missing)}; re-run 03_train.py")
    name = ckpt["model_name"]
    if model_name is not None and name != model_name:
        raise StageError(f"{path}: checkpoint is for model {name!r}, expected {model_name!r}")
    if task is not None and ckpt["task"] != task:
        raise StageError(f"{path}: checkpoint is for task {ckpt['task']!r}, expected {task!r}")
    if name not in MODEL_ARCH:
        raise StageError(f"{path}: unknown model name {name!r} in checkpoint")
    expected = default_model_args(name)
    args = ckpt["model_args"]
    if isinstance(args, dict) and "output" not in args:  # written before the choice was an option
        args = dict(args, output="offset")
    if not isinstance(args, dict) or set(args) != set(expected):
        raise StageError(f"{path}: model_args {sorted(args) if isinstance(args, dict) else args} "
                         f"do not match {name}'s {sorted(expected)}")
    try:
        net = build_model(name, **args)
        net.load_state_dict(ckpt["state_dict"], strict=True)
    except (RuntimeError, TypeError, ValueError) as err:
        raise StageError(f"{path}: weights do not fit {name} with {args}: "
                         f"{str(err).splitlines()[0][:200]}") from None
    for key in ("mean", "std"):
        stat = ckpt[key]
        if not (torch.is_tensor(stat) and stat.shape == (args["state_dim"],)
                and torch.isfinite(stat).all()):
            raise StageError(f"{path}: normalisation {key} is not a finite ({args['state_dim']},) tensor")
    if not bool((ckpt["std"] > 0).all()):
        raise StageError(f"{path}: normalisation std has non-positive entries")
    return ckpt, net.to(device)


# The decoder runs in float64 at evaluation (paper.CHOICES["eval_numerics"]): the float32 weights,
# widened, compute the same function to about 1e-7, and what another CPU's kernels change in its
# last bits (about 1e-15 here, against 1e-6 in float32) is then below the command's quantum
# (common/evaluate/rollout.py COMMAND_QUANTUM), so the rollouts do not depend on the CPU.
EVAL_DTYPE = torch.float64

# A rollout's outcome must not depend on the other rollouts in its batch. In float32 a row of a
# batched decoder call was bit for bit the same in every batch of 5 rows or more, whatever the other
# rows held, at 1 or 2 threads, for both decoders (ACT from 5, CVAE-LSTM from 2); batches of 1 to 4
# took other kernels and differed in the last bits, which a marginal grasp can amplify. So a call
# with fewer rows is padded to MIN_BATCH. In float64 rows agree to about 1e-15 in any batch, and the
# command grid makes that the same command (tests/evaluate/test_closed_loop.py: the committed
# weights in batches of 1 to 50, and a closed-loop rollout alone against the same inside a batch).
MIN_BATCH = 8


class Policy:
    """Inference wrapper used by the rollout stage: raw states + z_cmd -> raw action sequence.

    The decoder alone runs (no encoder): normalise s_t with the checkpoint's statistics, decode
    with the given z, denormalise.
    """

    def __init__(self, ckpt: dict, net: CVAEPolicyNet, device: str = "cpu", trace: bool = True,
                 dtype: torch.dtype = EVAL_DTYPE):
        self.model_name: str = ckpt["model_name"]
        self.task: str = ckpt["task"]
        self.window: int = int(ckpt["model_args"]["window"])
        self.latent_dim: int = int(ckpt["model_args"]["latent_dim"])
        self.label_names = tuple(ckpt["label_names"])
        self.step = int(ckpt["step"])
        self.device = torch.device(device)
        self.dtype = dtype
        self._np_dtype = torch.empty(0, dtype=dtype).numpy().dtype  # predict's input arrays
        self.net = net.to(self.device, dtype).eval()
        self.mean = ckpt["mean"].to(self.device, dtype)
        self.std = ckpt["std"].to(self.device, dtype)
        self.trace = trace
        self._traced: dict[int, Any] = {}  # batch size -> traced decoder

    def _decoder(self, batch: int):
        # Tracing removes Python/nn.Module dispatch overhead, which dominates a batch-1 call of
        # these tiny networks; one trace per batch size keeps shapes fixed inside each graph.
        if not self.trace:
            return self.net.decode
        if batch not in self._traced:
            z0 = torch.zeros(batch, self.latent_dim, device=self.device, dtype=self.dtype)
            s0 = torch.zeros(batch, self.mean.shape[0], device=self.device, dtype=self.dtype)
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # LSTM shape-check and jit.freeze notices
                self._traced[batch] = torch.jit.freeze(torch.jit.trace(self.net.decode_module(),
                                                                       (z0, s0), check_trace=False))
        return self._traced[batch]

    def predict(self, states: np.ndarray, z: np.ndarray) -> np.ndarray:
        """states (B, 24) raw, z (B, 3) -> (B, W, 24) raw predicted action sequence A_hat_t."""
        states = np.asarray(states, dtype=self._np_dtype)
        z = np.asarray(z, dtype=self._np_dtype)
        if states.ndim != 2 or states.shape[1] != self.mean.shape[0]:
            raise ValueError(f"states must be (B, {self.mean.shape[0]}), got {states.shape}")
        if z.shape != (states.shape[0], self.latent_dim):
            raise ValueError(f"z must be ({states.shape[0]}, {self.latent_dim}), got {z.shape}")
        n = states.shape[0]
        if n < MIN_BATCH:  # pad with copies of the first row: see MIN_BATCH
            states = np.concatenate([states, np.repeat(states[:1], MIN_BATCH - n, axis=0)])
            z = np.concatenate([z, np.repeat(z[:1], MIN_BATCH - n, axis=0)])
        decoder = self._decoder(states.shape[0])
        with torch.inference_mode():
            s = (torch.from_numpy(states).to(self.device) - self.mean) / self.std
            A_hat = decoder(torch.from_numpy(z).to(self.device), s)
            return (A_hat * self.std + self.mean).cpu().numpy()[:n]


class _Decode(nn.Module):
    """The decoder as its own module (for tracing): (z, s_t) -> A_hat."""

    def __init__(self, net: CVAEPolicyNet):
        super().__init__()
        self.net = net

    def forward(self, z, s_t):
        return self.net.decode(z, s_t)


def load_policy(path: Path, device: str = "cpu", trace: bool = True,
                dtype: torch.dtype = EVAL_DTYPE) -> Policy:
    """Load a checkpoint written by 03_train.py as an inference Policy (StageError if bad)."""
    ckpt, net = load_checkpoint(path, device=device)
    return Policy(ckpt, net, device=device, trace=trace, dtype=dtype)
