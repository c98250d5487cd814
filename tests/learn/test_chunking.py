"""eq. (WAC): the ring-buffer ensembler against a plain loop over the formula."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # repo root, for `common`

from common import paper  # noqa: E402
from common.learn.chunking import TemporalEnsembler, weights  # noqa: E402

B, W, D, STEPS = 3, 8, 5, 120  # small W so that 120 steps cover t = 0, t < W-1 and t >= W-1


def naive(chunks: np.ndarray, scheme: str, window: int, m: float) -> np.ndarray:
    """s_{t+1} for every t straight from eq. (WAC); chunks (T, B, W, D)."""
    out = []
    for t in range(len(chunks)):
        if t == 0:
            out.append(chunks[0][:, 1])
            continue
        num, den = 0.0, 0.0
        for i in range(1, min(t, window - 1) + 1):
            if scheme == "none":
                w = 1.0 if i == 1 else 0.0
            elif scheme == "inv":
                w = 1.0 / (i + 1)
            elif scheme == "exp":
                w = np.exp(-m * i)
            else:
                w = 1.0 / np.log(i + 1)
            num = num + w * chunks[t + 1 - i][:, i]
            den += w
        out.append(num / den)
    return np.stack(out)


@pytest.mark.parametrize("scheme", paper.WEIGHTINGS)
@pytest.mark.parametrize("m", [paper.EXP_WEIGHT_M, 0.7])
def test_matches_naive_loop(scheme, m):
    rng = np.random.default_rng(0)
    chunks = rng.normal(size=(STEPS, B, W, D))
    ens = TemporalEnsembler(scheme, window=W, m=m, batch=B, dim=D)
    got = np.stack([ens.step(c) for c in chunks])
    np.testing.assert_allclose(got, naive(chunks, scheme, W, m), rtol=1e-12, atol=1e-12)


def test_first_steps_follow_the_formula():
    rng = np.random.default_rng(1)
    chunks = rng.normal(size=(3, B, W, D))
    ens = TemporalEnsembler("invlog", window=W, batch=B, dim=D)
    np.testing.assert_array_equal(ens.step(chunks[0]), chunks[0][:, 1])  # t = 0: A_0[1]
    np.testing.assert_allclose(ens.step(chunks[1]), chunks[1][:, 1])  # t = 1: only A_1[1]
    w1, w2 = 1 / np.log(2), 1 / np.log(3)  # t = 2: A_2[1] (age 1) and A_1[2] (age 2)
    np.testing.assert_allclose(ens.step(chunks[2]),
                               (w1 * chunks[2][:, 1] + w2 * chunks[1][:, 2]) / (w1 + w2))


def test_none_is_newest_next_step():
    rng = np.random.default_rng(2)
    ens = TemporalEnsembler("none", window=W, batch=B, dim=D)
    for _ in range(20):
        chunk = rng.normal(size=(B, W, D))
        np.testing.assert_array_equal(ens.step(chunk), chunk[:, 1])


def test_weights_as_specified():
    i = np.arange(1, 50)
    np.testing.assert_allclose(weights("inv", 49), 1 / (i + 1))
    np.testing.assert_allclose(weights("exp", 49), np.exp(-paper.EXP_WEIGHT_M * i))
    np.testing.assert_allclose(weights("exp", 49, m=0.5), np.exp(-0.5 * i))
    np.testing.assert_allclose(weights("invlog", 49), 1 / np.log(i + 1))
    for scheme in ("inv", "exp", "invlog"):
        assert np.all(weights(scheme, 49) > 0)
        assert np.all(np.diff(weights(scheme, 49)) < 0)  # newest (i = 1) weighs most
    np.testing.assert_array_equal(weights("none", 4), [1, 0, 0, 0])


def test_reset_restarts_at_t0():
    rng = np.random.default_rng(3)
    chunks = rng.normal(size=(30, B, W, D))
    ens = TemporalEnsembler("inv", window=W, batch=B, dim=D)
    first = np.stack([ens.step(c) for c in chunks])
    ens.reset()
    again = np.stack([ens.step(c) for c in chunks])
    np.testing.assert_array_equal(first, again)
    assert ens.t == 30


def test_errors():
    with pytest.raises(ValueError, match="none, inv, exp, invlog"):
        TemporalEnsembler("linear")
    with pytest.raises(ValueError, match="valid"):
        weights("cosine", 3)
    ens = TemporalEnsembler("inv", window=W, batch=B, dim=D)
    with pytest.raises(ValueError, match="shape"):
        ens.step(np.zeros((B, W + 1, D)))


def test_default_sizes():
    """At the paper's W = 50 and state size, each command is eq. (WAC) over the last W-1 chunks:
    chunk t holds 1000 t + k at entry k, so A_{t+1-i}[i] = 1000 (t+1-i) + i is known per age i."""
    b = 3
    ens = TemporalEnsembler("invlog", batch=b)
    k = np.arange(paper.WINDOW)[None, :, None]
    for t in range(60):
        chunk = np.broadcast_to(1000.0 * t + k + np.arange(b)[:, None, None] * 0.5,
                                (b, paper.WINDOW, paper.STATE_DIM))
        out = ens.step(chunk)
    assert out.shape == (b, paper.STATE_DIM)
    t, ages = 59, np.arange(1, paper.WINDOW)
    w = 1.0 / np.log(ages + 1.0)
    expected = (w * (1000.0 * (t + 1 - ages) + ages)).sum() / w.sum()
    np.testing.assert_allclose(out, expected + 0.5 * np.arange(b)[:, None] * np.ones(paper.STATE_DIM),
                               rtol=1e-12)


def test_entries_of_weight_zero_do_not_enter_the_command():
    """'No weight' uses the newest chunk alone: a NaN in an older chunk must not reach the
    command (with 0 * NaN in the sum it did)."""
    ens = TemporalEnsembler("none", window=5, batch=1, dim=2)
    good = np.ones((1, 5, 2))
    bad = np.full((1, 5, 2), np.nan)
    ens.step(good)  # t = 0
    ens.step(bad)  # t = 1: an old, diverged chunk
    out = ens.step(good * 2.0)  # t = 2: the newest chunk is finite
    np.testing.assert_array_equal(out, [[2.0, 2.0]])
