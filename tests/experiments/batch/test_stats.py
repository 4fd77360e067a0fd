"""Student-t critical values against published tables (two-sided 95 % and 99 %); the
Wilson score interval against published and hand-computed values; the t interval."""

from __future__ import annotations

import math

import pytest

from lanesim.experiments.report.stats import (
    mean_interval,
    normal_quantile,
    t_critical,
    two_sided_probability,
    wilson_interval,
)

# t(0.975, df) from standard tables, 9 significant digits.
T975 = {1: 12.7062047, 2: 4.30265273, 3: 3.18244631, 4: 2.77644511, 5: 2.57058184,
        9: 2.26215716, 10: 2.22813885, 29: 2.04522964, 30: 2.04227246, 100: 1.98397152,
        1000: 1.96233908, 5000: 1.96043859}


@pytest.mark.parametrize(("df", "expected"), sorted(T975.items()))
def test_t_critical_matches_tables_at_97_5_percent(df, expected):
    assert t_critical(df) == pytest.approx(expected, abs=5e-8)


def test_t_critical_at_99_percent_inverts_the_t_distribution():
    assert t_critical(9, 0.99) == pytest.approx(3.24983554, abs=5e-8)
    for df in (1, 2, 7, 8, 50):
        assert two_sided_probability(t_critical(df), df) == pytest.approx(0.95, abs=1e-12)


def test_closed_forms():
    # df = 1 is Cauchy, df = 2 has P(|T| <= t) = t / sqrt(2 + t²).
    assert two_sided_probability(1.0, 1) == pytest.approx(0.5)
    assert two_sided_probability(3.0, 2) == pytest.approx(3 / math.sqrt(11))


def test_bad_df():
    with pytest.raises(ValueError):
        two_sided_probability(1.0, 0)


# Wilson score intervals without continuity correction, as published by Newcombe
# (Statistics in Medicine 17, 1998, table I, method 3), 4 decimals.
NEWCOMBE = {(81, 263): (0.2553, 0.3662), (15, 148): (0.0624, 0.1605), (0, 20): (0.0, 0.1611),
            (1, 29): (0.0061, 0.1718), (29, 29): (0.8830, 1.0), (0, 10): (0.0, 0.2775)}
Z975 = 1.959963984540054  # Φ⁻¹(0.975)


@pytest.mark.parametrize(("counts", "expected"), sorted(NEWCOMBE.items()))
def test_wilson_against_newcombe(counts, expected):
    low, high = wilson_interval(*counts)
    assert (low, high) == pytest.approx(expected, abs=5e-5)


def test_wilson_by_hand():
    # 2 collision episodes in 5: p = 0.4, z² = 3.8414588, 1 + z²/n = 1.7682918;
    # centre = (0.4 + z²/10) / 1.7682918 = 0.4434482,
    # half = z / 1.7682918 · √(0.4 · 0.6 / 5 + z²/100) = 0.3258275.
    assert wilson_interval(2, 5) == pytest.approx((0.4434482 - 0.3258275,
                                                   0.4434482 + 0.3258275), abs=2e-7)
    # k = 0: the upper bound is z² / (n + z²); k = n mirrors it.
    z2 = Z975 ** 2
    assert wilson_interval(0, 20) == (0.0, pytest.approx(z2 / (20 + z2), abs=1e-15))
    assert wilson_interval(20, 20) == (pytest.approx(20 / (20 + z2), abs=1e-15), 1.0)
    assert normal_quantile(0.975) == pytest.approx(Z975, abs=1e-14)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_mean_interval_by_hand():
    # 1, 2, 3, 4: mean 2.5, s = √(5/3), half = t(0.975, 3) · s / 2.
    half = T975[3] * math.sqrt(5 / 3) / 2
    assert mean_interval([1.0, 2.0, 3.0, 4.0]) == pytest.approx((2.5, 2.5 - half, 2.5 + half),
                                                                abs=1e-7)
    mean, low, high = mean_interval([7.0])
    assert mean == 7.0 and math.isnan(low) and math.isnan(high)
    assert all(math.isnan(v) for v in mean_interval([]))
