"""TSR and MDE (Appendix "Evaluation Metrics Details") against hand computations."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # repo root, for `common`

from common.evaluate import metrics  # noqa: E402


def test_z_to_x():
    np.testing.assert_allclose(metrics.z_to_x([-2, -1, 0, 1, 2]), [0, 0.25, 0.5, 0.75, 1])
    assert float(metrics.z_to_x(0)) == 0.5


def test_mde_by_hand():
    # a = -2, b = 10 (reference); c = -1.5, d = 11 (fitted):
    # (a-c)/a = -0.5/-2 = 0.25, (b-d)/b = -1/10 = -0.1, MDE = sqrt(0.0625 + 0.01) = sqrt(0.0725)
    assert metrics.mde(-2, 10, -1.5, 11) == pytest.approx(math.sqrt(0.0725))
    assert metrics.mde(-2, 10, -1.5, 11) == pytest.approx(0.2692582, abs=1e-7)
    assert metrics.mde(-1.115, -1.017, -1.115, -1.017) == 0.0
    with pytest.raises(ValueError):
        metrics.mde(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        metrics.mde(1.0, 0.0, 1.0, 1.0)


def test_fit_line_exact():
    assert metrics.fit_line([0, 1, 2], [1, 3, 5]) == pytest.approx((2.0, 1.0))
    with pytest.raises(ValueError):
        metrics.fit_line([0.5, 0.5, 0.5], [1, 2, 3])


def test_reference_line_from_12_trials():
    levels = [0.0] * 4 + [0.5] * 4 + [1.0] * 4
    features = [10, 11, 12, 9, 8, 8, 9, 7, 6, 5, 7, 6]
    # level means: 10.5, 8.0, 6.0; x mean 0.5, y mean 24.5/3;
    # slope = (-0.5 * (10.5 - 24.5/3) + 0.5 * (6 - 24.5/3)) / 0.5 = (6 - 10.5) / 1 = -4.5
    # intercept = 24.5/3 + 4.5 * 0.5 = 125/12
    a, b = metrics.reference_line(levels, features)
    assert a == pytest.approx(-4.5)
    assert b == pytest.approx(125 / 12)
    # a NaN feature drops that trial from its level's mean (level 0 mean becomes 11): the fit is
    # over level means, not the pooled trials: slope = 6 - 11 = -5, intercept = 25/3 + 2.5
    features[3] = float("nan")
    assert metrics.reference_line(levels, features) == pytest.approx((-5.0, 25 / 3 + 2.5))


def test_mde_for_axis():
    z = [-2, -1, 0, 1, 2]
    y = [11 - 1.5 * x for x in (0, 0.25, 0.5, 0.75, 1)]  # exactly c = -1.5, d = 11
    assert metrics.mde_for_axis(z, y, (-2, 10)) == pytest.approx(math.sqrt(0.0725))
    # non-finite features are left out; 3 remaining points still give the same line
    y_nan = [y[0], float("nan"), y[2], float("nan"), y[4]]
    assert metrics.mde_for_axis(z, y_nan, (-2, 10)) == pytest.approx(math.sqrt(0.0725))


def test_dash_rule():
    ref = (-6.379, 12.414)
    assert metrics.mde_for_axis([-2, 2], [13.0, 6.0], ref) is None  # 2 points -> "--"
    nan = float("nan")
    assert metrics.mde_for_axis([-2, -1, 0, 1, 2], [nan] * 5, ref) is None  # 0% TSR model
    assert metrics.mde_for_axis([0, 0, 0], [9.0, 9.5, 10.0], ref) is None  # one z only


def test_tsr():
    assert metrics.tsr([True] * 8 + [False]) == (8, 9, pytest.approx(88.888888))
    assert metrics.tsr([False] * 13) == (0, 13, 0.0)
    k, n, pct = metrics.tsr([])
    assert (k, n) == (0, 0) and math.isnan(pct)


def test_wilson_interval_against_hand_computed_values():
    # 5/10: centre 0.5, half = 1.96 sqrt(0.025 + 0.0096) / 1.384 = 0.2634 (Wilson 1927; also
    # statsmodels' proportion_confint(5, 10, method="wilson") = (0.2366, 0.7634))
    lo, hi = metrics.wilson(5, 10)
    assert (lo, hi) == pytest.approx((23.66, 76.34), abs=0.01)
    assert metrics.wilson(0, 10) == pytest.approx((0.0, 27.75), abs=0.01)  # 0 successes: [0, z^2/(n+z^2)]
    assert metrics.wilson(0, 10)[1] == pytest.approx(100 * 1.96**2 / (10 + 1.96**2), abs=0.01)
    assert metrics.wilson(10, 10) == pytest.approx((72.25, 100.0), abs=0.01)
    assert metrics.wilson(24, 24)[1] == 100.0 and metrics.wilson(0, 24)[0] == 0.0
    assert all(math.isnan(v) for v in metrics.wilson(0, 0))


def test_line_sums_reproduce_the_mde_and_the_bootstrap_of_a_known_line():
    rng = np.random.default_rng(3)
    z = np.tile([-2.0, -1.0, 0.0, 1.0, 2.0], 4)
    y = 11 - 1.5 * metrics.z_to_x(z) + rng.normal(0, 0.1, z.size)
    ref = (-2.0, 10.0)
    sums = metrics.line_sums(metrics.z_to_x(z), y)
    assert float(metrics.mde_from_sums(sums, ref)) == pytest.approx(metrics.mde_for_axis(z, y, ref))
    assert np.isnan(metrics.mde_from_sums(metrics.line_sums([0.5, 0.5, 0.5], [1, 2, 3]), ref))
    assert np.isnan(metrics.mde_from_sums(metrics.line_sums([0.0, 1.0], [1, 2]), ref))  # 2 < 3 points
    # 8 matched sets, each the exact line c = -1.5, d = 11 plus a set offset e_k: set k's MDE is
    # that of (c, d + e_k); the pooled line has d + mean(e); the bootstrap interval over sets
    # covers the pooled value and lies within the per-set extremes
    x = metrics.z_to_x(np.array([-2.0, -1.0, 0.0, 1.0, 2.0]))
    offsets = np.linspace(-0.5, 0.5, 8)
    per_set = np.stack([metrics.line_sums(x, 11 - 1.5 * x + e) for e in offsets])
    expect = [metrics.mde(-2, 10, -1.5, 11 + e) for e in offsets]
    assert metrics.mde_from_sums(per_set, ref) == pytest.approx(expect)
    counts = metrics.set_resamples(8)
    assert counts.shape == (metrics.BOOTSTRAP_REPS, 8) and (counts.sum(1) == 8).all()
    reps = metrics.mde_from_sums(counts @ per_set, ref)
    lo, hi = metrics.percentile_interval(reps)
    pooled = float(metrics.mde_from_sums(per_set.sum(0), ref))
    assert pooled == pytest.approx(metrics.mde(-2, 10, -1.5, 11.0))
    assert min(expect) <= lo < pooled < hi <= max(expect)
    # mean offset of a resample ~ N(0, sd(e) / sqrt(8)): the 95% interval of d is about
    # +-1.96 * 0.34 / sqrt(8) = +-0.24 around 11
    d_lo, d_hi = 11 - 0.24, 11 + 0.24
    assert lo == pytest.approx(min(metrics.mde(-2, 10, -1.5, d) for d in (d_lo, d_hi, 11.0)), abs=0.01)
    assert hi == pytest.approx(max(metrics.mde(-2, 10, -1.5, d) for d in (d_lo, d_hi)), abs=0.01)
    # the resamples are fixed by the seed, and differ between seeds
    assert np.array_equal(counts, metrics.set_resamples(8))
    assert not np.array_equal(counts, metrics.set_resamples(8, seed=1))


def test_command_oscillation_on_synthetic_commands():
    from common.evaluate import rollout
    t = np.arange(0, 10, 0.04)
    smooth = np.zeros((t.size, 24))
    smooth[:, 0] = 0.3 * np.sin(2 * np.pi * t / 4.0)  # a 4 s wiping stroke
    # second difference of A sin(w t) sampled at dt: about A (w dt)^2 = 0.3 * (2 pi 0.01)^2
    osc = rollout.command_oscillation({"time_s": t, "command": smooth}, 1.0)
    assert osc == pytest.approx(0.3 * (2 * np.pi * 0.01) ** 2 * np.sqrt(1 / 7 / 2), rel=0.05)
    shaky = smooth.copy()
    shaky[:, 1] = 0.002 * (-1.0) ** np.arange(t.size)  # +-2 mrad every other command
    # (-1)^k: second difference 4 e (-1)^k on joint 2, so RMS over 7 joints is 4 e / sqrt(7)
    osc_shaky = rollout.command_oscillation({"time_s": t, "command": shaky}, 1.0)
    assert osc_shaky == pytest.approx(np.sqrt((4 * 0.002) ** 2 / 7 + osc ** 2), rel=1e-3)
    assert osc_shaky > 5 * osc
    # only commands issued inside the window count; fewer than 3 give NaN
    assert np.isnan(rollout.command_oscillation({"time_s": t, "command": shaky}, 9.95))
    late = rollout.command_oscillation({"time_s": t, "command": shaky}, 0.0, 5.0)
    assert late == pytest.approx(osc_shaky, rel=0.05)


def test_an_interval_counts_undefined_resamples_at_its_worse_end():
    reps = np.linspace(0.0, 1.0, 3000)
    assert metrics.percentile_interval(reps) == pytest.approx(tuple(np.percentile(reps, [2.5, 97.5])))
    # a cell undefined in a third of the resamples: the defined ones alone would give a tight
    # interval; counted at the worse end, it is unbounded, and the share is reported
    third = reps.copy()
    third[::3] = np.nan
    assert metrics.percentile_interval(third) == (-math.inf, math.inf)
    assert metrics.defined_share(third) == pytest.approx(2 / 3)
    # 1% undefined (fewer than one tail): both ends stay finite, the interval only widens
    few = reps.copy()
    few[:30] = np.nan  # the lowest 1%
    lo, hi = metrics.percentile_interval(few)
    ok = few[np.isfinite(few)]
    assert lo == pytest.approx(np.percentile(ok, 100 * (0.025 - 0.01) / 0.99))
    assert hi == pytest.approx(np.percentile(ok, 100 * 0.975 / 0.99)) and hi > np.percentile(ok, 97.5)
    assert all(math.isnan(v) for v in metrics.percentile_interval(np.array([])))


def test_trial_mean_interval_bootstraps_the_trials():
    mean, lo, hi, n = metrics.trial_mean_interval([1.0, 2.0, 3.0, np.nan])
    assert (mean, n) == (2.0, 3) and 1.0 <= lo < 2.0 < hi <= 3.0
    assert metrics.trial_mean_interval([0.5, 0.5])[:3] == (0.5, 0.5, 0.5)
    assert metrics.trial_mean_interval([])[3] == 0


def test_t975_table_is_scipys_quantile_and_extends_beyond_it():
    from scipy.stats import t as student_t
    for df, q in metrics.T975.items():
        assert q == round(float(student_t.ppf(0.975, df)), 3)
    assert metrics.t975(24) == 2.064 and metrics.t975(9) == metrics.T975[9]
    with pytest.raises(ValueError):
        metrics.t975(0)
    values = np.arange(25, dtype=float)  # 25 trainings: beyond the table
    lo, hi = metrics.t_interval(values)
    half = 2.064 * values.std(ddof=1) / math.sqrt(25)
    assert (lo, hi) == pytest.approx((12.0 - half, 12.0 + half))
