"""The report's interval estimates against known values."""
import math

import numpy as np

from eha_ftc_ros.core.campaign.report import median_ci, wilson


def test_wilson_interval_known_values():
    p, lo, hi = wilson(0, 10)
    assert p == 0.0 and lo == 0.0 and math.isclose(hi, 0.27753, abs_tol=1e-5)
    p, lo, hi = wilson(5, 10)
    assert math.isclose(lo, 0.23659, abs_tol=1e-5) and math.isclose(hi, 0.76341, abs_tol=1e-5)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_median_interval_covers_the_true_median():
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(400):
        m, lo, hi = median_ci(rng.exponential(1.0, 101).tolist())
        hits += lo <= math.log(2) <= hi
    assert 0.92 <= hits / 400 <= 0.995      # ~95 % coverage (order-statistic interval is conservative)
    assert median_ci([None, 3.0, float("nan"), 1.0, 2.0])[0] == 2.0
