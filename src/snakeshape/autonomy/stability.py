"""Static stability of the whole body: support polygon, margin and force angle.

Beyond the paper (its Sect. 5 names tipping as an open problem). The body is placed
in the world by forward kinematics (:func:`~snakeshape.kinematics.robot.forward_kinematics`)
from the joint angles and the head pose (head point position and the head IMU's
orientation; only the orientation matters here, and of it only the part relative
to gravity). Given which wheels and link undersides touch the terrain:

* **contact points**: the lowest point of each wheel disc in contact (radius
  ``r_w``, in the plane normal to its axle, offset ``±l_w`` along the axle), and
  the two ends of the lowest edge of each link underside in contact;
* **support polygon**: the convex hull of the contact points projected on the
  ground plane (the plane normal to gravity);
* **margin**: signed distance of the centre of mass's projection to the polygon's
  boundary, positive inside. A single point or a line is a degenerate support:
  its margin is minus the distance to it (0 when the centre of mass lies on it);
* **force angle** (Papadopoulos & Rey 1996): for each tip-over axis (polygon edge,
  in 3-D), the signed angle between gravity and the vector from the centre of mass
  to the axis; positive is stable. It also sees the height of the centre of mass:
  on a flat straight body it is ``atan(l_w / r_w)``.

A body-wide roll estimate (:func:`link_rolls`) reads every link's roll from the
same FK, so a body lying on its side is seen even when the head link is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_positive
from snakeshape.kinematics.robot import (
    BodyPose,
    RobotParams,
    forward_kinematics,
    unit_up,
    wheel_disc_centres,
    wheel_ground_points,
)
from snakeshape.kinematics.so3 import matrix_from_quat as quat_to_rotation

_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class BodyGeometry:
    """Masses and link cross-section (defaults: the twin's, ``sim.model.SimParams``).

    Attributes:
        link_mass: one link with its servo [kg]; its centre of mass is the link's midpoint.
        wheel_mass: one wheel [kg] (active pairs 1..n and the head's dummy pair).
        link_width, link_height: cross-section of a link's body [m].
        link_fill: fraction of ``l`` the link's body occupies (centred on the link).
    """

    link_mass: float = 0.3
    wheel_mass: float = 0.05
    link_width: float = 0.07
    link_height: float = 0.07
    link_fill: float = 0.82

    def __post_init__(self) -> None:
        for f in ("link_mass", "wheel_mass", "link_width", "link_height", "link_fill"):
            object.__setattr__(self, f, require_positive(f"BodyGeometry.{f}", getattr(self, f)))
        if self.link_fill > 1.0:
            raise SnakeshapeError(f"BodyGeometry.link_fill must be in (0, 1], got {self.link_fill}")


class Support(Enum):
    """Shape of the support region."""

    NONE = "none"
    POINT = "point"
    LINE = "line"
    POLYGON = "polygon"


class Stability(NamedTuple):
    """Result of :func:`static_stability` (world frame unless stated).

    Attributes:
        margin: signed distance [m] of the centre of mass's ground projection to the
            support polygon's boundary, positive inside (``-inf`` without contacts).
        force_angle: smallest signed force angle [rad] over the tip-over axes
            (``nan`` unless the support is a polygon).
        support: :class:`Support` kind.
        com: centre of mass (3,).
        contact_points: (m, 3) contact points used.
        contact_labels: one label per point: ``"w{j}l"``/``"w{j}r"`` (wheel 0 is the
            head's dummy pair) or ``"b{k}f"``/``"b{k}r"`` (front/rear end of link k's
            underside).
        hull: indices into ``contact_points`` of the support polygon, counter-clockwise
            seen from above.
        critical_edge: the hull edge ``(i, j)`` (indices into ``contact_points``) the
            margin is measured to, or ``None``.
    """

    margin: float
    force_angle: float
    support: Support
    com: np.ndarray
    contact_points: np.ndarray
    contact_labels: tuple[str, ...]
    hull: tuple[int, ...]
    critical_edge: tuple[int, int] | None


# ------------------------------------------------------------------ geometry
def ground_basis(up: ArrayLike = _UP) -> np.ndarray:
    """(2, 3) orthonormal basis ``e1, e2`` of the ground plane; ``(e1, e2, up)`` right-handed."""
    u = unit_up(up)
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = a - (a @ u) * u
    e1 /= math.sqrt(float(e1 @ e1))
    e2 = np.array([u[1] * e1[2] - u[2] * e1[1], u[2] * e1[0] - u[0] * e1[2],
                   u[0] * e1[1] - u[1] * e1[0]])  # fmt: skip
    return np.stack([e1, e2])


def body_pose(
    robot: RobotParams,
    psi: ArrayLike,
    head_quat: ArrayLike | None = None,
    head_position: ArrayLike = (0.0, 0.0, 0.0),
) -> BodyPose:
    """FK placed by the head pose: ``head_quat`` is the head IMU's (w, x, y, z)."""
    R = None if head_quat is None else quat_to_rotation(head_quat)
    return forward_kinematics(robot, psi, head_position, R)


def centre_of_mass(robot: RobotParams, pose: BodyPose, geom: BodyGeometry | None = None):
    """Whole-body centre of mass: link midpoints and every wheel (dummy pair included)."""
    g = geom or BodyGeometry()
    mids = 0.5 * (pose.points[:-1] + pose.points[1:])
    wheels = wheel_disc_centres(robot, pose)
    m_l, m_w = g.link_mass * len(mids), g.wheel_mass * len(wheels)
    return (g.link_mass * mids.sum(axis=0) + g.wheel_mass * wheels.sum(axis=0)) / (m_l + m_w)


def belly_ground_points(
    robot: RobotParams, pose: BodyPose, geom: BodyGeometry | None = None, up: ArrayLike = _UP
) -> np.ndarray:
    """(2n, 2, 3) front and rear end of each link's lowest long edge (its underside when upright).

    The link's box is centred on the link; across the link, the point is the box
    cross-section's support point toward gravity (the middle of a face lying flat).
    """
    g = geom or BodyGeometry()
    u = unit_up(up)
    R = pose.link_rotations
    mids = 0.5 * (pose.points[:-1] + pose.points[1:])
    down_local = -(R.transpose(0, 2, 1) @ u)  # gravity in each link's frame
    half = np.array([g.link_width / 2, g.link_height / 2])
    # smooth support point of the rectangle (y, z): saturates at the corners
    yz = half * np.clip(down_local[:, 1:] / 0.05, -1.0, 1.0)
    off = R[:, :, 1] * yz[:, :1] + R[:, :, 2] * yz[:, 1:]
    hx = g.link_fill * robot.link_length / 2
    front = mids + off + hx * R[:, :, 0]
    rear = mids + off - hx * R[:, :, 0]
    return np.stack([front, rear], axis=1)


def link_rolls(pose: BodyPose, up: ArrayLike = _UP) -> np.ndarray:
    """Roll of each link about its own x axis [rad], in (-π, π]: 0 upright, ±π on its back.

    ``atan2(y_k · up, z_k · up)``: the full-range form (``asin`` of ``y_k · up`` cannot
    tell a link on its back from an upright one).
    """
    u = unit_up(up)
    R = pose.link_rotations
    return np.arctan2(R[:, :, 1] @ u, R[:, :, 2] @ u)


def body_roll(pose: BodyPose, up: ArrayLike = _UP) -> float:
    """Body-wide roll [rad]: circular mean of the link rolls (all links weigh the same)."""
    r = link_rolls(pose, up)
    return float(math.atan2(float(np.sin(r).sum()), float(np.cos(r).sum())))


# ------------------------------------------------------------ convex support
def convex_hull_2d(pts: np.ndarray, tol: float = 1e-9) -> list[int]:
    """Indices of the convex hull of 2-D points, counter-clockwise (Andrew's monotone chain).

    Collinear points are dropped; all-coincident points give one index, collinear
    ones the two extremes.
    """
    p = np.asarray(pts, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise SnakeshapeError(f"convex_hull_2d needs (m, 2) points, got {p.shape}")
    if len(p) == 0:
        return []
    order = sorted(range(len(p)), key=lambda i: (p[i, 0], p[i, 1]))

    def cross(o: int, a: int, b: int) -> float:
        return float((p[a, 0] - p[o, 0]) * (p[b, 1] - p[o, 1])
                     - (p[a, 1] - p[o, 1]) * (p[b, 0] - p[o, 0]))  # fmt: skip

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= tol:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= tol:
            upper.pop()
        upper.append(i)
    hull = lower[:-1] + upper[:-1]
    if not hull:
        return [order[0]]
    if len(hull) == 2 and np.allclose(p[hull[0]], p[hull[1]], atol=math.sqrt(tol)):
        return [hull[0]]
    return hull


def _seg_dist(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip((c - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0))
    d = c - (a + t * ab)
    return math.sqrt(float(d @ d))


def polygon_margin(
    point: ArrayLike, pts: np.ndarray, hull: list[int]
) -> tuple[float, tuple[int, int] | None]:
    """Signed distance of ``point`` to the hull's boundary (positive inside) and the nearest edge.

    One point or a segment (``len(hull) < 3``): minus the distance to it.
    """
    c = np.asarray(point, dtype=float)
    if not hull:
        return -math.inf, None
    if len(hull) == 1:
        return -math.sqrt(float((c - pts[hull[0]]) @ (c - pts[hull[0]]))), None
    if len(hull) == 2:
        i, j = hull
        return -_seg_dist(c, pts[i], pts[j]), (i, j)
    inside = True
    best_in, best_out = math.inf, math.inf
    e_in: tuple[int, int] | None = None
    e_out: tuple[int, int] | None = None
    for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
        ab = pts[b] - pts[a]
        L = math.sqrt(float(ab @ ab))
        side = float(ab[0] * (c[1] - pts[a, 1]) - ab[1] * (c[0] - pts[a, 0])) / L  # left > 0
        if side < 0:
            inside = False
        if side < best_in:
            best_in, e_in = side, (a, b)
        d = _seg_dist(c, pts[a], pts[b])
        if d < best_out:
            best_out, e_out = d, (a, b)
    if inside:
        return best_in, e_in
    return -best_out, e_out


def force_angles(
    com: np.ndarray, pts3: np.ndarray, hull: list[int], up: ArrayLike = _UP
) -> np.ndarray:
    """Force-angle of each hull edge (Papadopoulos & Rey 1996) under gravity alone [rad].

    Edge ``hull[i] → hull[i+1]`` is the tip-over axis â; ``l`` the component of
    ``axis point - com`` normal to â; ``f`` gravity's component normal to â; the angle
    is ``σ arccos(f̂·l̂)`` with σ = +1 when gravity's moment about â turns the centre of
    mass back over the polygon.
    """
    u = unit_up(up)
    f_r = -u
    out = np.empty(len(hull))
    for n, (a, b) in enumerate(zip(hull, hull[1:] + hull[:1], strict=True)):
        ax = pts3[b] - pts3[a]
        ax = ax / math.sqrt(float(ax @ ax))
        lv = pts3[a] - com
        lv = lv - (lv @ ax) * ax
        f = f_r - (f_r @ ax) * ax
        nl, nf = math.sqrt(float(lv @ lv)), math.sqrt(float(f @ f))
        if nl < 1e-12 or nf < 1e-12:
            out[n] = 0.0
            continue
        ang = math.acos(max(-1.0, min(1.0, float(lv @ f) / (nl * nf))))
        r = com - pts3[a]
        moment = np.array([r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                           r[0] * f[1] - r[1] * f[0]]) @ ax  # fmt: skip
        out[n] = ang if moment < 0 else -ang
    return out


# ------------------------------------------------------------------ the call
def contact_set(
    robot: RobotParams,
    pose: BodyPose,
    wheel_contact: ArrayLike,
    link_contact: ArrayLike,
    geom: BodyGeometry | None = None,
    up: ArrayLike = _UP,
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Contact points and labels from contact masks.

    Args:
        wheel_contact: bool ``(n+1, 2)``: pair j (0 = head dummy), left/right.
        link_contact: bool ``(2n,)``: link k's underside touches (e.g. belly force > 0).
    """
    n = robot.n_wheels
    wc = np.asarray(wheel_contact, dtype=bool)
    lc = np.asarray(link_contact, dtype=bool)
    if wc.shape != (n + 1, 2):
        raise SnakeshapeError(f"wheel_contact must have shape ({n + 1}, 2), got {wc.shape}")
    if lc.shape != (robot.n_links,):
        raise SnakeshapeError(f"link_contact must have shape ({robot.n_links},), got {lc.shape}")
    wp = wheel_ground_points(robot, pose, up)
    bp = belly_ground_points(robot, pose, geom, up)
    pts: list[np.ndarray] = []
    labels: list[str] = []
    for j, s in zip(*np.nonzero(wc), strict=True):
        pts.append(wp[j, s])
        labels.append(f"w{j}{'lr'[s]}")
    for k in np.flatnonzero(lc):
        for e, tag in ((0, "f"), (1, "r")):
            pts.append(bp[k, e])
            labels.append(f"b{k + 1}{tag}")
    arr = np.array(pts) if pts else np.zeros((0, 3))
    return arr, tuple(labels)


def support_stability(
    com: ArrayLike, contact_points: ArrayLike, labels: tuple[str, ...] = (), up: ArrayLike = _UP
) -> Stability:
    """Margin and force angle of a centre of mass over given 3-D contact points."""
    c = np.asarray(com, dtype=float)
    P = np.asarray(contact_points, dtype=float).reshape(-1, 3)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or not np.all(np.isfinite(P)):
        raise SnakeshapeError("com must be a finite 3-vector and contact points finite (m, 3)")
    u = unit_up(up)
    B = ground_basis(u)
    labels = labels or tuple(f"p{i}" for i in range(len(P)))
    if len(P) == 0:
        return Stability(-math.inf, math.nan, Support.NONE, c, P, labels, (), None)
    p2, c2 = P @ B.T, B @ c
    hull = convex_hull_2d(p2)
    margin, edge = polygon_margin(c2, p2, hull)
    kind = (Support.POINT, Support.LINE, Support.POLYGON)[min(len(hull), 3) - 1]
    fa = math.nan
    if kind is Support.POLYGON:
        fa = float(np.min(force_angles(c, P, hull, u)))
    return Stability(float(margin), fa, kind, c, P, labels, tuple(hull), edge)


def static_stability(
    robot: RobotParams,
    psi: ArrayLike,
    wheel_contact: ArrayLike,
    link_contact: ArrayLike,
    head_quat: ArrayLike | None = None,
    geom: BodyGeometry | None = None,
    up: ArrayLike = _UP,
) -> Stability:
    """Stability of the body from its joint angles, head IMU and contact masks.

    Args:
        robot: robot parameters.
        psi: joint angles (2n-1,).
        wheel_contact: bool (n+1, 2), pair 0 = head dummy; link_contact: bool (2n,).
        head_quat: head IMU orientation (w, x, y, z); identity if ``None``.
        geom: masses and link cross-section.
        up: world up (gravity is ``-up``).
    """
    pose = body_pose(robot, psi, head_quat)
    com = centre_of_mass(robot, pose, geom)
    pts, labels = contact_set(robot, pose, wheel_contact, link_contact, geom, up)
    return support_stability(com, pts, labels, up)


def ground_points_batch(
    robot: RobotParams,
    psi: np.ndarray,
    head_position: ArrayLike,
    head_rotation: ArrayLike,
    geom: BodyGeometry | None = None,
) -> np.ndarray:
    """The lowest points of the body for many shapes at one head pose, world z up.

    ``psi``: (S, 2n-1). Returns (S, 2(n+1) + 6n, 3): each wheel pair's lowest points
    (left, right; pair 0 = head dummy) as :func:`wheel_ground_points`, then each link's
    underside front, middle and rear as :func:`belly_ground_points` (tested equal to
    them on :func:`~snakeshape.kinematics.robot.forward_kinematics`), computed for all
    shapes at once (the preview's whole-body check runs this on every sampled shape).
    """
    g = geom or BodyGeometry()
    q = np.asarray(psi, dtype=float)
    S, n_l, l = q.shape[0], robot.n_links, robot.link_length
    R = np.broadcast_to(np.asarray(head_rotation, dtype=float), (S, 3, 3)).copy()
    P = np.broadcast_to(np.asarray(head_position, dtype=float), (S, 3)).copy()
    points = np.empty((S, n_l + 1, 3))
    rots = np.empty((S, n_l, 3, 3))
    points[:, 0] = P
    for k in range(1, n_l + 1):
        rots[:, k - 1] = R
        P = P - l * R[:, :, 0]
        points[:, k] = P
        if k < n_l:
            c, s = np.cos(q[:, k - 1])[:, None], np.sin(q[:, k - 1])[:, None]
            x = R[:, :, 0].copy()
            if k % 2 == 1:  # yaw: R Rz(ψ)
                y = R[:, :, 1].copy()
                R[:, :, 0] = c * x + s * y
                R[:, :, 1] = -s * x + c * y
            else:  # pitch: R Ry(ψ)
                z = R[:, :, 2].copy()
                R[:, :, 0] = c * x - s * z
                R[:, :, 2] = s * x + c * z
    # wheels: pair 0 at the head point on link 1's axle, pair j at joint 2j on link 2j's
    idx = 2 * np.arange(1, robot.n_wheels + 1)
    centres = np.concatenate([points[:, :1], points[:, idx]], axis=1)  # (S, n+1, 3)
    axles = np.concatenate([rots[:, :1, :, 1], rots[:, idx - 1][..., 1]], axis=1)
    lw = robot.wheel_offset
    d = -_UP + axles[..., 2:3] * axles  # down, in each wheel's plane
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(norm > 1e-9, d / np.maximum(norm, 1e-9), 0.0)
    rw = robot.wheel_radius * d
    wheels = np.stack([centres + lw * axles + rw, centres - lw * axles + rw], axis=2)
    # links: the underside's support point toward gravity, at the front, middle and rear
    mids = 0.5 * (points[:, :-1] + points[:, 1:])
    down_local = -rots[:, :, 2, :]  # -(R^T e_z): gravity in each link's frame
    half = np.array([g.link_width / 2, g.link_height / 2])
    yz = half * np.clip(down_local[..., 1:] / 0.05, -1.0, 1.0)
    off = rots[..., 1] * yz[..., :1] + rots[..., 2] * yz[..., 1:]
    hx = g.link_fill * l / 2
    ax = hx * rots[..., 0]
    links = np.stack([mids + off + ax, mids + off, mids + off - ax], axis=2)
    return np.concatenate([wheels.reshape(S, -1, 3), links.reshape(S, -1, 3)], axis=1)
