"""The paper's metrics: TSR and MDE (Appendix "Evaluation Metrics Details").

MDE compares the line fitted to rollout features along one latent axis, y = c x + d, with the
reference line y = a x + b from the reference trials:  MDE = sqrt(((a-c)/a)^2 + ((b-d)/b)^2).
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple, Sequence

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


# ------------------------------------------------------------------------ intervals (verdicts)
# Choice (paper.CHOICES "intervals"): the paper reports points only. Every TSR of independent
# trials carries a Wilson 95% interval; every grid cell (TSR or MDE) a percentile bootstrap over
# the matched sets of initial conditions, the independent unit of the grid.
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


# Student t's 97.5% quantile by degrees of freedom, for intervals over a few training seeds; t975
# gives the same quantile, rounded the same way (3 decimals), beyond the table (scipy's exact ppf).
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def t975(df: int) -> float:
    """Student t's 97.5% quantile at df degrees of freedom (>= 1), to 3 decimals: T975's entry, or
    scipy's ppf beyond it (25 trainings, df 24: 2.064)."""
    if df < 1:
        raise ValueError(f"t975: {df} degrees of freedom; at least 1")
    if df in T975:
        return T975[df]
    from scipy.stats import t as student_t
    return round(float(student_t.ppf(0.975, df)), 3)


def t_interval(values) -> tuple[float, float]:
    """95% Student t interval of the mean of a few values (one per training seed): mean +-
    t sd / sqrt n (with 3 seeds, 4.30 sd / sqrt 3); (nan, nan) for fewer than 2 values."""
    values = np.asarray(list(values), float)
    n = len(values)
    if n < 2:
        return float("nan"), float("nan")
    m, half = float(values.mean()), t975(n - 1) * float(values.std(ddof=1)) / math.sqrt(n)
    return m - half, m + half


# The "3 seeds within 20 points" criterion (issue 34's done-when): the widest range, in TSR points,
# of the 3 training seeds' 50-start TSRs at which one seed represents the model.
SEEDS_WITHIN_PTS = 20.0

# Beyond the criterion: how many trainings a TSR pooled over them needs to be known to +-HALF_WIDTH_PTS
# points (a 95% Student t interval, trainings_for_halfwidth), at the spread the trainings showed.
HALF_WIDTH_PTS = 10.0

# The TSR each model is to reach on the 50 evaluation starts, in each seed (the same done-when):
# stated in the docs, which name this constant; no table's verdict reads it.
TSR_TARGETS = {"pick_and_place": 90.0, "wiping": 95.0}

# A lever on the trainings against the committed setting (paper.CHOICES "step_budget" and
# "demos_per_combination"): the candidate needs at least LEVER_GAIN more pooled development-start
# successes (of 300: 2 models x 3 seeds x 50 starts), and no model's seed range (max - min
# successes over its seeds) may grow by more than LEVER_RANGE_GROWTH.
LEVER_GAIN = 10
LEVER_RANGE_GROWTH = 5


class LeverTest(NamedTuple):
    adopt: bool
    gain_ok: bool
    range_ok: bool
    pooled_base: int
    pooled_cand: int
    ranges: dict  # model -> (seed range of the base, seed range of the candidate), in successes
    gain: int
    growth: int
    within: int | None = None  # (b) also holds for a model whose candidate range is at most this

    def why(self, rollouts: int) -> str:
        """The (a)/(b) clause of a rule's line, `rollouts` the base's rollouts in all."""
        spread = "; ".join(f"{paper.MODEL_LABELS[m]} {a} -> {b}" for m, (a, b) in sorted(self.ranges.items()))
        alt = "" if self.within is None else f", or be {self.within} at most"
        return (f"(a) {'met' if self.gain_ok else 'not met'}: {self.pooled_cand} against "
                f"{self.pooled_base} successes of {rollouts} (needs +{self.gain}); (b) "
                f"{'met' if self.range_ok else 'not met'}: seed range of successes {spread} (may "
                f"grow by {self.growth} at most{alt})")


def lever_test(base: dict, cand: dict, gain: int = LEVER_GAIN,
               growth: int = LEVER_RANGE_GROWTH, within: int | None = None) -> LeverTest:
    """The (a)/(b) test of a candidate against the base: `base` and `cand` map each model to its
    seeds' successes (the same models; every seed's count, in any order). With `within`, (b) also
    holds for a model whose candidate seeds lie within that many successes."""
    if set(base) != set(cand) or not base:
        raise ValueError(f"lever_test: models differ or none: {sorted(base)} vs {sorted(cand)}")
    spread = lambda xs: int(max(xs) - min(xs))  # noqa: E731
    ranges = {m: (spread(base[m]), spread(cand[m])) for m in base}
    pb = int(sum(sum(v) for v in base.values()))
    pc = int(sum(sum(v) for v in cand.values()))
    gain_ok = pc >= pb + gain
    range_ok = all(c - b <= growth or (within is not None and c <= within) for b, c in ranges.values())
    return LeverTest(gain_ok and range_ok, gain_ok, range_ok, pb, pc, ranges, gain, growth, within)


