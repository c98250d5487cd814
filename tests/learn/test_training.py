"""Unit tests of common/learn/training.py: batches cover every window once an epoch and resume
exactly from their saved state; a batch of windows equals slicing the normalised states by hand;
the leader target (dataset.target_rows) is read from the episode files and checked against them."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from common import paper
from common.io import StageError
from common.learn import models
from common.learn.dataset import WindowDataset, target_rows
from common.learn.training import BatchSampler, Windows


def test_batches_cover_each_window_once_an_epoch_and_resume_exactly():
    sampler = BatchSampler(n=10, batch_size=3, seed=1)
    assert sampler.per_epoch == 3  # the last partial batch is dropped
    epoch = torch.cat([sampler.batch(s) for s in range(3)])
    assert len(set(epoch.tolist())) == 9
    state = sampler.state()
    ahead = [sampler.batch(s) for s in range(3, 8)]
    resumed = BatchSampler(n=10, batch_size=3, seed=99)
    resumed.load(state)
    for s, want in zip(range(3, 8), ahead):
        torch.testing.assert_close(resumed.batch(s), want)


def test_windows_gather_equals_slicing_the_normalised_states():
    W, rng = paper.WINDOW, np.random.default_rng(0)
    states = rng.normal(size=(3 * W, paper.STATE_DIM)).astype(np.float32)
    starts = np.array([0, 7, W, 2 * W], np.int64)
    ds = WindowDataset(task="wiping", states=states, starts=starts, episode=np.array([0, 0, 1, 2]),
                       labels=np.full((4, 2), 0.5, np.float32), is_train=np.ones(4, bool),
                       mean=states.mean(0), std=states.std(0), label_names=paper.DIRECTIVES["wiping"],
                       window=W, stride=1, meta={}, row_episode=np.repeat([0, 1, 2], W))
    windows = Windows(ds, np.array([1, 3]), torch.device("cpu"))
    A, y, s_t = windows.get(torch.tensor([1, 0]))
    for row, start in zip(range(2), (2 * W, 7)):
        np.testing.assert_allclose(A[row].numpy(), (states[start:start + W] - ds.mean) / ds.std, rtol=1e-6)
    assert len(windows) == 2 and y.shape == (2, 2) and s_t is None  # A[:, 0] is s_t

    # another target (the leader's rows): the windows hold it, s_t stays the follower's first row
    target = states[::-1].copy()
    A, _, s_t = Windows(ds, np.array([1, 3]), torch.device("cpu"), target).get(torch.tensor([1, 0]))
    for row, start in zip(range(2), (2 * W, 7)):
        np.testing.assert_allclose(A[row].numpy(), (target[start:start + W] - ds.mean) / ds.std, rtol=1e-6)
        np.testing.assert_allclose(s_t[row].numpy(), (states[start] - ds.mean) / ds.std, rtol=1e-6)


def test_leader_target_is_the_episodes_leader_command_and_conditions_on_the_follower(tmp_path):
    W, rng = paper.WINDOW, np.random.default_rng(1)
    follower = rng.normal(size=(2 * W, paper.STATE_DIM)).astype(np.float32)
    leader = rng.normal(size=(2 * W, paper.STATE_DIM)).astype(np.float32)
    sources = []
    for e in (0, 3):  # episode ids are the files' numbers, not their order
        path = tmp_path / f"episode_{e:04d}.npz"
        rows = slice(0, W) if e == 0 else slice(W, 2 * W)
        np.savez(path, state=follower[rows], leader_state=leader[rows])
        sources.append(str(path))
    ds = WindowDataset(task="wiping", states=follower, starts=np.array([0, W]), episode=np.array([0, 3]),
                       labels=np.full((2, 2), 0.5, np.float32), is_train=np.ones(2, bool),
                       mean=follower.mean(0), std=follower.std(0), label_names=paper.DIRECTIVES["wiping"],
                       window=W, stride=1, meta={"sources": sources}, row_episode=np.repeat([0, 3], W))
    assert target_rows(ds, "follower") is ds.states
    got = target_rows(ds, "leader")
    np.testing.assert_array_equal(got[:, :16], leader[:, :16])  # q, dq as recorded
    np.testing.assert_array_equal(got[:, 16:], -leader[:, 16:])  # the leader's torque enters negated

    # the decoder is conditioned on the follower's s_t, not on the target's first row
    torch.manual_seed(0)
    net = models.build_model("act").eval()
    A, _, s_t = Windows(ds, np.array([0, 1]), torch.device("cpu"), got).get(torch.tensor([0, 1]))
    own = models.compute_losses(net, A, None, (1.0, 4.0, None))["rec"]
    cond = models.compute_losses(net, A, None, (1.0, 4.0, None), s_t=s_t)["rec"]
    assert not torch.allclose(own, cond)
    same = models.compute_losses(net, A, None, (1.0, 4.0, None), s_t=A[:, 0])["rec"]
    torch.testing.assert_close(same, own)

    np.savez(sources[1], state=follower[W:] + 1, leader_state=leader[W:])  # re-collected demos
    with pytest.raises(StageError, match="differ from the dataset"):
        target_rows(ds, "leader")
    with pytest.raises(StageError, match="target"):
        target_rows(ds, "teacher")
