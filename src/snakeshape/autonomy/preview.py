"""Kinematic preview of local body shape control (paper Sect. 4.2).

The paper's operator simulated each setting on a PC before sending it to the
robot: joint angles integrated by the Euler method from the computed inputs. Here
the preview runs the very :class:`~snakeshape.control.controller.SnakeController` a robot
would run, against ideal servos (measured = commanded), and reports what an
operator checks: errors, d_c(t), V2(t), joint margin, joint speeds, and flags.

Beyond the paper: given the contacts at the start (:class:`SupportCheck`), the
preview also checks static stability along the way (flag ``com_outside_support``):
the body placed by the head IMU's orientation (the leading part is held in local
mode), the contacts those of the start minus the ones the arch lifts (the wheels
strictly inside the deforming part and the undersides of its links) plus the
part's two end wheels where they can reach the ground (``SupportCheck.end_reach``:
the arch stands on them, pressing them down), and the
centre of mass's margin to their support polygon
(:func:`~snakeshape.autonomy.stability.static_stability`) sampled every
``SupportCheck.every`` seconds.

The whole body (beyond the paper, its Fig. 12(b)): given the height map the robot
has and where its head is (:class:`TerrainCheck`), the preview places each
previewed shape in the world (the leading part is held, so the head stays) and
flags ``body_into_terrain`` when a wheel or a link underside outside the
deforming parts would sink into the map's ground, or into an obstacle the robot
knows of (a located stuck point), deeper than it starts by more than
``TerrainCheck.tolerance``. Several deforming parts preview together
(``more``; docs/method.md §4c).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control.controller import SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import require_positive
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams, check_joint_vector
from snakeshape.mapping.heightmap import HeightMap

Point = tuple[float, float, float]


@dataclass(frozen=True)
class SupportCheck:
    """What the static-stability flag needs: the start's contacts and the head's attitude.

    Attributes:
        wheel_contact: bool (n+1, 2) (pair 0 = the head's dummy pair), at the start.
        link_contact: bool (2n,) link undersides in contact at the start.
        head_quat: head IMU orientation (w, x, y, z); None: level.
        end_reach: bool (n+1, 2): wheels close enough above the terrain to be pressed
            onto it (the part's end wheels count as contacts where True); None: none.
        min_margin: the flag is raised when the margin falls below this [m].
        every: sampling interval of the check [s].
    """

    wheel_contact: Any
    link_contact: Any
    head_quat: Any = None
    end_reach: Any = None
    min_margin: float = 0.0
    every: float = 0.5


def _samples(n: int, every: float, dt: float) -> list[int]:
    """Period indices every ``every`` s of an ``n``-shape sequence, the last included."""
    stride = max(1, int(round(every / dt)))
    ks = list(range(0, n, stride))
    if ks[-1] != n - 1:
        ks.append(n - 1)
    return ks


def support_margins(
    robot: RobotParams,
    part: DeformingPart | Sequence[DeformingPart],
    psi: np.ndarray,
    check: SupportCheck,
    dt: float,
) -> np.ndarray:
    """Static stability margin [m] at every ``check.every`` s of a previewed shape sequence
    (``part``: one deforming part or several)."""
    from snakeshape.autonomy import support_kernel as _support
    from snakeshape.autonomy.stability import BodyGeometry, quat_to_rotation, static_stability

    wc = np.array(check.wheel_contact, dtype=bool)
    lc = np.array(check.link_contact, dtype=bool)
    parts = (part,) if isinstance(part, DeformingPart) else tuple(part)
    reach = None if check.end_reach is None else np.asarray(check.end_reach, dtype=bool)
    for p in parts:
        a, b = p.front_wheel, p.rear_wheel
        wc[a + 1 : b] = False  # the arch lifts the wheels inside the part
        lc[2 * a : 2 * b] = False  # and the undersides of links 2a+1 .. 2b
        if reach is not None:  # it stands on its end wheels where they reach ground
            wc[a] |= reach[a]
            wc[b] |= reach[b]
    ks = _samples(len(psi), check.every, dt)
    if _support.AVAILABLE:  # compiled: the same margins (tested), a fraction of the time
        R0 = np.eye(3) if check.head_quat is None else quat_to_rotation(check.head_quat)
        return _support.support_margins(psi[ks], R0, robot.link_length, robot.wheel_offset,
                                        robot.wheel_radius, wc, lc, BodyGeometry())  # fmt: skip
    out = np.empty(len(ks))
    for i, k in enumerate(ks):
        st = static_stability(robot, psi[k], wc, lc, check.head_quat)
        out[i] = st.margin if math.isfinite(st.margin) else -math.inf
    return out


@dataclass(frozen=True)
class TerrainCheck:
    """What the whole-body flag needs: the robot's map, the head's pose, known obstacles.

    Attributes:
        ground: the height map the robot has (NaN where unknown: not checked there).
        head_position: the head point's estimated world position [m].
        head_rotation: the head link's estimated world rotation (3, 3).
        obstacles: ``(x, y, top, yaw)`` of obstacles the robot knows of but its map
            may not hold (a located stuck point: the stuck link's underside rests on
            it) [m, rad]; each counts as ``top`` over a rectangle centred on (x, y),
            ``obstacle_half_length`` along the body's heading ``yaw`` there and
            ``obstacle_half_width`` across it (the belly felt it; how wide it is is
            not known, and a wheel beside the link would meet it as well).
        obstacle_half_length, obstacle_half_width: that rectangle's half sizes [m].
        tolerance: the flag is raised when a point sinks deeper than this into the
            map's ground [m] (the map's noise and cell size stay under it).
        obstacle_tolerance: the same for a known obstacle [m]: its top comes from the
            same body estimate as the points checked, so only the joint readings'
            noise separates them; a trailing wheel pushed onto it is the paper's
            Fig. 12(b).
        every: sampling interval of the check [s].
    """

    ground: HeightMap | None
    head_position: Any
    head_rotation: Any
    obstacles: tuple[tuple[float, float, float, float], ...] = ()
    obstacle_half_length: float = 0.045
    obstacle_half_width: float = 0.10
    tolerance: float = 0.03
    obstacle_tolerance: float = 0.005
    every: float = 0.5


def checked_points(
    robot: RobotParams, parts: Sequence[DeformingPart]
) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the wheels (n+1, head pair first) and links (2n) the whole-body check
    covers: all but the wheels strictly inside a deforming part and its links
    2a+1..2b (the arch lifts those; its end wheels are checked)."""
    wheels = np.ones(robot.n_wheels + 1, dtype=bool)
    links = np.ones(2 * robot.n_wheels, dtype=bool)
    for p in parts:
        wheels[p.front_wheel + 1 : p.rear_wheel] = False
        links[2 * p.front_wheel : 2 * p.rear_wheel] = False
    return wheels, links


def terrain_intrusion(
    robot: RobotParams,
    parts: Sequence[DeformingPart],
    psi: np.ndarray,
    check: TerrainCheck,
    dt: float,
) -> tuple[float, str]:
    """The deepest a checked wheel or link underside sinks into the ground or a known
    obstacle, beyond its depth at the start [m], and where ("wheel 8", "link 12").

    Every ``check.every`` s the shape is placed at the head's pose (held in local mode).
    A point's depth is ``ground - z`` where the map knows the ground and ``top - z``
    near a known obstacle; at the start a point already below counts from there. An
    obstacle's depth is reported plus ``tolerance - obstacle_tolerance``, so that the
    one number compares with ``tolerance``.
    """
    from snakeshape.autonomy.stability import ground_points_batch

    wmask, lmask = checked_points(robot, parts)
    obs = np.asarray(check.obstacles, dtype=float).reshape(-1, 4)
    names = [f"wheel {j}" for j in range(robot.n_wheels + 1) for _ in range(2)]
    names += [f"link {i + 1}" for i in range(2 * robot.n_wheels) for _ in range(3)]
    keep = np.concatenate([np.repeat(wmask, 2), np.repeat(lmask, 3)])
    ks = _samples(len(psi), check.every, dt)
    pts = ground_points_batch(robot, psi[ks], check.head_position, check.head_rotation)
    S, m = pts.shape[:2]
    flat = pts.reshape(-1, 3)
    h = np.full(flat.shape[0], np.nan)
    if check.ground is not None:
        h = np.asarray(check.ground.heights(flat[:, 0], flat[:, 1]), dtype=float)
    top = np.full(flat.shape[0], -np.inf)
    if len(obs):
        dx = flat[:, None, 0] - obs[None, :, 0]
        dy = flat[:, None, 1] - obs[None, :, 1]
        c, s_ = np.cos(obs[:, 3]), np.sin(obs[:, 3])
        along, across = dx * c + dy * s_, -dx * s_ + dy * c
        near = (np.abs(along) <= check.obstacle_half_length) & (
            np.abs(across) <= check.obstacle_half_width
        )
        top = np.max(np.where(near, obs[None, :, 2], -np.inf), axis=1)
    with np.errstate(invalid="ignore"):
        dm = (h - flat[:, 2]).reshape(S, m)
    do = (top - flat[:, 2]).reshape(S, m)
    dm = np.where(np.isfinite(dm) & keep, dm, -np.inf)
    do = np.where(np.isfinite(do) & keep, do, -np.inf)
    # the intrusion is reported against the map's tolerance: an obstacle's depth counts
    # with the difference of the two tolerances added
    shift = check.tolerance - check.obstacle_tolerance
    m0, o0 = np.maximum(dm[0], 0.0), np.maximum(do[0], 0.0)
    extra = np.maximum(dm[1:] - m0, do[1:] - o0 + shift)
    if extra.size == 0 or not np.any(np.isfinite(extra)):
        return 0.0, ""
    i = int(np.argmax(extra))
    return float(extra.flat[i]), names[i % m]


@dataclass(frozen=True)
class PreviewSummary:
    """The summary of a preview; ``flags`` names the raised flags, ``checked`` all."""

    max_position_error_m: float
    max_orientation_error_rad: float
    d_c_initial_m: float
    d_c_at_T_m: float
    d_c_final_m: float
    v2_min: float
    v2_max: float
    max_joint_ratio: float
    min_joint_margin_rad: float
    max_joint_speed_rad_s: float
    middle_height_initial_m: float
    middle_height_final_m: float
    min_sigma: float
    singular_start: bool
    flags: tuple[str, ...]
    checked: tuple[str, ...]
    terrain_intrusion_m: float | None = None
    terrain_intrusion_at: str = ""

    @property
    def ok(self) -> bool:
        return not self.flags

    def to_json(self) -> dict[str, Any]:
        """The documented JSON form: the numbers, ``flags`` as {name: bool}, ``ok``."""
        d: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("flags", "checked")
        }
        d["flags"] = {k: k in self.flags for k in self.checked}
        d["ok"] = self.ok
        return d


