"""mrctrl.statistics against published values and the closed forms."""

import math

import numpy as np
import pytest

from mrctrl.errors import InputError
from mrctrl.statistics import ecdf, normal_quantile, percentile, wilson_interval

# Newcombe (1998), "Two-sided confidence intervals for the single proportion: comparison of seven methods",
# Statistics in Medicine 17, 857-872, Table II, method 3 (Wilson score interval without continuity correction).
NEWCOMBE = [((81, 263), (0.2553, 0.3662)), ((15, 148), (0.0624, 0.1605)), ((0, 20), (0.0, 0.1611)),
            ((1, 29), (0.0061, 0.1718)), ((29, 29), (0.8830, 1.0))]


@pytest.mark.parametrize(("counts", "expected"), NEWCOMBE)
def test_wilson_interval_matches_newcombes_table(counts, expected):
    low, high = wilson_interval(*counts)
    assert low == pytest.approx(expected[0], abs=5e-5) and high == pytest.approx(expected[1], abs=5e-5)


def test_wilson_interval_is_the_closed_form_and_brackets_the_proportion():
    z = 1.959963984540054  # the 97.5 % normal quantile
    assert normal_quantile(0.95) == pytest.approx(z, rel=1e-12)
    for k, n in [(3, 10), (7, 12), (50, 100), (1, 1000)]:
        p = k / n
        centre = (k + z * z / 2) / (n + z * z)
        half = z * math.sqrt(n) / (n + z * z) * math.sqrt(p * (1 - p) + z * z / (4 * n))
        low, high = wilson_interval(k, n)
        assert (low, high) == pytest.approx((centre - half, centre + half), rel=1e-12)
        assert low < p < high
    assert wilson_interval(0, 0) == (0.0, 1.0)
    narrow, wide = wilson_interval(5, 10, 0.5), wilson_interval(5, 10, 0.99)
    assert wide[0] < narrow[0] < 0.5 < narrow[1] < wide[1]


@pytest.mark.parametrize(("args", "match"), [((3, 2), "must not exceed"), ((-1, 2), "successes must be"),
                                              ((1, 2.5), "trials must be"), ((1, 2, 1.0), "confidence")])
def test_wilson_interval_rejects_bad_counts(args, match):
    with pytest.raises(InputError, match=match):
        wilson_interval(*args)


def test_ecdf_and_percentile():
    x, f = ecdf([3.0, np.nan, 1.0, 2.0, 2.0])
    assert x.tolist() == [1.0, 2.0, 2.0, 3.0] and f.tolist() == [0.25, 0.5, 0.75, 1.0]
    assert ecdf([])[0].size == 0
    assert percentile([1.0, 2.0, 3.0, np.nan], 50) == 2.0 and math.isnan(percentile([np.nan], 50))
    with pytest.raises(InputError, match="percentile q"):
        percentile([1.0], 101)
