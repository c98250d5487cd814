"""Unit tests of common/learn/training.py: batches cover every window once an epoch and resume
exactly from their saved state; a batch of windows equals slicing the normalised states by hand."""

from __future__ import annotations

import numpy as np
import torch

from common import paper
from common.learn.dataset import WindowDataset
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
    A, y = windows.get(torch.tensor([1, 0]))
    for row, start in zip(range(2), (2 * W, 7)):
        np.testing.assert_allclose(A[row].numpy(), (states[start:start + W] - ds.mean) / ds.std, rtol=1e-6)
    assert len(windows) == 2 and y.shape == (2, 2)
