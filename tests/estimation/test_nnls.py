"""NNLS against exhaustive enumeration of its active sets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snakeshape.estimation.nnls import nnls


def _brute(a: np.ndarray, b: np.ndarray) -> float:
    """The smallest residual over every support set whose least-squares solution is ≥ 0."""
    n = a.shape[1]
    best = float(np.linalg.norm(b))
    for r in range(1, n + 1):
        for cols in itertools.combinations(range(n), r):
            x = np.linalg.lstsq(a[:, cols], b, rcond=None)[0]
            if np.all(x >= -1e-12):
                best = min(best, float(np.linalg.norm(a[:, cols] @ x - b)))
    return best


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 7), st.integers(1, 6))
def test_nnls_matches_enumeration(seed: int, m: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(m, n)), rng.normal(size=m)
    x, res = nnls(a, b)
    assert np.all(x >= 0.0)
    assert res == pytest.approx(float(np.linalg.norm(a @ x - b)))
    assert res <= _brute(a, b) + 1e-8


def test_nnls_recovers_a_sparse_nonnegative_solution() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(20, 8))
    x_true = np.array([0.0, 2.0, 0.0, 0.5, 0.0, 0.0, 3.0, 0.0])
    x, res = nnls(a, a @ x_true)
    assert res < 1e-9 and np.allclose(x, x_true, atol=1e-9)
