"""Compiled local-control step (optional: ``pip install snakeshape[fast]`` brings numba).

The same maths as the numpy path of
:meth:`snakeshape.control.local_control.LocalController.step`, in compiled stages that
mirror the numpy modules one to one (each is tested against its counterpart):

=====================  ==============================================================
stage                  numpy counterpart
=====================  ==============================================================
:func:`chain`          :func:`snakeshape.kinematics.deforming.part_state` (FK, Eq. 6)
:func:`jacobian`       ``PartState.J`` (geometric J, Eq. 6)
:func:`target_at`      :meth:`snakeshape.control.trajectory.TargetTrajectory.at` (Eq. 12-16)
:func:`pose_error`     :func:`snakeshape.control.local_control.pose_error` (e, ν_d + K e)
:func:`damped_pinv`    :func:`snakeshape.control.local_control.damped_pinv` (J†, V2)
:func:`evaluation`     :func:`snakeshape.control.evaluation.evaluate` (Eq. 18-22, η)
:func:`control_law`    :func:`snakeshape.control.local_control.control_law` (Eq. 7-9)
:func:`local_step`     all of the above in order
:func:`local_rollout`  ``local_step`` for N periods against ideal servos, with the
                       controller's band, rate and joint limits (its ``rollout_local``)
=====================  ==============================================================

Inputs are structured arrays built once per controller (:func:`make_params`,
:func:`make_trajectory`, :func:`make_targets`); every stage returns a NamedTuple.
Without numba, ``AVAILABLE`` is False and the numpy path is used. The small SO(3)
helpers are repeated here on purpose: numba compiles them with the kernel
(``so3.py``'s versions use numpy's BLAS-backed products, which numba could only
compile with SciPy installed).
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np

from snakeshape.control.trajectory import BREAK_TOL, TargetTrajectory
from snakeshape.errors import SnakeshapeError

#: ``SNAKESHAPE_CONTROL_BACKEND=numpy`` runs the numpy path although numba is installed
#: (the test suite runs once this way too: a result that holds on one floating-point
#: path only is a pinned trajectory); ``auto`` (or unset): numba when installed.
BACKEND_ENV = "SNAKESHAPE_CONTROL_BACKEND"
_forced = os.environ.get(BACKEND_ENV, "auto").strip().lower() or "auto"
if _forced not in ("auto", "numpy"):
    raise SnakeshapeError(f"the environment variable {BACKEND_ENV} must be auto or numpy, "
                          f"got {_forced!r}")  # fmt: skip

try:  # pragma: no cover - depends on the install
    if _forced == "numpy":
        raise ImportError(f"{BACKEND_ENV}=numpy")
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover
    AVAILABLE = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        def wrap(f):
            return f

        return wrap


PARAMS_DTYPE = np.dtype(
    [
        ("link_length", "f8"),
        ("K", "f8", (6,)),
        ("k_v", "f8"),
        ("a1", "f8"),
        ("a2", "f8"),
        ("a3", "f8"),
        ("psi_th", "f8"),
        ("sigma_eps", "f8"),
        ("damping_max", "f8"),
        ("speed_limit", "f8"),
        ("tail", "f8"),
    ]
)
"""Constants of one controller: link length, gains, weights, damping, speed limit, and
whether the part ends at the tail point (1) or at its last joint (0)."""

TRAJECTORY_DTYPE = np.dtype(
    [
        ("p0", "f8", (3,)),
        ("p_mid", "f8", (3,)),
        ("p_end", "f8", (3,)),
        ("R0", "f8", (3, 3)),
        ("phi", "f8", (3,)),
        ("T", "f8"),
    ]
)
"""The target trajectory recorded at the switch (Eq. 12-16)."""

TARGETS_DTYPE = np.dtype([("index", "i8"), ("point", "f8", (3,))])
"""Shape target points of V3, one row each: part joint index, point in Σ_base (the
first row is the middle joint and p_st, whose distance is d_c)."""


def make_params(
    link_length: float,
    K: np.ndarray,
    k_v: float,
    a1: float,
    a2: float,
    a3: float,
    psi_th: float,
    sigma_eps: float,
    damping_max: float,
    speed_limit: float,
    tail: bool = False,
) -> np.ndarray:
    """A one-element :data:`PARAMS_DTYPE` array (``tail``: a tail part's chain)."""
    p = np.zeros(1, PARAMS_DTYPE)
    p["link_length"], p["K"], p["k_v"] = link_length, K, k_v
    p["a1"], p["a2"], p["a3"], p["psi_th"] = a1, a2, a3, psi_th
    p["sigma_eps"], p["damping_max"], p["speed_limit"] = sigma_eps, damping_max, speed_limit
    p["tail"] = 1.0 if tail else 0.0
    return p


def make_trajectory(trajectory: TargetTrajectory) -> np.ndarray:
    """A one-element :data:`TRAJECTORY_DTYPE` array from a ``TargetTrajectory``."""
    tr = np.zeros(1, TRAJECTORY_DTYPE)
    for f in ("p0", "p_mid", "p_end", "R0", "phi", "T"):
        tr[f] = getattr(trajectory, f)
    return tr


def make_targets(indices: list[int], points: list[np.ndarray]) -> np.ndarray:
    """A :data:`TARGETS_DTYPE` array, one row per shape target point."""
    out = np.zeros(len(indices), TARGETS_DTYPE)
    out["index"] = indices
    out["point"] = np.asarray(points, dtype=float).reshape(len(indices), 3)
    return out


class Chain(NamedTuple):
    """Kinematics of the part in Σ_base (fields as in ``PartState``)."""

    r: np.ndarray  # (n, 3) joint positions
    axes: np.ndarray  # (n, 3)
    frames: np.ndarray  # (n, 3, 3) B after each joint
    p: np.ndarray  # control point
    R: np.ndarray  # Σ_end


class Target(NamedTuple):
    """Desired pose and twist (fields as in ``TargetPoint``)."""

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    omega: np.ndarray


class PoseError(NamedTuple):
    e: np.ndarray  # [p_d - p; log(R_d R^T)^∨]
    nu: np.ndarray  # ν_d + K e


class Pinv(NamedTuple):
    """Damped pseudo-inverse J† = G^T with G = (J J^T + λ² I)^{-1} J."""

    G: np.ndarray  # (6, n)
    sigma_min: float
    damping: float  # λ
    V2: float  # 1/det(J J^T), inf if singular
    V2_damped: float  # 1/det(J J^T + λ² I)


class Evaluation(NamedTuple):
    """Eq. 18-22 and their gradients (fields as in ``evaluation.Evaluation``)."""

    V: float
    V1: float
    V2: float
    V3: float
    d_c: float
    grad: np.ndarray
    grad_V1: np.ndarray
    grad_V2: np.ndarray
    grad_V3: np.ndarray


class Law(NamedTuple):
    """Eq. 7-9 after the speed limit."""

    u: np.ndarray
    u_ctrl: np.ndarray
    u_evl: np.ndarray
    speed_scale: float
    peak: float  # max |u| before the limit


class Step(NamedTuple):
    """What one compiled step hands back (the fields of ``LocalStep``, flat: each
    returned array costs a box on the way out, so intermediates stay inside)."""

    u: np.ndarray
    u_ctrl: np.ndarray
    u_evl: np.ndarray
    error: np.ndarray
    r: np.ndarray
    axes: np.ndarray
    frames: np.ndarray
    p: np.ndarray  # the control point
    J: np.ndarray
    V: float
    V1: float
    V2: float
    V3: float
    d_c: float
    sigma_min: float
    damping: float
    speed_scale: float
    peak: float


@njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _mm(A, B):
    """Small matrix product by loops (numba's ``@`` would need SciPy's BLAS)."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            s = 0.0
            for q in range(k):
                s += A[i, q] * B[q, j]
            C[i, j] = s
    return C


@njit(cache=True)
def _mv(A, x):
    n, k = A.shape
    y = np.zeros(n)
    for i in range(n):
        s = 0.0
        for q in range(k):
            s += A[i, q] * x[q]
        y[i] = s
    return y


@njit(cache=True)
def _eigh_jacobi(A):
    """Eigen-decomposition of a small symmetric matrix (cyclic Jacobi), ascending."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale += a[i, j] * a[i, j]
    for _ in range(50):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(n):
            for q in range(p + 1, n):
                if a[p, q] == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                tt = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(tt * tt + 1.0)
                s = tt * c
                for k in range(n):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    w = np.empty(n)
    for i in range(n):
        w[i] = a[i, i]
    order = np.argsort(w)
    return w[order], V[:, order]


@njit(cache=True)
def _log_so3(R):
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    th = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return 0.5 * v
    if math.pi - th < 1e-4:
        B = 0.5 * (R + R.T) - c * np.eye(3)
        i = 0
        for k in range(1, 3):
            if B[k, k] > B[i, i]:
                i = k
        axis = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
        if axis[0] * v[0] + axis[1] * v[1] + axis[2] * v[2] < 0.0:
            axis = -axis
        return th * axis
    return (th / (2.0 * math.sin(th))) * v


@njit(cache=True)
def _exp_so3(phi):
    th = math.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * _mm(K, K)
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / th**2) * _mm(K, K)


