"""The paper's metrics: TSR and MDE (Appendix "Evaluation Metrics Details").

MDE compares the line fitted to rollout features along one latent axis, y = c x + d, with the
reference line y = a x + b from the reference trials:  MDE = sqrt(((a-c)/a)^2 + ((b-d)/b)^2).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from common import paper


def z_to_x(z):
    """Latent command z in {-2,-1,0,1,2} -> normalised directive x in {0,.25,.5,.75,1}."""
    lo, hi = paper.Z_LEVELS[0], paper.Z_LEVELS[-1]
    return (np.asarray(z, dtype=np.float64) - lo) / (hi - lo)


def fit_line(x, y) -> tuple[float, float]:
    """Least-squares line y = slope x + intercept; needs >= 2 distinct x."""
    x = np.asarray(x, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    if x.shape != y.shape:
        raise ValueError(f"x and y differ in length: {x.size} vs {y.size}")
    if x.size < 2 or np.ptp(x) == 0.0:
        raise ValueError("a line needs at least two distinct x values")
    xm, ym = x.mean(), y.mean()
    slope = float(np.sum((x - xm) * (y - ym)) / np.sum((x - xm) ** 2))
    return slope, float(ym - slope * xm)


def reference_line(levels, features) -> tuple[float, float]:
    """(a, b): mean feature per level, then the LSQ line over those means (one point per level).

    Non-finite features are dropped first; the caller decides which trials count (05_tables.py
    passes the successful reference trials).
    """
    levels = np.asarray(levels, dtype=np.float64).ravel()
    features = np.asarray(features, dtype=np.float64).ravel()
    keep = np.isfinite(features) & np.isfinite(levels)
    levels, features = levels[keep], features[keep]
    uniq = np.unique(levels)
    means = np.array([features[levels == lv].mean() for lv in uniq])
    return fit_line(uniq, means)


def mde(a: float, b: float, c: float, d: float) -> float:
    """MDE of the fitted line (c, d) against the reference line (a, b); a, b must be non-zero."""
    if a == 0 or b == 0:
        raise ValueError(f"MDE needs a non-zero reference slope and intercept, got a={a}, b={b}")
    return math.sqrt(((a - c) / a) ** 2 + ((b - d) / b) ** 2)


def mde_for_axis(z_values, features, ref: Sequence[float]) -> float | None:
    """MDE along one latent axis from rollouts (z_k, feature); None ("--") when no line is judged.

    Only points with a finite feature count. None when fewer than paper.MDE_MIN_POINTS remain, or
    when they all share one z (no slope can be fitted, e.g. only the neutral setting succeeded).
    """
    x = z_to_x(z_values).ravel()
    y = np.asarray(features, dtype=np.float64).ravel()
    keep = np.isfinite(y) & np.isfinite(x)
    x, y = x[keep], y[keep]
    if x.size < paper.MDE_MIN_POINTS or np.ptp(x) == 0.0:
        return None
    c, d = fit_line(x, y)
    return mde(ref[0], ref[1], c, d)


def tsr(successes) -> tuple[int, int, float]:
    """(k successes, n trials, percent); percent is NaN for n = 0."""
    s = np.asarray(successes, dtype=bool).ravel()
    k, n = int(s.sum()), int(s.size)
    return k, n, (100.0 * k / n if n else float("nan"))