@dataclass
class PreviewResult:
    """Time series and summary of a kinematic preview (arrays indexed by period)."""

    robot: RobotParams
    part: DeformingPart
    settings: LocalSettings
    t: np.ndarray
    psi: np.ndarray  # (N+1, 2n-1), includes the start
    error: np.ndarray  # (N, 6)
    d_c: np.ndarray
    V: np.ndarray
    V2: np.ndarray
    sigma_min: np.ndarray
    u: np.ndarray  # (N, n_c)
    speed_scale: np.ndarray
    middle_height: np.ndarray
    flags: dict[str, bool] = field(default_factory=dict)
    #: every deforming part, head to tail (``part`` is the first), and their targets
    parts: tuple[DeformingPart, ...] = ()
    targets: tuple[Point, ...] = ()
    #: the whole-body check's deepest intrusion [m] and where (None: not checked)
    intrusion: tuple[float, str] | None = None

    @property
    def joint_ratio(self) -> np.ndarray:
        return np.max(np.abs(self.psi) / self.robot.joint_limits, axis=1)

    def summary(self) -> PreviewSummary:
        """What an operator checks, as a frozen record (JSON: :meth:`PreviewSummary.to_json`)."""
        T = self.settings.T
        k_T = int(np.argmin(np.abs(self.t - T)))
        return PreviewSummary(
            max_position_error_m=float(np.max(np.linalg.norm(self.error[:, :3], axis=1))),
            max_orientation_error_rad=float(np.max(np.linalg.norm(self.error[:, 3:], axis=1))),
            d_c_initial_m=float(self.d_c[0]),
            d_c_at_T_m=float(self.d_c[k_T]),
            d_c_final_m=float(self.d_c[-1]),
            v2_min=float(np.min(self.V2)),
            v2_max=float(np.max(self.V2)),
            max_joint_ratio=float(np.max(self.joint_ratio)),
            min_joint_margin_rad=float(np.min(self.robot.joint_limits - np.abs(self.psi))),
            max_joint_speed_rad_s=float(np.max(np.abs(self.u))),
            middle_height_initial_m=float(self.middle_height[0]),
            middle_height_final_m=float(self.middle_height[-1]),
            min_sigma=float(np.min(self.sigma_min)),
            singular_start=bool(self.sigma_min[0] < self.settings.sigma_eps),
            flags=tuple(sorted(k for k, v in self.flags.items() if v)),
            checked=tuple(sorted(self.flags)),
            terrain_intrusion_m=None if self.intrusion is None else self.intrusion[0],
            terrain_intrusion_at="" if self.intrusion is None else self.intrusion[1],
        )

    def metrics(self) -> dict[str, Any]:
        """:meth:`summary` as JSON (the preview command's ``metrics.json``)."""
        return self.summary().to_json()


