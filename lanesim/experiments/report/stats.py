"""Confidence intervals without scipy: Student-t critical values, the paired
t interval of a mean and the Wilson score interval of a rate.

For integer degrees of freedom ν the two-sided probability P(|T| ≤ t) has a
closed form in θ = atan(t/√ν) (a finite series in cos²θ, odd and even ν
differing); it is inverted by bisection to machine precision. Beyond ν = 1000
the series gets long and the four-term Cornish–Fisher expansion around the
normal quantile is used instead (error below 1e-9 there). Checked against
published tables in ``tests/experiments/batch/test_stats.py``.

:func:`mean_interval` is mean ± t(1 − α/2, n − 1) · s / √n of a sample; given
per-pair differences (or ratios) it is the paired t interval.
:func:`wilson_interval` is the Wilson score interval of k successes in n
trials, (p̂ + z²/2n ± z · √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n) with
z = Φ⁻¹(1 − α/2): unlike p̂ ± z · √(p̂(1 − p̂)/n) it stays inside [0, 1] and
does not collapse to a point at k = 0 (0 collisions in 20 episodes gives
[0, 16.1 %], not [0, 0]).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

_SERIES_MAX_DF = 1000


def two_sided_probability(t: float, df: int) -> float:
    """P(|T| ≤ t) for Student's t with ``df`` (whole, ≥ 1) degrees of freedom."""
    if df < 1 or int(df) != df:
        raise ValueError(f"degrees of freedom must be a whole number >= 1, not {df!r}")
    t = abs(t)
    theta = math.atan(t / math.sqrt(df))
    cos2 = math.cos(theta) ** 2
    if df % 2:  # odd: 2/π · (θ + sinθ·cosθ · (1 + 2/3 cos²θ + 2·4/(3·5) cos⁴θ + ...))
        if df == 1:
            return 2.0 * theta / math.pi
        term = total = 1.0
        for k in range(1, (df - 1) // 2):
            term *= (2 * k) / (2 * k + 1) * cos2
            total += term
        return 2.0 / math.pi * (theta + math.sin(theta) * math.cos(theta) * total)
    term = total = 1.0  # even: sinθ · (1 + 1/2 cos²θ + 1·3/(2·4) cos⁴θ + ...)
    for k in range(1, df // 2):
        term *= (2 * k - 1) / (2 * k) * cos2
        total += term
    return math.sin(theta) * total


def normal_quantile(p: float) -> float:
    """Φ⁻¹(p) by bisection on erf (to machine precision)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@lru_cache(maxsize=1024)
def t_critical(df: int, confidence: float = 0.95) -> float:
    """t such that P(|T| ≤ t) = ``confidence``: the CI half-width is t · s / √n."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), not {confidence!r}")
    if df > _SERIES_MAX_DF:
        z = normal_quantile(0.5 + confidence / 2.0)
        return (z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
                + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3))
    lo, hi = 0.0, 1.0
    while two_sided_probability(hi, df) < confidence:
        lo, hi = hi, hi * 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if two_sided_probability(mid, df) < confidence:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-14 * hi:
            break
    return 0.5 * (lo + hi)


def mean_interval(values: Sequence[float],
                  confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high) of the Student-t interval of the mean; bounds NaN below 2 values."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = math.fsum(values) / n
    if n < 2:
        return mean, math.nan, math.nan
    std = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = t_critical(n - 1, confidence) * std / math.sqrt(n)
    return mean, mean - half, mean + half


def wilson_interval(successes: int, trials: int,
                    confidence: float = 0.95) -> tuple[float, float]:
    """(low, high) of the Wilson score interval of ``successes`` in ``trials``; NaN for 0 trials."""
    if not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, not {successes} of {trials}")
    if trials == 0:
        return math.nan, math.nan
    z = normal_quantile(0.5 + confidence / 2.0)
    p = successes / trials
    scale = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / scale
    half = z / scale * math.sqrt(p * (1.0 - p) / trials + z * z / (4 * trials * trials))
    # Clamped: at k = 0 or k = n the bound is 0 or 1 exactly, up to rounding.
    return max(0.0, centre - half), min(1.0, centre + half)
