"""Small statistics both branches need to summarise many runs (campaigns): the Wilson score interval of a
proportion and the empirical distribution function.

* :func:`wilson_interval` (k successes of n trials) -> (low, high): the score interval of Wilson (1927),
  ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with ``p = k/n`` and ``z`` the normal quantile
  of ``(1 + confidence)/2`` (1.959964 for 95 %). Unlike the normal ("Wald") interval it stays inside [0, 1] and
  does not collapse to a point for k = 0 or k = n, which is what a campaign of 10-100 runs with no crash needs
  (Brown, Cai & DasGupta 2001 recommend it for small n). No continuity correction.
* :func:`ecdf` (values) -> (x, F): the sorted values and F(x_i) = i/n.
* :func:`percentile` (values, q): numpy's linear-interpolation percentile of the finite values (NaN without any).
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

from .errors import InputError


def _count(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise InputError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def normal_quantile(confidence: float) -> float:
    """The two-sided normal quantile z of ``confidence`` in (0, 1): 1.959964 for 0.95."""
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float, np.floating)) \
            or not 0.0 < float(confidence) < 1.0:
        raise InputError(f"confidence must be a number in (0, 1), got {confidence!r}")
    return NormalDist().inv_cdf(0.5 + float(confidence) / 2.0)


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (module docstring) of the proportion ``successes / trials``; (0, 1) for no trials.

    InputError for counts that are not integers >= 0 or ``successes > trials``."""
    k = _count("successes", successes)
    n = _count("trials", trials)
    if k > n:
        raise InputError(f"successes ({k}) must not exceed trials ({n})")
    z = normal_quantile(confidence)
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    if k == 0:
        low = 0.0
    if k == n:
        high = 1.0
    return low, high


def ecdf(values: object) -> tuple[np.ndarray, np.ndarray]:
    """Empirical distribution of ``values`` (NaN entries dropped): (x sorted ascending, F = 1/n, 2/n, ..., 1)."""
    x = np.asarray(values, dtype=float).reshape(-1)
    x = np.sort(x[~np.isnan(x)])
    n = x.size
    return x, np.arange(1, n + 1, dtype=float) / n if n else np.zeros(0)


def percentile(values: object, q: float) -> float:
    """The ``q``-th percentile (0-100, linear interpolation) of the non-NaN ``values``; NaN when there are none."""
    x = np.asarray(values, dtype=float).reshape(-1)
    x = x[~np.isnan(x)]
    if not 0 <= float(q) <= 100:
        raise InputError(f"percentile q must be in [0, 100], got {q!r}")
    return float(np.percentile(x, q)) if x.size else float("nan")
