import numpy as np
import pytest

from snakeshape.control.evaluation import (
    EvaluationWeights,
    evaluate,
    trace_terms,
    v1_and_grad,
    v2_and_grad,
    v3_and_grad,
)
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, jacobian_derivative, part_state

H = 1e-6
PARTS = [(3, 7), (1, 4), (2, 8), (5, 8), (5, 9)]  # (5, 9): a tail part


def _fd(f, q):
    g = np.empty(q.size)
    for k in range(q.size):
        dq = np.zeros(q.size)
        dq[k] = H
        g[k] = (f(q + dq) - f(q - dq)) / (2 * H)
    return g


def _configs(part, seed):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.0, 1.0, part.n_c) * part.limits() * 0.8 for _ in range(6)]


@pytest.mark.parametrize("ab", PARTS)
def test_grad_v1(robot, ab):
    part = DeformingPart(robot, *ab)
    for q in _configs(part, 0):
        _, g = v1_and_grad(q, 0.5)
        np.testing.assert_allclose(g, _fd(lambda x: v1_and_grad(x, 0.5)[0], q), atol=1e-7)


@pytest.mark.parametrize("ab", PARTS)
@pytest.mark.parametrize("damping", [0.0, 0.03])
def test_grad_v2(robot, ab, damping):
    part = DeformingPart(robot, *ab)
    for q in _configs(part, 1):
        V2, g = v2_and_grad(part_state(part, q), damping)
        fd = _fd(lambda x: v2_and_grad(part_state(part, x), damping)[0], q)
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * abs(V2))


@pytest.mark.parametrize("ab", PARTS)
def test_trace_terms_equal_dense_formula(robot, ab):
    """The O(n_c) trace equals -2 V2 tr(J† ∂J/∂ψ_k) built from the full ∂J/∂ψ."""
    part = DeformingPart(robot, *ab)
    for q in _configs(part, 2):
        st = part_state(part, q)
        G = np.linalg.solve(st.J @ st.J.T, st.J)
        dJ = jacobian_derivative(st)
        dense = np.array([np.trace(G.T @ dJ[k]) for k in range(part.n_c)])
        np.testing.assert_allclose(trace_terms(st, G), dense, atol=1e-9)


@pytest.mark.parametrize("ab", PARTS)
def test_grad_v3(robot, ab):
    part = DeformingPart(robot, *ab)
    target = np.array([0.25, 0.05, 0.25])
    m = part.middle_index
    for q in _configs(part, 3):
        _, d_c, g = v3_and_grad(part_state(part, q), m, target)
        fd = _fd(lambda x: v3_and_grad(part_state(part, x), m, target)[0], q)
        np.testing.assert_allclose(g, fd, atol=1e-7)
        assert d_c == pytest.approx(np.linalg.norm(part_state(part, q).r[m] - target))


def test_total_gradient_with_a2(robot):
    part = DeformingPart(robot, 3, 7)
    w = EvaluationWeights(a1=1.5, a2=1e-3, a3=2.0)
    target = [0.25, 0, 0.25]
    for q in _configs(part, 4):
        ev = evaluate(part_state(part, q), q, part.middle_index, target, w)
        fd = _fd(lambda x: evaluate(part_state(part, x), x, part.middle_index, target, w).V, q)
        np.testing.assert_allclose(ev.grad, fd, rtol=1e-5, atol=1e-6)


def test_singular_v2_is_inf_not_nan(robot):
    part = DeformingPart(robot, 3, 7)
    V2, g = v2_and_grad(part_state(part, np.zeros(9)))
    assert np.inf == V2 and np.all(np.isfinite(g))
    V2d, gd = v2_and_grad(part_state(part, np.zeros(9)), damping=0.05)
    assert np.isfinite(V2d) and np.all(np.isfinite(gd))


@pytest.mark.parametrize("kw", [{"a1": -1.0}, {"psi_th": 0.0}, {"a3": float("nan")}])
def test_bad_weights(kw):
    with pytest.raises(SnakeshapeError):
        EvaluationWeights(**kw)
