"""The float comparison of two code paths (tests/close.py) tells rounding from a real difference."""

import math

import numpy as np
import pytest
from close import RECORD_ULPS, assert_records_agree, scaled_ulps


def test_scaled_ulps_counts_ulp_of_the_scale_and_matches_nan_with_nan_only():
    x = 0.1460685401089213
    assert scaled_ulps(x, x) == 0.0
    assert scaled_ulps(1.0, np.nextafter(1.0, 2.0)) == 1.0
    assert scaled_ulps(3.0, 3.0 + 4 * np.spacing(3.0)) == 4.0  # relative beyond 1
    assert scaled_ulps(0.0, 1e-300) < 1e-10  # absolute near 0
    assert scaled_ulps(math.nan, math.nan) == 0.0
    assert scaled_ulps(math.nan, 0.0) == math.inf and scaled_ulps(1.0, math.nan) == math.inf
    assert scaled_ulps(math.inf, math.inf) == 0.0 and scaled_ulps(math.inf, -math.inf) == math.inf


def test_records_agree_within_rounding_and_not_beyond():
    a = {"test": "sine", "draw": 0, "iae": 0.1460685401089213, "overshoot_pct": math.nan, "passed": True}
    # the case that failed with == on an AVX-512 CPU: a 4-plant against a 7-plant batch
    b = dict(a, iae=0.14606854010892556)
    assert assert_records_agree([a], [b]) == 1
    for wrong in (
        dict(a, iae=a["iae"] + 1e-9),
        dict(a, overshoot_pct=0.0),
        dict(a, passed=False),
        dict(a, draw=1),
        {k: v for k, v in a.items() if k != "passed"},
    ):
        with pytest.raises(AssertionError):
            assert_records_agree([a], [wrong])
    with pytest.raises(AssertionError):
        assert_records_agree([a], [a, a])
    assert RECORD_ULPS * np.spacing(1.0) < 1e-12  # far below any real difference of a metric
