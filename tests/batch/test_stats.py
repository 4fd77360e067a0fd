"""Student-t critical values against published tables (two-sided 95 % and 99 %)."""

from __future__ import annotations

import math

import pytest

from lanesim.report.stats import t_critical, two_sided_probability

# t(0.975, df) from standard tables, 9 significant digits.
T975 = {1: 12.7062047, 2: 4.30265273, 3: 3.18244631, 4: 2.77644511, 5: 2.57058184,
        9: 2.26215716, 10: 2.22813885, 29: 2.04522964, 30: 2.04227246, 100: 1.98397152,
        1000: 1.96233908, 5000: 1.96043859}


@pytest.mark.parametrize(("df", "expected"), sorted(T975.items()))
def test_t_975(df, expected):
    assert t_critical(df) == pytest.approx(expected, abs=5e-8)


def test_t_99_and_probability_inverse():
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
