"""Compiled local-control step (optional: ``pip install snakeshape[fast]`` brings numba).

:func:`local_step` is the same maths as the numpy path of
:meth:`snakeshape.control.local_control.LocalController.step` (Eq. 6-10 with the METHOD §4-5
conventions: chain kinematics in Σ_base, geometric J, SO(3) error, damped J†, V1/V2/V3
and their analytic gradients, Eq. 7-9, speed limit) in one compiled function; the
tests check that both agree to round-off. Without numba, ``AVAILABLE`` is False and
the numpy path is used. The small SO(3) helpers are repeated here on purpose:
numba compiles them with the kernel (``so3.py``'s versions use numpy's BLAS-backed
products, which numba could only compile with SciPy installed).
"""

from __future__ import annotations

import math

import numpy as np

from snakeshape.control.trajectory import BREAK_TOL

try:  # pragma: no cover - depends on the install
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover
    AVAILABLE = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        def wrap(f):
            return f

        return wrap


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
    tau = 2.0 * t / T
    k = round(tau)
    if 1 <= k <= 2 and abs(tau - k) < BREAK_TOL:
        return float(k)
    return tau


@njit(cache=True)
def local_step(psi, l, K, k_v, a1, a2, a3, psi_th, sigma_eps, damping_max, speed_limit,
               t_idx, t_pts, p0, pmid, pend, R0, phi, T, t):  # fmt: skip
    n = psi.size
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
    p = r[n - 1].copy()
    J = np.empty((6, n))
    for k in range(n):
        v = _cross(axes[k, 0], axes[k, 1], axes[k, 2], p[0] - r[k, 0], p[1] - r[k, 1],
                   p[2] - r[k, 2])  # fmt: skip
        J[0, k], J[1, k], J[2, k] = v
        J[3, k], J[4, k], J[5, k] = axes[k, 0], axes[k, 1], axes[k, 2]
    # target trajectory (Eq. 12-16 on SO(3))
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
    Rd = _mm(R0, _exp_so3(min(0.5 * tau, 1.0) * phi))
    om = _mv(R0, phi) / T if tau < 2.0 else np.zeros(3)
    e = np.empty(6)
    e[:3] = pd - p
    Re = _mm(Rd, frames[n - 1].T.copy())
    e[3:] = _log_so3(Re)
    nu = np.empty(6)
    nu[:3] = vd
    nu[3:] = _mv(Re.T.copy(), om)
    nu += K * e
    # damped pseudo-inverse
    A = _mm(J, J.T.copy())
    w, Q = _eigh_jacobi(A)
    sig = math.sqrt(max(w[0], 0.0))
    lam2 = 0.0
    if sig < sigma_eps:
        lam2 = damping_max**2 * (1.0 - (sig / sigma_eps) ** 2)
    wd = w + lam2
    for i in range(6):
        if wd[i] <= 1e-300:
            wd[i] = 1e-12
    G = _mm(_mm(Q / wd, Q.T.copy()), J)
    det = 1.0
    detd = 1.0
    for i in range(6):
        det *= w[i]
        detd *= wd[i]
    V2 = 1.0 / det if det > 1e-300 else math.inf
    # evaluation function and η = ∇V
    eta = np.zeros(n)
    V1 = 0.0
    for k in range(n):
        ex = abs(psi[k]) - psi_th
        if ex > 0.0:
            V1 += ex**3
            eta[k] += a1 * 3.0 / n * ex * ex * (1.0 if psi[k] > 0 else -1.0)
    V1 /= n
    V3 = 0.0
    d_c = 0.0
    for j in range(t_idx.size):
        m = t_idx[j]
        d0 = r[m, 0] - t_pts[j, 0]
        d1 = r[m, 1] - t_pts[j, 1]
        d2 = r[m, 2] - t_pts[j, 2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        V3 += dd
        if j == 0:
            d_c = math.sqrt(dd)
        for k in range(m):
            c0, c1, c2 = _cross(axes[k, 0], axes[k, 1], axes[k, 2], r[m, 0] - r[k, 0],
                                r[m, 1] - r[k, 1], r[m, 2] - r[k, 2])  # fmt: skip
            eta[k] += a3 * 2.0 * (c0 * d0 + c1 * d1 + c2 * d2)
    V = a1 * V1 + a3 * V3
    if a2 != 0.0:
        V += a2 * V2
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
        eta -= 2.0 * a2 / detd * tr
    GT = G.T.copy()
    u_ctrl = _mv(GT, nu)
    u_evl = k_v * (eta - _mv(GT, _mv(J, eta)))
    u = u_ctrl + u_evl
    peak = 0.0
    for k in range(n):
        peak = max(peak, abs(u[k]))
    scale = 1.0
    if peak > speed_limit:
        scale = speed_limit / peak
        u = u * scale
    out = np.array([V, V1, V2, V3, d_c, sig, math.sqrt(lam2), scale, peak])
    return u, u_ctrl, u_evl, e, r, axes, frames, J, out
