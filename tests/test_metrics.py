"""TSR and MDE (Appendix "Evaluation Metrics Details") against hand computations."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # repo root, for `common`

from common import metrics  # noqa: E402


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