@njit(cache=True)
def _phase(t, T):
    """τ = 2t/T snapped onto a breakpoint (as ``trajectory.phase``)."""
    tau = 2.0 * t / T
    k = round(tau)
    if 1 <= k <= 2 and abs(tau - k) < BREAK_TOL:
        return float(k)
    return tau


@njit(cache=True)
def chain(psi, link_length, tail=0.0):
    """Joint positions, axes and frames of the part (Eq. 6; ``part_state``); ``tail``
    non-zero: the control point is one link past the last joint (a tail part)."""
    n = psi.size
    l = link_length
    r = np.zeros((n, 3))
    axes = np.empty((n, 3))
    frames = np.empty((n, 3, 3))
    B = np.eye(3)
    rx = ry = rz = 0.0
    for k in range(n):
        c = math.cos(psi[k])
        s = math.sin(psi[k])
        r[k, 0], r[k, 1], r[k, 2] = rx, ry, rz
        if k % 2 == 0:  # the part starts with the front-end wheel's pitch joint
            for i in range(3):
                axes[k, i] = -B[i, 1]
                x, z = B[i, 0], B[i, 2]
                B[i, 0] = c * x + s * z
                B[i, 2] = -s * x + c * z
        else:
            for i in range(3):
                axes[k, i] = B[i, 2]
                x, y = B[i, 0], B[i, 1]
                B[i, 0] = c * x + s * y
                B[i, 1] = -s * x + c * y
        frames[k] = B
        rx += l * B[0, 0]
        ry += l * B[1, 0]
        rz += l * B[2, 0]
    p = np.array([rx, ry, rz]) if tail != 0.0 else r[n - 1].copy()
    return Chain(r, axes, frames, p, frames[n - 1].copy())


