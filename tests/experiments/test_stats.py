"""Intervals and tests against published values and brute force."""

import math

import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.stats import (
    mcnemar_exact,
    newcombe_difference,
    paired_comparison,
    wilson,
)

# Newcombe (1998), Stat. Med. 17: Wilson intervals (Table I) and method 10 (Table II).
WILSON = [((81, 263), (0.2553, 0.3662)), ((15, 148), (0.0624, 0.1605)),
          ((0, 20), (0.0, 0.1611)), ((1, 29), (0.0061, 0.1718))]  # fmt: skip


@pytest.mark.parametrize("kn, ci", WILSON)
def test_wilson_matches_published_intervals(kn, ci):
    iv = wilson(*kn)
    assert iv.low == pytest.approx(ci[0], abs=1e-4) and iv.high == pytest.approx(ci[1], abs=1e-4)
    assert iv.low <= iv.estimate <= iv.high


def test_newcombe_difference_matches_published_interval():
    d = newcombe_difference(56, 70, 48, 80)
    assert d.estimate == pytest.approx(0.2)
    assert (d.low, d.high) == pytest.approx((0.0524, 0.3339), abs=1e-4)


def test_mcnemar_exact_against_the_binomial_sum():
    for b in range(8):
        for c in range(8):
            n = b + c
            pmf = [math.comb(n, i) / 2**n for i in range(n + 1)]
            # two-sided: every outcome at most as likely as the observed one
            p = sum(q for q in pmf if q <= pmf[b] + 1e-12) if n else 1.0
            assert mcnemar_exact(b, c) == pytest.approx(min(1.0, p))
    assert mcnemar_exact(1, 9) == pytest.approx(22 / 1024)


def test_paired_comparison_uses_the_common_seeds():
    a = {0: True, 1: True, 2: False, 3: True}
    b = {0: False, 1: True, 2: False, 9: True}
    c = paired_comparison(a, b)
    assert c["seeds"] == 3 and c["first"] == 2 and c["second"] == 1
    assert c["only_first"] == 1 and c["only_second"] == 0 and c["p_value"] == 1.0


def test_bad_counts():
    with pytest.raises(SnakeshapeError):
        wilson(3, 2)
    with pytest.raises(SnakeshapeError):
        mcnemar_exact(-1, 2)
    assert math.isnan(wilson(0, 0).estimate)
