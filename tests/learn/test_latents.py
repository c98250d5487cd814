"""Unit tests of common/learn/latents.py: the Spearman against scipy, each head's orientation, dead
heads, and compare_latents (what 03_train.py --check-latents relies on)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from common import paper
from common.io import StageError
from common.learn import models
from common.learn.latents import compare_latents, dead_heads, head_orientation, spearman


def test_spearman_matches_scipy_with_tied_labels():
    from scipy.stats import spearmanr
    rng = np.random.default_rng(0)
    y = rng.choice(paper.WEAK_LABEL_LEVELS, 200)  # three levels: many ties
    x = y + rng.normal(0, 0.5, 200)
    assert spearman(x, y) == pytest.approx(spearmanr(x, y).statistic, abs=1e-12)
    assert math.isnan(spearman(x, np.zeros(200)))  # a constant label correlates with nothing


def test_axis_orientation_follows_its_head():
    head = models.LabelPredictor()
    with torch.no_grad():  # a synthetic head whose logit falls with z: -(relu(z) - relu(-z))
        for lin in head.net[::2]:
            lin.weight.zero_(), lin.bias.zero_()
        head.net[0].weight[:2, 0] = torch.tensor([1.0, -1.0])
        head.net[2].weight[0, 0], head.net[2].weight[1, 1] = 1.0, 1.0
        head.net[4].weight[0, :2] = torch.tensor([-1.0, 1.0])
    orientation, logits = head_orientation(head)
    assert orientation == -1 and logits[0] > logits[-1]
    with torch.no_grad():
        head.net[4].weight.neg_()
    assert head_orientation(head)[0] == 1


def test_a_head_with_every_relu_path_cut_is_dead():
    torch.manual_seed(0)
    net = models.build_model("act_proposed", **models.default_model_args("act_proposed")).eval()
    A = torch.randn(8, paper.WINDOW, paper.STATE_DIM)
    with torch.no_grad():
        for p in net.label_heads[0].parameters():
            p.zero_()
    dead = dead_heads(net, A, "sample")
    assert dead[0] and len(dead) == net.n_constrained
    assert dead == dead_heads(net, A, "sample")  # its own generator: the same draw every time


def test_compare_latents_allows_float_noise_and_names_what_differs():
    old = {"per_dim": {"z1": {"kl": 0.5, "spearman": {"physical": float("nan")}}}, "z1": {"directive": "physical"}}
    new = {"per_dim": {"z1": {"kl": 0.5 + 1e-9, "spearman": {"physical": float("nan")}}}, "z1": {"directive": "physical"}}
    assert compare_latents(old, new, "latents.json") == pytest.approx(1e-9)
    new["per_dim"]["z1"]["kl"] = 0.51
    with pytest.raises(StageError, match="per_dim.z1.kl"):
        compare_latents(old, new, "latents.json")
    with pytest.raises(StageError, match="keys differ"):
        compare_latents(old, {"per_dim": {}}, "latents.json")
    # a Spearman is a rank statistic: another CPU's last bits move it by steps of ~1e-5
    rho = {"per_dim": {"z1": {"kl": 0.5, "spearman": {"physical": 0.2}}}, "z1": {"directive": "physical"}}
    moved = {"per_dim": {"z1": {"kl": 0.5, "spearman": {"physical": 0.2 + 5e-5}}}, "z1": {"directive": "physical"}}
    assert compare_latents(rho, moved, "latents.json") == pytest.approx(5e-5)
    moved["per_dim"]["z1"]["spearman"]["physical"] = 0.2 + 1e-3
    with pytest.raises(StageError, match="spearman.physical"):
        compare_latents(rho, moved, "latents.json")
    moved["per_dim"]["z1"] = {"kl": 0.5 + 5e-5, "spearman": {"physical": 0.2}}  # not a Spearman
    with pytest.raises(StageError, match="per_dim.z1.kl"):
        compare_latents(rho, moved, "latents.json")
    with pytest.raises(StageError, match="z1.directive"):
        compare_latents(old, {**old, "z1": {"directive": "temporal"}}, "latents.json")