@njit(cache=True)
def jacobian(ch):
    """Geometric Jacobian, column k ``[a_k × (p - r_k); a_k]`` (Eq. 6)."""
    r, axes, p = ch.r, ch.axes, ch.p
    n = r.shape[0]
    J = np.empty((6, n))
    for k in range(n):
        v = _cross(axes[k, 0], axes[k, 1], axes[k, 2], p[0] - r[k, 0], p[1] - r[k, 1],
                   p[2] - r[k, 2])  # fmt: skip
        J[0, k], J[1, k], J[2, k] = v
        J[3, k], J[4, k], J[5, k] = axes[k, 0], axes[k, 1], axes[k, 2]
    return J


@njit(cache=True)
def target_at(trajectory, t):
    """Desired pose and twist at time t since the switch (Eq. 12-16 on SO(3))."""
    tr = trajectory[0]
    T = tr.T
    p0, pmid, pend = tr.p0, tr.p_mid, tr.p_end
    tau = _phase(t, T)
    if tau < 1.0:
        pd = p0 + (pmid - p0) * tau
        vd = 2.0 * (pmid - p0) / T
    elif tau < 2.0:
        pd = pmid + (pend - pmid) * (tau - 1.0)
        vd = 2.0 * (pend - pmid) / T
    else:
        pd = pend.copy()
        vd = np.zeros(3)
    R0 = tr.R0.copy()
    Rd = _mm(R0, _exp_so3(min(0.5 * tau, 1.0) * tr.phi))
    om = _mv(R0, tr.phi.copy()) / T if tau < 2.0 else np.zeros(3)
    return Target(pd, Rd, vd, om)


