"""Temporal ensembling of predicted action sequences, eq. (WAC) (Section "Online Inference").

At learning step t the policy predicts an action sequence A_t (W states; A_t[k] is the state at
t + k). The next commanded state is a weighted average over the chunks predicted at earlier steps,
each read at the entry that lands on t + 1:

    s_{t+1} = sum_{i=1}^{min(t, W-1)} w_i A_{t+1-i}[i] / sum_i w_i,        s_1 = A_0[1]  (t = 0)

`i` is the *age* of a prediction: i = 1 is the newest chunk A_t (paper.py, "Online inference").
As written, A_0 is used only at t = 0, and at t = 1 only A_1[1] enters. All four schemes of the
action-chunking table share this one code path; "none" is the one-hot weight w = (1, 0, ..., 0),
i.e. the newest chunk's next step alone.

Note: the original ACT ensembler weights exp(-m * i) with i counted from the *oldest* chunk; we
keep the paper's newest-first index (so exp favours the newest chunk, as 1/(i+1) and 1/log(i+1) do).
"""

from __future__ import annotations

import numpy as np

from common import paper


def weights(scheme: str, n: int, m: float = paper.EXP_WEIGHT_M) -> np.ndarray:
    """w_1..w_n (float64, shape (n,)) for `scheme`; i = 1 is the newest prediction."""
    _check_scheme(scheme)
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    age = np.arange(1, n + 1, dtype=np.float64)  # i = 1..n
    if scheme == "none":
        return (age == 1).astype(np.float64)  # no averaging: the newest chunk alone
    if scheme == "inv":
        return 1.0 / (age + 1.0)
    if scheme == "exp":
        return np.exp(-m * age)
    return 1.0 / np.log(age + 1.0)  # "invlog", eq. (WAC); the log's base cancels in the average


def _check_scheme(scheme: str) -> None:
    if scheme not in paper.WEIGHTINGS:
        raise ValueError(f"unknown weighting {scheme!r}; valid: {', '.join(paper.WEIGHTINGS)}")


class TemporalEnsembler:
    """Eq. (WAC) for a batch of B environments, with a ring buffer of the last W-1 chunks."""

    def __init__(self, scheme: str, window: int = paper.WINDOW, m: float = paper.EXP_WEIGHT_M,
                 batch: int = 1, dim: int = paper.STATE_DIM):
        _check_scheme(scheme)
        if window < 2:
            raise ValueError(f"window must be >= 2 (A_t[1] is needed), got {window}")
        self.scheme, self.window, self.m, self.batch, self.dim = scheme, window, m, batch, dim
        self._depth = window - 1  # at most W-1 chunks enter the average
        self._w = weights(scheme, self._depth, m)  # (W-1,) w_1..w_{W-1}
        self._w_cumsum = np.cumsum(self._w)  # denominators for n = 1..W-1
        self._ages = np.arange(1, self._depth + 1)  # entry index i read from the age-i chunk
        self._buf = np.zeros((self._depth, batch, window, dim))  # (W-1, B, W, D)
        self.reset()

    def reset(self) -> None:
        """Forget all chunks; the next step is t = 0."""
        self._buf[...] = 0.0
        self._head = -1  # slot of the newest chunk
        self.t = 0  # learning step of the next call

    def step(self, chunk: np.ndarray) -> np.ndarray:
        """Take A_t (B, W, D), return s_{t+1} (B, D) float64."""
        chunk = np.asarray(chunk)
        expected = (self.batch, self.window, self.dim)
        if chunk.shape != expected:
            raise ValueError(f"chunk shape {chunk.shape}, expected (B, W, D) = {expected}")
        t = self.t
        self.t += 1
        if t == 0:
            return chunk[:, 1].astype(np.float64)  # special case s_1 = A_0[1]; A_0 is not kept
        self._head = (self._head + 1) % self._depth
        self._buf[self._head] = chunk
        n = min(t, self._depth)
        used = np.flatnonzero(self._w[:n])  # ages with a weight: w_i = 0 drops its chunk entirely
        slots = (self._head - used) % self._depth  # slot of the age-i chunk, i = used + 1
        picked = self._buf[slots, :, self._ages[used]]  # (len(used), B, D): A_{t+1-i}[i]
        # (A NaN in an entry of weight 0, e.g. an old chunk of a diverged network under "none",
        # must not reach the command: 0 * NaN is NaN.)
        return np.tensordot(self._w[used], picked, axes=1) / self._w_cumsum[n - 1]
