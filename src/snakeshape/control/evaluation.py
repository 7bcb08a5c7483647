"""Evaluation function for recovery from a stuck state (paper Sect. 3.3, Eq. 18-22).

``V = a1 V1 + a2 V2 + a3 V3`` with
``V1 = (1/n_c) Σ f(ψ_th, |ψ_i|)``, ``f(x, y) = (y - x)^3`` for ``x < y`` (Eq. 19, 22),
``V2 = 1/det(J J^T)`` (Eq. 20), ``V3 = d_c^2`` (Eq. 21), ``d_c`` the distance from
the middle joint to the shape target point ``p_st`` (in Σ_base). All gradients are
analytic (docs/method.md §5) and tested against finite differences.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.kinematics.deforming import PartState
from snakeshape.kinematics.so3 import cross_rows


@dataclass(frozen=True)
class EvaluationWeights:
    """Weights and threshold of Eq. 18-22.

    ``psi_th`` is not given in the paper; 0.5 rad works (docs/method.md §5). The paper's
    experiments use ``a = (1.5, 0, 2.0)`` although the text asks ``a2 > 0``; both work.
    """

    a1: float = 1.5
    a2: float = 0.0
    a3: float = 2.0
    psi_th: float = 0.5

    def __post_init__(self) -> None:
        for f in ("a1", "a2", "a3"):
            v = getattr(self, f)
            require_finite(f, v)
            if v < 0:
                raise SnakeshapeError(f"weight {f} must be ≥ 0, got {v}")
        require_positive("psi_th", self.psi_th)


class Evaluation(NamedTuple):
    """Values and gradient of the evaluation function at one configuration."""

    V: float
    V1: float
    V2: float
    V3: float
    d_c: float
    grad: np.ndarray
    grad_V1: np.ndarray
    grad_V2: np.ndarray
    grad_V3: np.ndarray


def v1_and_grad(psi_c: np.ndarray, psi_th: float) -> tuple[float, np.ndarray]:
    """Eq. 19, 22 and ∂V1/∂ψ_i = (3/n_c)(|ψ_i| - ψ_th)^2 sgn(ψ_i) where |ψ_i| > ψ_th."""
    n = psi_c.size
    excess = np.maximum(np.abs(psi_c) - psi_th, 0.0)
    return float(np.sum(excess**3) / n), (3.0 / n) * excess**2 * np.sign(psi_c)


def v2_and_grad(state: PartState, damping: float = 0.0) -> tuple[float, np.ndarray]:
    """Eq. 20 and its gradient ∂V2/∂ψ_k = -2 V2 tr(J† ∂J/∂ψ_k) (docs/method.md §5).

    Computed in O(n_c) without forming ∂J: with G = (J J^T + λ²I)^{-1} J,
    ``tr(G^T ∂J_k) = a_k · Σ_{i≥k}(J_v,i × G_v,i + a_i × G_w,i) + J_v,k · Σ_{i<k}(G_v,i × a_i)``.
    With ``damping`` λ > 0 this is V2 and the exact gradient of ``1/det(J J^T + λ² I)``
    (finite at singular configurations).
    """
    J = state.J
    A = J @ J.T
    if damping > 0.0:
        A = A + damping**2 * np.eye(6)
    det = float(np.linalg.det(A))
    if not det > 1e-300:
        return math.inf, np.zeros(J.shape[1])
    V2 = 1.0 / det
    G = np.linalg.solve(A, J)
    return V2, -2.0 * V2 * trace_terms(state, G)


def trace_terms(state: PartState, G: np.ndarray) -> np.ndarray:
    """``t_k = tr(G^T ∂J/∂ψ_k)`` in O(n_c) (see :func:`v2_and_grad`)."""
    a = state.axes
    Jv = state.J[:3].T
    Gv = G[:3].T
    Gw = G[3:].T
    s1 = cross_rows(Jv, Gv) + cross_rows(a, Gw)  # per i
    tail = np.cumsum(s1[::-1], axis=0)[::-1]  # Σ_{i ≥ k}
    s2 = cross_rows(Gv, a)
    head = np.zeros_like(s2)
    head[1:] = np.cumsum(s2, axis=0)[:-1]  # Σ_{i < k}
    return np.einsum("kj,kj->k", a, tail) + np.einsum("kj,kj->k", Jv, head)


def middle_jacobian(state: PartState, m: int) -> np.ndarray:
    """Position Jacobian ``(3, n_c)`` of the middle joint: columns a_k × (p_m - r_k), k < m."""
    a = state.axes[:m]
    d = state.r[m] - state.r[:m]
    Jm = np.zeros((3, state.axes.shape[0]))
    Jm[:, :m] = cross_rows(a, d).T
    return Jm


def v3_and_grad(state: PartState, m: int, target: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Eq. 21 and ∂V3/∂ψ = 2 J_m^T (p_m - p_st). Returns (V3, d_c, gradient)."""
    diff = state.r[m] - target
    d2 = float(diff @ diff)
    return d2, math.sqrt(d2), 2.0 * (middle_jacobian(state, m).T @ diff)


def evaluate(
    state: PartState,
    psi_c: np.ndarray,
    middle_index: int,
    target_point: ArrayLike,
    weights: EvaluationWeights,
    damping: float = 0.0,
    extra_targets: Sequence[tuple[int, np.ndarray]] = (),
    pinv: tuple[np.ndarray, float, float] | None = None,
) -> Evaluation:
    """V (Eq. 18) and η = ∇V (Eq. 10) at one configuration.

    Args:
        extra_targets: further (part joint index, point) pairs added to V3.
        pinv: ``(G, V2, V2_damped)`` when the caller has already decomposed J J^T
            (G = (J J^T + λ²I)^{-1} J, as the control law does); then ∇V2 reuses it
            and is only formed when ``a2 ≠ 0``.
    """
    target = np.asarray(target_point, dtype=float)
    V1, g1 = v1_and_grad(psi_c, weights.psi_th)
    if pinv is None:
        V2, g2 = v2_and_grad(state, damping)
    else:
        G, V2, V2d = pinv
        g2 = -2.0 * V2d * trace_terms(state, G) if weights.a2 != 0.0 else np.zeros(psi_c.size)
    V3, d_c, g3 = v3_and_grad(state, middle_index, target)
    for k, point in extra_targets:
        v, _, g = v3_and_grad(state, k, point)
        V3 += v
        g3 = g3 + g
    w1, w2, w3 = weights.a1, weights.a2, weights.a3
    grad = w1 * g1 + w3 * g3
    if w2 != 0.0:
        grad = grad + w2 * g2
    V = w1 * V1 + w3 * V3 + (w2 * V2 if w2 != 0.0 else 0.0)
    return Evaluation(V, V1, V2, V3, d_c, grad, g1, g2, g3)