def seed_interval(tsrs) -> tuple[float, float]:
    """95% interval of a TSR (%) pooled over training seeds, the seed as the cluster: the t
    interval over the per-seed TSRs (the between-seed spread is what a new seed meets), clipped
    to [0, 100]; (nan, nan) for fewer than 2 seeds."""
    lo, hi = t_interval(tsrs)
    return (lo, hi) if np.isnan(lo) else (max(0.0, lo), min(100.0, hi))


def chance_within(successes, width: float) -> float:
    """The share of every 3 of these trainings' successes that lie within `width` of one another:
    how often three draws from them would meet a "within N points" criterion (nan under 3)."""
    y = np.sort(np.asarray(successes, float))
    if len(y) < 3:
        return float("nan")
    return float(np.mean([y[k] - y[i] <= width for i, _, k in itertools.combinations(range(len(y)), 3)]))


def trainings_for_halfwidth(sd: float, half: float, n_max: int = 10_000) -> int:
    """The fewest trainings n (>= 2) whose pooled mean has a 95% Student t interval of at most
    +-half when their values spread with standard deviation sd: t(0.975, n-1) sd / sqrt n <= half
    (the interval of t_interval and seed_interval). 2 when sd is 0; ValueError above n_max."""
    from scipy.stats import t as student_t
    if not (sd >= 0 and half > 0):
        raise ValueError(f"trainings_for_halfwidth: sd {sd} must be >= 0 and half {half} > 0")
    for n in range(2, n_max + 1):
        if student_t.ppf(0.975, n - 1) * sd / math.sqrt(n) <= half:
            return n
    raise ValueError(f"trainings_for_halfwidth: more than {n_max} trainings")


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a success rate k/n, in percent; (nan, nan) for n = 0."""
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (no float residue)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return 100.0 * lo, 100.0 * hi


def set_resamples(n_sets: int, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """(reps, n_sets) counts: how often each set is drawn in each bootstrap resample of the sets.
    One matrix per task, shared by every model and cell, so comparisons between models are paired
    (the sets are matched: the same starts for every model)."""
    rng = np.random.default_rng([seed, n_sets])
    draws = rng.integers(0, n_sets, size=(reps, n_sets))
    return np.stack([np.bincount(d, minlength=n_sets) for d in draws]).astype(np.float64)


def line_sums(x, y) -> np.ndarray:
    """Sufficient statistics (n, sum x, sum y, sum xx, sum xy) of a least-squares line."""
    x = np.asarray(x, np.float64).ravel()
    y = np.asarray(y, np.float64).ravel()
    return np.array([x.size, x.sum(), y.sum(), (x * x).sum(), (x * y).sum()])


def mde_from_sums(sums: np.ndarray, ref: Sequence[float]) -> np.ndarray:
    """MDE (as mde_for_axis) of the lines whose sufficient statistics are the rows of `sums`
    (..., 5); NaN where fewer than paper.MDE_MIN_POINTS points or a single x."""
    sums = np.asarray(sums, np.float64)
    n, sx, sy, sxx, sxy = np.moveaxis(sums, -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        vxx = sxx - sx * sx / n
        c = (sxy - sx * sy / n) / vxx
        d = (sy - c * sx) / n
        a, b = ref[0], ref[1]
        out = np.sqrt(((a - c) / a) ** 2 + ((b - d) / b) ** 2)
    ok = (n >= paper.MDE_MIN_POINTS) & (vxx > 1e-12 * np.maximum(n, 1))
    return np.where(ok, out, np.nan)


def defined_share(reps: np.ndarray) -> float:
    """The share of bootstrap replicates in which the statistic is defined (finite); nan if none."""
    r = np.asarray(reps, np.float64)
    return float(np.isfinite(r).mean()) if r.size else float("nan")


def percentile_interval(reps: np.ndarray, level: float = 95.0) -> tuple[float, float]:
    """(lo, hi) percentile interval of the bootstrap replicates, with every undefined (non-finite)
    replicate counted at whichever end is worse (paper.CHOICES "undefined_resamples"): the lower
    end is the tail quantile of the replicates with the undefined ones at -inf, the upper end with
    them at +inf. All defined: the plain percentile interval; more undefined than one tail
    (2.5%): unbounded (-inf, inf), which no verdict can read as decided. nan with no replicates."""
    r = np.asarray(reps, np.float64).ravel()
    if r.size == 0:
        return float("nan"), float("nan")
    ok = r[np.isfinite(r)]
    u = 1.0 - ok.size / r.size  # the undefined share
    tail = (100.0 - level) / 200.0
    q_lo, q_hi = (tail - u) / (1.0 - u) if u < 1 else -1.0, (1.0 - tail) / (1.0 - u) if u < 1 else 2.0
    lo = -math.inf if q_lo < 0 else float(np.percentile(ok, 100.0 * q_lo))
    hi = math.inf if q_hi > 1 else float(np.percentile(ok, 100.0 * q_hi))
    return lo, hi


def trial_mean_interval(values, reps: int = BOOTSTRAP_REPS,
                        seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float, int]:
    """(mean, lo, hi, n) of per-trial values (non-finite ones dropped): the mean with a 95%
    percentile bootstrap over the trials (independent starts, so the trial is the unit)."""
    v = np.asarray(values, np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan"), 0
    rng = np.random.default_rng([seed, v.size])
    means = v[rng.integers(0, v.size, size=(reps, v.size))].mean(axis=1)
    return (float(v.mean()), *percentile_interval(means), int(v.size))