@njit(cache=True)
def pose_error(ch, target, K):
    """``e = [p_d - p; log(R_d R^T)^∨]`` and ``ν = [ṗ_d; R_e^T ω_d] + K e``."""
    e = np.empty(6)
    e[:3] = target.p - ch.p
    Re = _mm(target.R, ch.R.T.copy())
    e[3:] = _log_so3(Re)
    nu = np.empty(6)
    nu[:3] = target.v
    nu[3:] = _mv(Re.T.copy(), target.omega)
    for i in range(6):
        nu[i] += K[i] * e[i]
    return PoseError(e, nu)


@njit(cache=True)
def damped_pinv(J, sigma_eps, damping_max):
    """G = (J J^T + λ² I)^{-1} J with λ² = λ_max² (1 - (σ_min/ε)²) below ε."""
    A = _mm(J, J.T.copy())
    w, Q = _eigh_jacobi(A)
    sig = math.sqrt(max(w[0], 0.0))
    lam2 = 0.0
    if sig < sigma_eps:
        lam2 = damping_max**2 * (1.0 - (sig / sigma_eps) ** 2)
    wd = w + lam2
    if wd[0] <= 1e-300:  # exactly singular and no damping allowed
        for i in range(6):
            wd[i] = max(wd[i], 1e-12)
    G = _mm(_mm(Q / wd, Q.T.copy()), J)
    det = 1.0
    detd = 1.0
    for i in range(6):
        det *= w[i]
        detd *= wd[i]
    V2 = 1.0 / det if det > 1e-300 else math.inf
    return Pinv(G, sig, math.sqrt(lam2), V2, 1.0 / detd)


