"""Compiled static-stability margins along a previewed shape sequence (numba, optional).

The margin of :func:`snakeshape.autonomy.stability.static_stability` for many shapes
with one contact mask and one head attitude, gravity along world -z: forward
kinematics, centre of mass, contact points (wheel discs' lowest points, link
undersides' lowest edges), the support polygon (Andrew's monotone chain) and the
signed distance of the centre of mass to it, the same steps in the same order as the
numpy functions of :mod:`~snakeshape.autonomy.stability` (tested against them). The
planner's preview samples the margin every half second of each candidate; this is
what keeps a candidate's check to a fraction of a millisecond.
Without numba, :data:`AVAILABLE` is False and the numpy path is used.
"""

from __future__ import annotations

import math

import numpy as np

from snakeshape.control.kernels import AVAILABLE, njit

__all__ = ["AVAILABLE", "support_margins"]

_TOL = 1e-9  # convex_hull_2d's collinearity tolerance


@njit(cache=True)
def _pose(q, R0, l):
    """Joint points (2n+1, 3) and link rotations (2n, 3, 3) from the head at the origin."""
    n_l = q.size + 1
    points = np.zeros((n_l + 1, 3))
    rots = np.empty((n_l, 3, 3))
    R = R0.copy()
    for k in range(1, n_l + 1):
        rots[k - 1] = R
        for i in range(3):
            points[k, i] = points[k - 1, i] - l * R[i, 0]
        if k < n_l:
            c, s = math.cos(q[k - 1]), math.sin(q[k - 1])
            R = R.copy()
            if k % 2 == 1:  # yaw: R Rz(ψ)
                for i in range(3):
                    x, y = R[i, 0], R[i, 1]
                    R[i, 0] = c * x + s * y
                    R[i, 1] = -s * x + c * y
            else:  # pitch: R Ry(ψ)
                for i in range(3):
                    x, z = R[i, 0], R[i, 2]
                    R[i, 0] = c * x - s * z
                    R[i, 2] = s * x + c * z
    return points, rots


