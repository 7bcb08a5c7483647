"""Intervals and tests for success rates: Wilson intervals, Newcombe differences, McNemar.

Success counts from a study are binomial; with tens of trials the normal
approximation is poor near 0 and 1, so rates get the Wilson score interval, a
difference of two rates Newcombe's hybrid score interval (built from the two
Wilson intervals), and two methods (or variants) run on the *same* seeds the
exact McNemar test on the seeds where they disagree.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from snakeshape.errors import SnakeshapeError

Z95 = 1.959963984540054  # two-sided 95 %: Φ⁻¹(0.975)


class Interval(NamedTuple):
    estimate: float
    low: float
    high: float


def _check(k: int, n: int) -> None:
    if n < 0 or k < 0 or k > n:
        raise SnakeshapeError(f"need 0 ≤ successes ≤ trials, got {k} of {n}")


def wilson(k: int, n: int, z: float = Z95) -> Interval:
    """Wilson score interval of a rate ``k / n``: centre ``(k + z²/2) / (n + z²)``,
    half-width ``z √(k(n−k)/n + z²/4) / (n + z²)``. ``n = 0`` gives ``(nan, 0, 1)``."""
    _check(k, n)
    if n == 0:
        return Interval(math.nan, 0.0, 1.0)
    p = k / n
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z * math.sqrt(k * (n - k) / n + z2 / 4.0) / (n + z2)
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half))


def newcombe_difference(k1: int, n1: int, k2: int, n2: int, z: float = Z95) -> Interval:
    """Interval of ``k1/n1 − k2/n2`` for independent samples (Newcombe 1998, method 10).

    ``δ − √((p₁−l₁)² + (u₂−p₂)²)`` to ``δ + √((u₁−p₁)² + (p₂−l₂)²)`` with ``(l, u)``
    the Wilson intervals; conservative for paired seeds (use :func:`mcnemar_exact` to test).
    """
    a, b = wilson(k1, n1, z), wilson(k2, n2, z)
    if n1 == 0 or n2 == 0:
        return Interval(math.nan, -1.0, 1.0)
    d = a.estimate - b.estimate
    lo = d - math.hypot(a.estimate - a.low, b.high - b.estimate)
    hi = d + math.hypot(a.high - a.estimate, b.estimate - b.low)
    return Interval(d, max(-1.0, lo), min(1.0, hi))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value: ``b`` seeds where only the first succeeded, ``c``
    where only the second did; ``2 · P(X ≤ min(b, c))`` for X ~ Binomial(b + c, ½), at most 1."""
    if b < 0 or c < 0:
        raise SnakeshapeError(f"discordant counts must be ≥ 0, got {b}, {c}")
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def paired_comparison(first: dict[int, bool], second: dict[int, bool]) -> dict[str, float | int]:
    """Compare two success records keyed by seed on the seeds both have.

    Returns the rates, their difference with its 95 % interval, the discordant
    counts and the exact McNemar p-value.
    """
    seeds = sorted(set(first) & set(second))
    n = len(seeds)
    k1 = sum(1 for s in seeds if first[s])
    k2 = sum(1 for s in seeds if second[s])
    b = sum(1 for s in seeds if first[s] and not second[s])
    c = sum(1 for s in seeds if second[s] and not first[s])
    d = newcombe_difference(k1, n, k2, n)
    return {"seeds": n, "first": k1, "second": k2, "difference": d.estimate,
            "difference_low": d.low, "difference_high": d.high, "only_first": b,
            "only_second": c, "p_value": mcnemar_exact(b, c)}  # fmt: skip
