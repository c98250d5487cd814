"""Unit tests of common/learn/models.py: shapes, loss terms against hand computations, disentanglement
gradients, determinism, checkpoint validation and Policy.predict units."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # import common/ from the checkout

from common import paper  # noqa: E402
from common.learn import models  # noqa: E402
from common.io import StageError  # noqa: E402

torch.set_num_threads(2)
W, D, Z = paper.WINDOW, paper.STATE_DIM, paper.LATENT_DIM


def batch(b=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(b, W, D, generator=g)
    y = torch.tensor(paper.WEAK_LABEL_LEVELS)[torch.randint(0, 3, (b, 2), generator=g)]
    return A, y


@pytest.mark.parametrize("name", paper.MODELS)
def test_output_shapes_at_paper_sizes(name):
    torch.manual_seed(0)
    net = models.build_model(name)
    A, _ = batch()
    out = net(A)
    assert out["A_hat"].shape == (4, W, D)
    assert out["mu"].shape == out["logvar"].shape == out["z"].shape == (4, Z)
    assert net.decode(out["z"], A[:, 0]).shape == (4, W, D)
    if models.is_proposed(name):
        assert out["logits"].shape == (4, paper.N_CONSTRAINED)
        assert len(net.label_heads) == paper.N_CONSTRAINED  # no predictor for z^u
    else:
        assert "logits" not in out and len(net.label_heads) == 0


def test_paper_sizes():
    act = models.build_model("act")
    assert len(act.decoder.layers) == paper.ACT_DECODER_LAYERS
    assert len(act.encoder.layers) == paper.ACT_ENCODER_LAYERS
    assert act.queries.shape == (1, W, paper.ACT_HIDDEN_DIM)
    lstm = models.build_model("cvae_lstm")
    assert lstm.encoder.num_layers == lstm.decoder.num_layers == paper.LSTM_DECODER_LAYERS
    assert lstm.decoder.hidden_size == paper.LSTM_HIDDEN_DIM
    head = models.build_model("act_proposed").label_heads[0].net
    assert [m.out_features for m in head if isinstance(m, torch.nn.Linear)] == [3, 3, 1]


def test_all_act_decoder_layers_are_used():
    torch.manual_seed(0)
    net = models.build_model("act").eval()
    z, s = torch.randn(2, Z), torch.randn(2, D)
    before = net.decode(z, s)
    with torch.no_grad():
        net.decoder.layers[-1].linear2.bias.add_(1.0)  # the last layer must reach the output
    assert not torch.allclose(before, net.decode(z, s))


def test_kl_is_zero_at_the_prior():
    assert float(models.kl_divergence(torch.zeros(5, Z), torch.zeros(5, Z))) == 0.0


def test_loss_terms_match_hand_computation():
    torch.manual_seed(0)
    net = models.build_model("act_proposed").eval()  # eval: z = mu, no dropout -> deterministic
    A, y = batch(3)
    weights = (1.0, 2.0, 5.0)
    terms = models.compute_losses(net, A, y, weights)
    out = net(A)
    a_hat, a = out["A_hat"].detach().numpy(), A.numpy()
    mu, lv = out["mu"].detach().numpy(), out["logvar"].detach().numpy()
    rec = np.mean((a_hat - a) ** 2)  # mean over batch, W and the 24 dims
    kl = np.mean([sum(-0.5 * (1 + lv[i, k] - mu[i, k] ** 2 - math.exp(lv[i, k])) for k in range(Z))
                  for i in range(3)])
    modi = 0.0
    for s in range(2):
        head = net.label_heads[s].net
        vals = []
        for i in range(3):
            x = torch.tensor([[mu[i, s]]])
            logit = float(head(x).detach())
            p = 1 / (1 + math.exp(-logit))
            vals.append(-(float(y[i, s]) * math.log(p) + (1 - float(y[i, s])) * math.log(1 - p)))
        modi += np.mean(vals)
    assert float(terms["rec"].detach()) == pytest.approx(rec, rel=1e-5)
    assert float(terms["kl"].detach()) == pytest.approx(kl, rel=1e-5)
    assert float(terms["modi"].detach()) == pytest.approx(modi, rel=1e-5)
    assert float(terms["total"].detach()) == pytest.approx(rec + 2 * kl + 5 * modi, rel=1e-5)
    base = models.compute_losses(models.build_model("act").eval(), A, None, (1.0, 4.0, None))
    assert "modi" not in base


def test_modifier_loss_gradient_reaches_only_constrained_latents():
    torch.manual_seed(0)
    net = models.build_model("cvae_lstm_proposed").eval()
    A, y = batch(6)
    mu, _ = net.encode(A)
    mu = mu.detach().requires_grad_(True)
    (g_modi,) = torch.autograd.grad(models.modifier_loss(net.label_logits(mu), y), mu)
    assert torch.all(g_modi[:, 2] == 0)  # z^u has no predictor
    assert torch.all(g_modi[:, :2].abs().sum(0) > 0)
    # and the gamma term changes the gradient that reaches the encoder's mu^c in the full loss
    grads = {}
    for gamma in (0.0, 2.5):
        net.zero_grad()
        models.compute_losses(net, A, y, (1.0, 0.3, gamma))["total"].backward()
        grads[gamma] = net.to_latent.weight.grad.clone()  # rows 0..2 = mu, 3..5 = logvar
    diff = (grads[2.5] - grads[0.0]).abs().sum(1)
    assert diff[0] > 0 and diff[1] > 0 and diff[2] == 0


def test_proposed_model_overfits_one_batch():
    torch.manual_seed(0)
    net = models.build_model("act_proposed")
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    A, y = batch(16, seed=1)
    A = A.cumsum(1) * 0.1  # smooth sequences, like states
    y = (y > 0.25).float()  # y = 0.5 has a BCE floor of log 2; the extremes can be fitted
    first = None
    for _ in range(120):
        terms = models.compute_losses(net, A, y, (1.0, 0.01, 1.0))
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        first = first or {k: float(v.detach()) for k, v in terms.items() if v.dim() == 0}
    assert float(terms["rec"].detach()) < 0.5 * first["rec"]
    assert float(terms["modi"].detach()) < 0.5 * first["modi"]


def test_same_seed_same_weights():
    sd = []
    for _ in range(2):
        torch.manual_seed(123)
        sd.append(models.build_model("act_proposed").state_dict())
    assert all(torch.equal(sd[0][k], sd[1][k]) for k in sd[0])


def make_checkpoint(name, tmp_path, mean=None, std=None):
    torch.manual_seed(0)
    net = models.build_model(name)
    ckpt = dict(format=models.CHECKPOINT_FORMAT, model_name=name, task="wiping",
                model_args=models.default_model_args(name), state_dict=net.state_dict(), config={},
                mean=torch.zeros(D) if mean is None else mean,
                std=torch.ones(D) if std is None else std,
                label_names=list(paper.DIRECTIVES["wiping"]), seed=0, git_revision="test",
                step=1, budget=1)
    return models.save_checkpoint(tmp_path / f"{name}.pt", ckpt), ckpt, net


@pytest.mark.parametrize("name", ["act", "cvae_lstm_proposed"])
def test_policy_predict_is_in_raw_units(name, tmp_path):
    g = torch.Generator().manual_seed(0)
    mean, std = torch.randn(D, generator=g) * 3, torch.rand(D, generator=g) * 5 + 0.5
    path, _, net = make_checkpoint(name, tmp_path, mean, std)
    net.eval()
    states = (torch.randn(5, D, generator=g) * std + mean).numpy()
    z = np.random.default_rng(0).normal(size=(5, Z)).astype(np.float32)
    for trace in (False, True):
        policy = models.load_policy(path, trace=trace)
        assert (policy.model_name, policy.task, policy.window) == (name, "wiping", W)
        out = policy.predict(states, z)
        assert out.shape == (5, W, D) and out.dtype == np.float64  # models.EVAL_DTYPE
        with torch.no_grad():
            ref = net.decode(torch.from_numpy(z), (torch.from_numpy(states) - mean) / std)
        np.testing.assert_allclose(out, (ref * std + mean).numpy(), rtol=1e-4, atol=1e-4)
    assert policy.predict(states[:1], z[:1]).shape == (1, W, D)


def test_checkpoint_loads_with_weights_only_and_bad_ones_are_refused(tmp_path):
    path, ckpt, _ = make_checkpoint("act_proposed", tmp_path)
    assert torch.load(path, weights_only=True)["model_name"] == "act_proposed"
    with pytest.raises(StageError, match="expected 'act'"):
        models.load_checkpoint(path, model_name="act")
    with pytest.raises(StageError, match="task"):
        models.load_checkpoint(path, task="pick_and_place")
    with pytest.raises(StageError, match="missing checkpoint"):
        models.load_checkpoint(tmp_path / "nope.pt")

    def refused(mutate, match):
        bad = {k: (dict(v) if isinstance(v, dict) else v) for k, v in ckpt.items()}
        mutate(bad)
        p = models.save_checkpoint(tmp_path / "bad.pt", bad)
        with pytest.raises(StageError, match=match):
            models.load_policy(p)

    refused(lambda c: c["state_dict"].update(head_weight=torch.zeros(1)), "do not fit")
    refused(lambda c: c["state_dict"].pop("head.weight"), "do not fit")
    refused(lambda c: c["state_dict"].update({"head.weight": torch.zeros(3, 3)}), "do not fit")
    refused(lambda c: c.update(model_name="cvae_lstm"), "do not fit|model_args")
    refused(lambda c: c["model_args"].update(d_model=64), "do not fit")
    refused(lambda c: c.pop("mean"), "lacks mean")
    refused(lambda c: c.update(format="other"), "not a")
    refused(lambda c: c.update(std=torch.zeros(D)), "std")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(StageError, match="not a readable checkpoint"):
        models.load_policy(tmp_path / "junk.pt")
    torch.save({"x": np.arange(3)}, tmp_path / "pickled.pt")  # needs full unpickling: refused
    with pytest.raises(StageError, match="not a readable checkpoint"):
        models.load_policy(tmp_path / "pickled.pt")


def test_rec_loss_equals_the_hand_sum_over_state_dims():
    A = torch.arange(2 * 3 * 4, dtype=torch.float32).view(2, 3, 4) / 10
    A_hat = torch.zeros_like(A)
    # (1/W) sum_j ||s_j - s_hat_j||^2, averaged over the batch (hand loops, no reductions)
    hand = sum(sum(sum(float(A[b, j, k]) ** 2 for k in range(4)) for j in range(3)) / 3
               for b in range(2)) / 2
    assert float(models.reconstruction_loss(A_hat, A, "sum")) == pytest.approx(hand, rel=1e-6)
    assert float(models.reconstruction_loss(A_hat, A, "mean")) == pytest.approx(hand / 4, rel=1e-6)
    with pytest.raises(ValueError):
        models.reconstruction_loss(A_hat, A, "median")


class _Recorder(torch.nn.Module):
    """A weak-label head that records its input."""

    def __init__(self):
        super().__init__()
        self.seen = None

    def forward(self, x):
        self.seen = x.detach().clone()
        return x.squeeze(-1)


@pytest.mark.parametrize("name", ["act_proposed", "cvae_lstm_proposed"])
def test_label_heads_read_the_sample_in_training_and_mu_in_evaluation(name):
    torch.manual_seed(0)
    net = models.build_model(name)
    net.label_heads = torch.nn.ModuleList(_Recorder() for _ in range(paper.N_CONSTRAINED))
    A, _ = batch(8)
    out = net.train()(A, label_input="sample")
    for s, head in enumerate(net.label_heads):
        assert torch.equal(head.seen[:, 0], out["z"][:, s].detach())  # the sample ...
        assert not torch.allclose(head.seen[:, 0], out["mu"][:, s].detach())  # ... not mu
    out = net.train()(A, label_input="mu")  # the earlier reading, still selectable
    assert torch.equal(net.label_heads[0].seen[:, 0], out["mu"][:, 0].detach())
    out = net.eval()(A, label_input="sample")  # evaluation: z = mu
    assert torch.equal(net.label_heads[1].seen[:, 0], out["mu"][:, 1].detach())