def preview(
    robot: RobotParams,
    psi0: ArrayLike,
    part: DeformingPart,
    settings: LocalSettings,
    duration: float | None = None,
    dt: float = 0.05,
    joint_margin: float = 0.05,
    v2_limit: float = 1e8,
    support: SupportCheck | None = None,
    more: Sequence[tuple[DeformingPart, Point]] = (),
    terrain: TerrainCheck | None = None,
    singular_error: tuple[float, float] = (0.01, 0.05),
) -> PreviewResult:
    """Simulate local control from ``psi0`` with ideal servos (Euler, period ``dt``).

    Flags: ``excessive_input`` (a joint speed had to be scaled to the servo limit),
    ``joint_limit`` (a joint came within ``joint_margin`` of its limit),
    ``singularity`` (after the first second, V2 above ``v2_limit`` or σ_min under
    the damping threshold while the pose error exceeds ``singular_error`` [m, rad]:
    near a singularity and the damping costs the tracking; a straight start is
    always singular and is damped, and a 7-joint part's planar arch keeps σ_min
    near 1e-4, its three yaw joints nearly dependent, with the in-plane task
    tracked to a few millimetres),
    ``target_below_base`` (p_st under Σ_base's xy-plane), ``target_unreachable``
    (:func:`target_unreachable`), with ``support`` ``com_outside_support`` (the
    margin fell below ``support.min_margin``; module doc), and with ``terrain``
    ``body_into_terrain`` (:func:`terrain_intrusion` above its tolerance).

    Args:
        more: further deforming parts behind ``part``, each with its target point
            in its own Σ_base (``part`` uses ``settings.target_point``): previewed
            together, as :meth:`SnakeController.start_local_parts` runs them.
    """
    q0 = check_joint_vector(robot, psi0, "psi0")
    require_positive("dt", dt)
    dur = settings.T if duration is None else require_positive("duration", duration)
    steps = max(1, int(round(dur / dt)))
    sets = replace(settings, switch_back_after=None)
    parts = (part, *(p for p, _ in more))
    targets: tuple[Point, ...] = (
        settings.target_point,
        *((float(t[0]), float(t[1]), float(t[2])) for _, t in more),
    )
    ctl = SnakeController.from_joint_angles(robot, q0, dt)
    if more:
        ctl.start_local_parts(parts, targets, sets, force=True)
    else:
        ctl.start_local(part, sets, force=True)
    ro = ctl.rollout_local(steps)  # the controller's own periods, ideal servos
    psi, err, d_c, V, V2, smin, u, scale = (
        ro.psi,
        ro.error,
        ro.d_c,
        ro.V,
        ro.V2,
        ro.sigma_min,
        ro.u,
        ro.speed_scale,
    )
    t = dt * np.arange(steps)
    heights = ro.middle_height
    settle = min(steps - 1, int(round(1.0 / dt)))
    flags = {
        "excessive_input": bool(np.any(scale < 1.0)),
        "joint_limit": bool(np.any(robot.joint_limits - np.abs(psi) < joint_margin)),
        # a straight start is singular (rank 4) and handled by damping: judge after 1 s
        "singularity": bool(
            np.any(
                ((V2[settle:] > v2_limit) | (smin[settle:] < sets.sigma_eps))
                & _off_track(err[settle:], singular_error)
            )
        ),
        "target_below_base": any(tp[2] < 0.0 for tp in targets),
        "target_unreachable": any(
            target_unreachable(robot, p, tp, d_c) for p, tp in zip(parts, targets, strict=True)
        ),
    }
    if support is not None:
        margins = support_margins(robot, parts, psi, support, dt)
        flags["com_outside_support"] = bool(np.min(margins) < support.min_margin)
    intrusion = None
    if terrain is not None:
        intrusion = terrain_intrusion(robot, parts, psi, terrain, dt)
        flags["body_into_terrain"] = intrusion[0] > terrain.tolerance
    return PreviewResult(
        robot, part, settings, t, psi, err, d_c, V, V2, smin, u, scale, heights, flags,
        parts, targets, intrusion,
    )  # fmt: skip


def _off_track(err: np.ndarray, tol: tuple[float, float]) -> np.ndarray:
    """Per period: some part's position or orientation error above ``tol``."""
    e = err.reshape(err.shape[0], -1, 6)
    pos = np.linalg.norm(e[:, :, :3], axis=2).max(axis=1)
    rot = np.linalg.norm(e[:, :, 3:], axis=2).max(axis=1)
    return (pos > tol[0]) | (rot > tol[1])


def target_unreachable(
    robot: RobotParams, part: DeformingPart, target: ArrayLike, d_c: np.ndarray
) -> bool:
    """True when the part cannot approach p_st: it lies more than one link beyond the
    middle joint's reach from Σ_base (``(middle - first joint) · l``), or the preview
    closed less than a tenth of a distance d_c that started above two links.

    p_st only attracts the middle joint through the null space (V3), so a point
    somewhat out of reach still shapes a useful arch; one metres away does not.
    """
    l = robot.link_length
    reach = (part.middle_joint - part.first_joint) * l
    far = float(np.linalg.norm(np.asarray(target, dtype=float))) > reach + l
    stalled = bool(d_c.size) and d_c[0] > 2 * l and d_c[-1] > 0.9 * d_c[0]
    return bool(far or stalled)