@njit(cache=True)
def _hull(p):
    """Counter-clockwise hull indices of 2-D points (``convex_hull_2d``)."""
    m = p.shape[0]
    o1 = np.argsort(p[:, 1], kind="mergesort")
    order = o1[np.argsort(p[o1, 0], kind="mergesort")]  # by x, then y
    lower = np.empty(m, dtype=np.int64)
    nl = 0
    for i in order:
        while nl >= 2:
            a, b = lower[nl - 2], lower[nl - 1]
            cr = (p[b, 0] - p[a, 0]) * (p[i, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (
                p[i, 0] - p[a, 0]
            )
            if cr > _TOL:
                break
            nl -= 1
        lower[nl] = i
        nl += 1
    upper = np.empty(m, dtype=np.int64)
    nu = 0
    for t in range(m - 1, -1, -1):
        i = order[t]
        while nu >= 2:
            a, b = upper[nu - 2], upper[nu - 1]
            cr = (p[b, 0] - p[a, 0]) * (p[i, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (
                p[i, 0] - p[a, 0]
            )
            if cr > _TOL:
                break
            nu -= 1
        upper[nu] = i
        nu += 1
    h = np.concatenate((lower[: max(nl - 1, 0)], upper[: max(nu - 1, 0)]))
    if h.size == 0:
        return order[:1].copy()
    if h.size == 2:
        d0, d1 = abs(p[h[0], 0] - p[h[1], 0]), abs(p[h[0], 1] - p[h[1], 1])
        tol = math.sqrt(_TOL)  # np.allclose(atol=√tol), rtol 1e-5
        if d0 <= tol + 1e-5 * abs(p[h[1], 0]) and d1 <= tol + 1e-5 * abs(p[h[1], 1]):
            return h[:1].copy()
    return h


@njit(cache=True)
def _seg_dist(cx, cy, ax, ay, bx, by):
    abx, aby = bx - ax, by - ay
    t = ((cx - ax) * abx + (cy - ay) * aby) / max(abx * abx + aby * aby, 1e-300)
    t = min(max(t, 0.0), 1.0)
    dx, dy = cx - (ax + t * abx), cy - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _margin(cx, cy, p, h):
    """``polygon_margin``: signed distance to the hull's boundary, positive inside."""
    if h.size == 0:
        return -math.inf
    if h.size == 1:
        dx, dy = cx - p[h[0], 0], cy - p[h[0], 1]
        return -math.sqrt(dx * dx + dy * dy)
    if h.size == 2:
        return -_seg_dist(cx, cy, p[h[0], 0], p[h[0], 1], p[h[1], 0], p[h[1], 1])
    inside = True
    best_in, best_out = math.inf, math.inf
    for e in range(h.size):
        a, b = h[e], h[(e + 1) % h.size]
        abx, aby = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1]
        L = math.sqrt(abx * abx + aby * aby)
        side = (abx * (cy - p[a, 1]) - aby * (cx - p[a, 0])) / L
        if side < 0:
            inside = False
        best_in = min(best_in, side)
        best_out = min(best_out, _seg_dist(cx, cy, p[a, 0], p[a, 1], p[b, 0], p[b, 1]))
    return best_in if inside else -best_out


@njit(cache=True)
def _margins(psi, R0, l, lw, rw, wheel, link, mass, cross):
    """Margins of each row of ``psi`` (see :func:`support_margins`)."""
    K = psi.shape[0]
    m_link, m_wheel = mass[0], mass[1]
    half_w, half_h, fill = cross[0], cross[1], cross[2]
    n_pairs = wheel.shape[0]  # n + 1 (pair 0: the head's dummy)
    n_pts = 0
    for j in range(n_pairs):
        for s in range(2):
            if wheel[j, s]:
                n_pts += 1
    for k in range(link.size):
        if link[k]:
            n_pts += 2
    out = np.empty(K)
    pts = np.empty((n_pts, 2))
    for r in range(K):
        points, rots = _pose(psi[r], R0, l)
        n_l = rots.shape[0]
        com = np.zeros(3)
        for k in range(n_l):
            for i in range(3):
                com[i] += m_link * 0.5 * (points[k, i] + points[k + 1, i])
        c = 0
        for j in range(n_pairs):
            idx = 0 if j == 0 else 2 * j  # centre: joint 2j (the head point for pair 0)
            ri = 0 if j == 0 else 2 * j - 1  # its axle: link 1's y, link 2j's y
            ax = rots[ri, :, 1]
            az = ax[2]  # axle · up
            dx, dy, dz = az * ax[0], az * ax[1], -1.0 + az * ax[2]
            nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
            if nrm > 1e-9:
                dx, dy, dz = dx / nrm, dy / nrm, dz / nrm
            else:
                dx = dy = dz = 0.0
            for s in range(2):
                sg = 1.0 if s == 0 else -1.0  # left: + l_w along the axle
                wx = points[idx, 0] + sg * lw * ax[0]
                wy = points[idx, 1] + sg * lw * ax[1]
                wz = points[idx, 2] + sg * lw * ax[2]
                com[0] += m_wheel * wx
                com[1] += m_wheel * wy
                com[2] += m_wheel * wz
                if wheel[j, s]:
                    pts[c, 0] = wx + rw * dx
                    pts[c, 1] = wy + rw * dy
                    c += 1
        for k in range(n_l):
            if not link[k]:
                continue
            R = rots[k]
            dl1, dl2 = -R[2, 1], -R[2, 2]  # gravity in the link's frame (y, z)
            y = half_w * min(max(dl1 / 0.05, -1.0), 1.0)
            z = half_h * min(max(dl2 / 0.05, -1.0), 1.0)
            hx = fill * l / 2
            for e in range(2):
                sg = 1.0 if e == 0 else -1.0  # front, rear
                for i in range(2):
                    mid = 0.5 * (points[k, i] + points[k + 1, i])
                    pts[c, i] = mid + (R[i, 1] * y + R[i, 2] * z) + sg * hx * R[i, 0]
                c += 1
        total = m_link * n_l + m_wheel * 2 * n_pairs
        cx, cy = com[0] / total, com[1] / total
        if n_pts == 0:
            out[r] = -math.inf
            continue
        mg = _margin(cx, cy, pts, _hull(pts))
        out[r] = mg if math.isfinite(mg) else -math.inf
    return out


def support_margins(
    psi: np.ndarray,
    head_rotation: np.ndarray,
    link_length: float,
    wheel_offset: float,
    wheel_radius: float,
    wheel_contact: np.ndarray,
    link_contact: np.ndarray,
    geom: object,
) -> np.ndarray:
    """Static-stability margin [m] of each shape ``psi[k]`` (rows), ``-inf`` without support.

    Args:
        psi: (K, 2n-1) joint angles.
        head_rotation: the head link's world rotation (from its IMU).
        wheel_contact: bool (n+1, 2); link_contact: bool (2n,): the contacts.
        geom: a :class:`~snakeshape.autonomy.stability.BodyGeometry`.
    """
    g = geom
    mass = np.array([g.link_mass, g.wheel_mass])  # type: ignore[attr-defined]
    cross = np.array([g.link_width / 2, g.link_height / 2, g.link_fill])  # type: ignore[attr-defined]
    return _margins(np.ascontiguousarray(psi, dtype=float),
                    np.ascontiguousarray(head_rotation, dtype=float), float(link_length),
                    float(wheel_offset), float(wheel_radius),
                    np.ascontiguousarray(wheel_contact, dtype=np.bool_),
                    np.ascontiguousarray(link_contact, dtype=np.bool_), mass, cross)  # fmt: skip