@njit(cache=True)
def evaluation(psi, ch, J, pinv, params, targets):
    """V (Eq. 18-22) and η = ∇V (Eq. 10); ∇V2 in O(n) from G (docs/method.md §5)."""
    prm = params[0]
    r, axes = ch.r, ch.axes
    n = psi.size
    g1 = np.zeros(n)
    V1 = 0.0
    for k in range(n):
        ex = abs(psi[k]) - prm.psi_th
        if ex > 0.0:
            V1 += ex**3
            g1[k] = 3.0 / n * ex * ex * (1.0 if psi[k] > 0 else -1.0)
    V1 /= n
    g3 = np.zeros(n)
    V3 = 0.0
    d_c = 0.0
    for j in range(targets.size):
        m = targets[j].index
        pt = targets[j].point
        d0 = r[m, 0] - pt[0]
        d1 = r[m, 1] - pt[1]
        d2 = r[m, 2] - pt[2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        V3 += dd
        if j == 0:
            d_c = math.sqrt(dd)
        for k in range(m):
            c0, c1, c2 = _cross(axes[k, 0], axes[k, 1], axes[k, 2], r[m, 0] - r[k, 0],
                                r[m, 1] - r[k, 1], r[m, 2] - r[k, 2])  # fmt: skip
            g3[k] += 2.0 * (c0 * d0 + c1 * d1 + c2 * d2)
    g2 = np.zeros(n)
    a1, a2, a3 = prm.a1, prm.a2, prm.a3
    if a2 != 0.0:
        G = pinv.G
        tail = np.zeros(3)
        head = np.zeros(3)
        tr = np.zeros(n)
        for k in range(n - 1, -1, -1):
            s0, s1, s2 = _cross(J[0, k], J[1, k], J[2, k], G[0, k], G[1, k], G[2, k])
            q0, q1, q2 = _cross(axes[k, 0], axes[k, 1], axes[k, 2], G[3, k], G[4, k], G[5, k])
            tail[0] += s0 + q0
            tail[1] += s1 + q1
            tail[2] += s2 + q2
            tr[k] = axes[k, 0] * tail[0] + axes[k, 1] * tail[1] + axes[k, 2] * tail[2]
        for k in range(n):
            tr[k] += J[0, k] * head[0] + J[1, k] * head[1] + J[2, k] * head[2]
            h0, h1, h2 = _cross(G[0, k], G[1, k], G[2, k], axes[k, 0], axes[k, 1], axes[k, 2])
            head[0] += h0
            head[1] += h1
            head[2] += h2
        g2 = -2.0 * pinv.V2_damped * tr
    grad = a1 * g1 + a3 * g3
    V = a1 * V1 + a3 * V3
    if a2 != 0.0:
        grad += a2 * g2
        V += a2 * pinv.V2
    return Evaluation(V, V1, pinv.V2, V3, d_c, grad, g1, g2, g3)


@njit(cache=True)
def control_law(G, J, nu, eta, k_v, speed_limit):
    """``u = J†ν + k_v (I - J†J) η`` (Eq. 7-9), scaled to the speed limit."""
    GT = G.T.copy()
    u_ctrl = _mv(GT, nu)
    u_evl = k_v * (eta - _mv(GT, _mv(J, eta)))
    u = u_ctrl + u_evl
    peak = 0.0
    for k in range(u.size):
        peak = max(peak, abs(u[k]))
    scale = 1.0
    if peak > speed_limit:
        scale = speed_limit / peak
        u = u * scale
    return Law(u, u_ctrl, u_evl, scale, peak)


@njit(cache=True)
def local_step(psi, params, trajectory, targets, t):
    """One local-control step at configuration ``psi`` and time ``t`` since the switch."""
    prm = params[0]
    ch = chain(psi, prm.link_length, prm.tail)
    J = jacobian(ch)
    err = pose_error(ch, target_at(trajectory, t), prm.K.copy())
    pv = damped_pinv(J, prm.sigma_eps, prm.damping_max)
    ev = evaluation(psi, ch, J, pv, params, targets)
    law = control_law(pv.G, J, err.nu, ev.grad, prm.k_v, prm.speed_limit)
    return Step(law.u, law.u_ctrl, law.u_evl, err.e, ch.r, ch.axes, ch.frames, ch.p, J, ev.V,
                ev.V1, ev.V2, ev.V3, ev.d_c, pv.sigma_min, pv.damping, law.speed_scale,
                law.peak)  # fmt: skip


class Rollout(NamedTuple):
    """What :func:`local_rollout` hands back (``SnakeController.rollout_local``'s fields)."""

    psi: np.ndarray  # (N+1, 2n-1) commanded joint angles, the start first
    error: np.ndarray  # (N, 6)
    d_c: np.ndarray
    V: np.ndarray
    V2: np.ndarray
    sigma_min: np.ndarray
    u: np.ndarray  # (N, n_c)
    speed_scale: np.ndarray
    middle_height: np.ndarray  # (N+1,)
    limited: int  # periods in which the rate limit acted
    finite: bool  # False: stopped at a non-finite joint speed (later rows unset)


@njit(cache=True)
def _command_period(cur, new, u, los, ncs, follow, trail_row, dt, band, rate, lim):
    """One period of ``SnakeController._local_step`` on the command ``cur`` (in place):
    each deforming part ``ψ += dt·u`` inside the safety band, the following joints set to
    ``trail_row``, the whole vector rate limited (``rate`` per period) and clipped to
    ``±lim``, the numpy controller's operations in its order. Returns 1 when the rate
    limit acted, else 0."""
    nj = cur.size
    for j in range(nj):
        new[j] = cur[j]
    i0 = 0
    for p in range(los.size):
        lo = los[p]
        for k in range(ncs[p]):
            d = cur[lo + k] + dt * u[i0 + k]
            d = min(d, cur[lo + k] + band)
            new[lo + k] = max(d, cur[lo + k] - band)
        i0 += ncs[p]
    for j in range(follow.size):
        new[follow[j]] = trail_row[j]
    peak = 0.0
    for j in range(nj):
        peak = max(peak, abs(new[j] - cur[j]))
    limited = 0
    if peak > rate:
        limited = 1
        for j in range(nj):
            st = min(new[j] - cur[j], rate)
            new[j] = cur[j] + max(st, -rate)
    for j in range(nj):
        cur[j] = max(min(new[j], lim[j]), -lim[j])
    return limited


@njit(cache=True)
def local_rollout(psi_cmd, lo, n_c, params, trajectory, targets, k0, dt, band, rate, lim,
                  tr_lo, trail, mid):  # fmt: skip
    """``trail.shape[0]`` periods of ``SnakeController._local_step`` against ideal servos.

    Each period: :func:`local_step` at the commanded part ``psi_cmd[lo:lo+n_c]`` and
    time ``(k0 + i)·dt``; ``ψ += dt·u`` inside the safety band; the trailing joints
    from ``tr_lo`` on set to ``trail[i]``; the whole vector rate limited (``rate`` per
    period) and clipped to ``±lim``, the same operations in the same order as the
    numpy controller. ``mid``: the middle joint's index in the part (its Σ_base
    height above the front-end wheel's axle is recorded).
    """
    N = trail.shape[0]
    nj = psi_cmd.size
    m = trail.shape[1]
    psi = np.empty((N + 1, nj))
    err = np.empty((N, 6))
    d_c = np.empty(N)
    V = np.empty(N)
    V2 = np.empty(N)
    smin = np.empty(N)
    u = np.empty((N, n_c))
    scale = np.empty(N)
    height = np.empty(N + 1)
    cur = psi_cmd.copy()
    psi[0] = cur
    new = np.empty(nj)
    limited = 0
    los = np.array([lo], dtype=np.int64)
    ncs = np.array([n_c], dtype=np.int64)
    follow = np.arange(tr_lo, tr_lo + m)
    for i in range(N):
        o = local_step(cur[lo : lo + n_c].copy(), params, trajectory, targets, (k0 + i) * dt)
        if not math.isfinite(o.peak):
            return Rollout(psi, err, d_c, V, V2, smin, u, scale, height, limited, False)
        height[i] = o.r[mid, 2] - o.r[0, 2]
        err[i] = o.error
        d_c[i], V[i], V2[i], smin[i], scale[i] = o.d_c, o.V, o.V2, o.sigma_min, o.speed_scale
        u[i] = o.u
        limited += _command_period(cur, new, o.u, los, ncs, follow, trail[i], dt, band, rate, lim)
        psi[i + 1] = cur
    ch = chain(cur[lo : lo + n_c].copy(), params[0].link_length, params[0].tail)
    height[N] = ch.r[mid, 2] - ch.r[0, 2]
    return Rollout(psi, err, d_c, V, V2, smin, u, scale, height, limited, True)


@njit(cache=True)
def multi_rollout(psi_cmd, c0, c1, los, ncs, middles, params, trajectories, world, k0, dt,
                  band, rate, lim, follow, trail):  # fmt: skip
    """``trail.shape[0]`` periods of local control of several parts against ideal servos:
    ``MultiLocalController.step`` and ``SnakeController._local_step`` compiled, the same
    operations in the same order (tested equal to them).

    ``c0:c1``: the chain from the first part's joint 2a_1 to the last part's 2b_m;
    ``los``, ``ncs``: each part's first joint (full vector, 0-based) and size;
    ``middles``: each middle joint's chain index; ``trajectories``: one record per
    part; ``world``: (m, 3) world-fixed targets in the first part's Σ_base;
    ``follow``: the following joints, set to ``trail[i]`` each period.
    """
    prm = params[0]
    N = trail.shape[0]
    nj = psi_cmd.size
    m = los.size
    nd = 0
    for j in range(m):
        nd += ncs[j]
    psi = np.empty((N + 1, nj))
    err = np.empty((N, 6 * m))
    d_c = np.empty(N)
    V = np.empty(N)
    V2s = np.empty(N)
    smin = np.empty(N)
    u_all = np.empty((N, nd))
    scale = np.empty(N)
    height = np.empty(N + 1)
    cur = psi_cmd.copy()
    psi[0] = cur
    new = np.empty(nj)
    limited = 0
    no_targets = np.zeros(0, TARGETS_DTYPE)
    K = prm.K.copy()
    g3 = np.empty(c1 - c0)  # per-period buffers, allocated once
    u_ctrl = np.empty(nd)
    u_evl = np.empty(nd)
    for i in range(N):
        t = (k0 + i) * dt
        ch = chain(cur[c0:c1].copy(), prm.link_length)
        r, axes = ch.r, ch.axes
        # V3 over all parts on the chain, its gradient for every chain joint
        g3[:] = 0.0
        V3 = 0.0
        dmax = 0.0
        for j in range(m):
            mj = middles[j]
            e0 = r[mj, 0] - world[j, 0]
            e1 = r[mj, 1] - world[j, 1]
            e2 = r[mj, 2] - world[j, 2]
            dd = e0 * e0 + e1 * e1 + e2 * e2
            V3 += dd
            dmax = max(dmax, math.sqrt(dd))
            for k in range(mj):
                x0, x1, x2 = _cross(axes[k, 0], axes[k, 1], axes[k, 2], r[mj, 0] - r[k, 0],
                                    r[mj, 1] - r[k, 1], r[mj, 2] - r[k, 2])  # fmt: skip
                g3[k] += 2.0 * (x0 * e0 + x1 * e1 + x2 * e2)
        # V1 over all deforming joints (1/N)
        V1 = 0.0
        V2 = 0.0
        sm = math.inf
        i0 = 0
        h0 = 0.0
        for j in range(m):
            lo, nc = los[j], ncs[j]
            q = cur[lo : lo + nc].copy()
            pc = chain(q, prm.link_length)
            if j == 0:
                h0 = pc.r[(nc - 1) // 2, 2] - pc.r[0, 2]
            J = jacobian(pc)
            pe = pose_error(pc, target_at(trajectories[j : j + 1], t), K)
            for a in range(6):
                err[i, 6 * j + a] = pe.e[a]
            pv = damped_pinv(J, prm.sigma_eps, prm.damping_max)
            V2 += pv.V2
            sm = min(sm, pv.sigma_min)
            eta = np.empty(nc)
            for k in range(nc):
                ex = abs(q[k]) - prm.psi_th
                g1 = 0.0
                if ex > 0.0:
                    V1 += ex**3
                    g1 = 3.0 / nd * ex * ex * (1.0 if q[k] > 0 else -1.0)
                eta[k] = prm.a1 * g1 + prm.a3 * g3[lo - c0 + k]
            if prm.a2 != 0.0:
                ev = evaluation(q, pc, J, pv, params, no_targets)
                for k in range(nc):
                    eta[k] += prm.a2 * ev.grad_V2[k]
            law = control_law(pv.G, J, pe.nu, eta, prm.k_v, math.inf)
            for k in range(nc):
                u_ctrl[i0 + k] = law.u_ctrl[k]
                u_evl[i0 + k] = law.u_evl[k]
            i0 += nc
        V1 /= nd
        u = u_ctrl + u_evl
        peak = 0.0
        for k in range(nd):
            peak = max(peak, abs(u[k]))
        if not math.isfinite(peak):
            return Rollout(psi, err, d_c, V, V2s, smin, u_all, scale, height, limited, False)
        sc = 1.0
        if peak > prm.speed_limit:
            sc = prm.speed_limit / peak
            u = u * sc
        height[i] = h0
        d_c[i], V2s[i], smin[i], scale[i] = dmax, V2, sm, sc
        V[i] = prm.a1 * V1 + prm.a3 * V3 + (prm.a2 * V2 if prm.a2 != 0.0 else 0.0)
        u_all[i] = u
        limited += _command_period(cur, new, u, los, ncs, follow, trail[i], dt, band, rate, lim)
        psi[i + 1] = cur
    pc = chain(cur[los[0] : los[0] + ncs[0]].copy(), prm.link_length)
    height[N] = pc.r[(ncs[0] - 1) // 2, 2] - pc.r[0, 2]
    return Rollout(psi, err, d_c, V, V2s, smin, u_all, scale, height, limited, True)


@njit(cache=True)
def wheel_speeds(q, dq, first_wheel, n_wheels, link_length, wheel_offset, wheel_radius):
    """General wheel rule (:func:`snakeshape.control.wheels.local_wheel_speeds`), compiled.

    ``q``, ``dq``: joint angles and rates from the part's first joint (2a, a pitch
    joint) to the tail, Σ_base at joint 2a held still; returns motor speeds
    ``(n_wheels, 2)``, zero for the wheels ahead of wheel ``a = first_wheel``.
    Wheel j hangs on the link behind joint 2j (chain index 2(j - a)); the tail
    wheel at the chain's end.
    """
    m = q.shape[0]
    out = np.zeros((n_wheels, 2))
    B = np.eye(3)
    r = np.zeros(3)
    om = np.zeros(3)  # angular velocity of the link behind the joints passed
    C = np.zeros(3)  # Σ (a_k ψ̇_k) × r_k over the joints passed
    pitch = True
    for k in range(m + 1):
        # velocity of chain point k (joint k, or the tail point): ω × r_k - C
        vx, vy, vz = _cross(om[0], om[1], om[2], r[0], r[1], r[2])
        vx, vy, vz = vx - C[0], vy - C[1], vz - C[2]
        if k < m:
            c, s = math.cos(q[k]), math.sin(q[k])
            if pitch:
                a0, a1, a2 = -B[0, 1], -B[1, 1], -B[2, 1]
            else:
                a0, a1, a2 = B[0, 2], B[1, 2], B[2, 2]
            w0, w1, w2 = a0 * dq[k], a1 * dq[k], a2 * dq[k]
            x0, y0, z0 = _cross(w0, w1, w2, r[0], r[1], r[2])
            C[0] += x0
            C[1] += y0
            C[2] += z0
            om[0] += w0
            om[1] += w1
            om[2] += w2
            for i in range(3):
                x, y, z = B[i, 0], B[i, 1], B[i, 2]
                if pitch:  # B Ry(-q): x' = c x + s z, z' = -s x + c z
                    B[i, 0], B[i, 2] = c * x + s * z, -s * x + c * z
                else:  # B Rz(q): x' = c x + s y, y' = -s x + c y
                    B[i, 0], B[i, 1] = c * x + s * y, -s * x + c * y
            pitch = not pitch
        j = n_wheels if k == m else (first_wheel + k // 2 if k % 2 == 0 else -1)
        if j > 0:
            roll = -(vx * B[0, 0] + vy * B[1, 0] + vz * B[2, 0])
            yaw = om[0] * B[0, 2] + om[1] * B[1, 2] + om[2] * B[2, 2]
            pt = -(om[0] * B[0, 1] + om[1] * B[1, 1] + om[2] * B[2, 1])
            out[j - 1, 0] = (roll - wheel_offset * yaw) / wheel_radius - pt
            out[j - 1, 1] = (roll + wheel_offset * yaw) / wheel_radius - pt
        if k < m:
            for i in range(3):
                r[i] += link_length * B[i, 0]
    return out


@njit(cache=True)
def shape_shift_command(offsets, s_head, e, fy, fp, ky, kp, lo, hi, My, Mp, lim, v_c,
                        inv_rw, lw_over_rw):  # fmt: skip
    """One shape shift command (:meth:`snakeshape.control.shape_shift.ShapeShift.current`).

    The running integrals at ``s_head + offsets`` on the piecewise-constant track
    (cells ``lo..hi-1``, edges ``e``, integrals ``fy``/``fp`` at the edges, linear
    beyond both ends), mapped by ``My``/``Mp`` to [ψ_raw (Eq. 3), window-mean κ_y at
    the wheels, mean κ_p over the wheels' links]; returns the saturated angles, the
    motor speeds (Eq. 5 and the link pitch rate) and the mask of saturated joints.
    """
    q = offsets.shape[0]
    Fy = np.empty(q)
    Fp = np.empty(q)
    for i in range(q):
        s = s_head + offsets[i]
        if s <= e[lo]:
            c = lo
        elif s >= e[hi]:
            c = hi - 1
        else:  # the cell c with e[c] <= s < e[c + 1]
            a, b = lo, hi
            while b - a > 1:
                mid = (a + b) // 2
                if e[mid] <= s:
                    a = mid
                else:
                    b = mid
            c = a
        if s >= e[hi]:
            d = s - e[hi]
            Fy[i] = fy[hi] + ky[c] * d
            Fp[i] = fp[hi] + kp[c] * d
        else:
            d = s - e[c]
            Fy[i] = fy[c] + ky[c] * d
            Fp[i] = fp[c] + kp[c] * d
    m = My.shape[0]
    z = np.zeros(m)
    for r in range(m):  # My Fy + Mp Fp, by hand (numba's @ would need SciPy's BLAS)
        acc = 0.0
        for i in range(q):
            acc += My[r, i] * Fy[i] + Mp[r, i] * Fp[i]
        z[r] = acc
    nj = lim.shape[0]
    nw = (z.shape[0] - nj) // 2
    psi = np.empty(nj)
    over = np.zeros(nj, dtype=np.bool_)
    for j in range(nj):
        v = z[j]
        if v > lim[j]:
            v, over[j] = lim[j], True
        elif v < -lim[j]:
            v, over[j] = -lim[j], True
        psi[j] = v
    speeds = np.empty((nw, 2))
    for w in range(nw):
        base = v_c * inv_rw - v_c * z[nj + nw + w]
        side = lw_over_rw * v_c * z[nj + w]
        speeds[w, 0] = base - side
        speeds[w, 1] = base + side
    return psi, speeds, over
