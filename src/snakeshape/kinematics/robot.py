"""Robot parameters and whole-body forward kinematics (paper Sect. 2, Fig. 1).

The robot has ``2n`` links of length ``l`` and ``2n-1`` joints; counted from the
head, odd joints are yaw and even joints pitch. Active wheel pair ``j`` (j = 1..n-1)
is coaxial with pitch joint ``2j``; wheel pair ``n`` sits at the tail; a passive,
low-friction dummy pair sits at the head.

Frames (docs/method.md §1): link ``k`` runs from joint ``k-1`` to joint ``k`` (joint 0 is
the head point); its frame has x toward the head, y left, z up when the body lies
straight. ``R_{k+1} = R_k Rz(ψ_k)`` (odd k) or ``R_k Ry(ψ_k)`` (even k), and
``P_k = P_{k-1} - l R_k e_x``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_positive


@dataclass(frozen=True)
class RobotParams:
    """Structural parameters of an articulated wheeled snake robot.

    Attributes:
        n_wheels: number of active wheel axles ``n`` (≥ 2); the robot has
            ``2n`` links and ``2n-1`` joints.
        link_length: link length ``l`` [m].
        yaw_limit: yaw joint limit [rad], symmetric (|ψ_odd| ≤ yaw_limit).
        pitch_limit: pitch joint limit [rad], symmetric.
        wheel_radius: wheel radius ``r_w`` [m].
        wheel_offset: lateral distance ``l_w`` of each wheel from the centre line [m].
        joint_speed_limit: servo speed limit [rad/s] applied to joint commands.
        wheel_speed_limit: wheel motor speed limit [rad/s at the wheel]: the controller
            slows a period's motion so that no wheel command exceeds it, and
            ``validate_command`` refuses one that does (a velocity-mode servo refuses a
            goal above its Velocity Limit).
        belly_sensors: whether each link's underside carries a force sensor (a part of
            the build: without them ``Reading.belly_forces`` is None). The
            ``t2-snake-3.1`` preset has none, as the paper's robot.
        name: a label for reports.
    """

    n_wheels: int = 9
    link_length: float = 0.0905
    yaw_limit: float = 13.0 * math.pi / 36.0
    pitch_limit: float = 11.0 * math.pi / 18.0
    wheel_radius: float = 0.050
    wheel_offset: float = 0.054
    joint_speed_limit: float = 4.0
    wheel_speed_limit: float = 10.0
    belly_sensors: bool = True
    name: str = "custom"

    def __post_init__(self) -> None:
        if isinstance(self.n_wheels, bool) or not isinstance(self.n_wheels, int | np.integer):
            raise SnakeshapeError(f"n_wheels must be an integer ≥ 2, got {self.n_wheels!r}")
        if self.n_wheels < 2:
            raise SnakeshapeError(f"n_wheels must be ≥ 2, got {self.n_wheels}")
        if not isinstance(self.belly_sensors, bool | np.bool_):
            raise SnakeshapeError(
                f"belly_sensors must be true or false, got {self.belly_sensors!r}"
            )
        object.__setattr__(self, "belly_sensors", bool(self.belly_sensors))
        positive = ("link_length", "wheel_radius", "wheel_offset", "joint_speed_limit",
                    "wheel_speed_limit")  # fmt: skip
        for f in positive:
            object.__setattr__(self, f, require_positive(f, getattr(self, f)))
        for f in ("yaw_limit", "pitch_limit"):
            v = require_positive(f, getattr(self, f))
            if v > math.pi:
                raise SnakeshapeError(f"{f} must be in (0, π], got {v}")
            object.__setattr__(self, f, v)

    # ----------------------------------------------------------------- sizes
    @property
    def n_joints(self) -> int:
        """``2n - 1``."""
        return 2 * self.n_wheels - 1

    @property
    def n_links(self) -> int:
        """``2n``."""
        return 2 * self.n_wheels

    @property
    def body_length(self) -> float:
        """``2 n l`` [m], head point to tail point when straight."""
        return self.n_links * self.link_length

    @functools.cached_property
    def joint_limits(self) -> np.ndarray:
        """Per-joint limit, head to tail (index 0 is joint 1, a yaw joint); read-only."""
        lim = np.full(self.n_joints, self.pitch_limit)
        lim[0::2] = self.yaw_limit
        lim.setflags(write=False)
        return lim

    @property
    def max_yaw_curvature(self) -> float:
        """Largest constant κ_y whose Eq. 3 angle stays in the limit: ``yaw_limit / 2l``."""
        return self.yaw_limit / (2.0 * self.link_length)

    @property
    def max_pitch_curvature(self) -> float:
        """Largest constant κ_p whose Eq. 3 angle stays in the limit: ``pitch_limit / 2l``."""
        return self.pitch_limit / (2.0 * self.link_length)

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a robot table (read back by ``snakeshape.config.specs.read_robot``)."""
        return dataclasses.asdict(self)


PRESETS: dict[str, RobotParams] = {
    # Paper Sect. 4: T² Snake-3.1, all wheels active; no force sensors under the links
    # (the paper's robot has none: a scenario that needs them says belly_sensors = true)
    "t2-snake-3.1": RobotParams(belly_sensors=False, name="t2-snake-3.1"),
}


def preset_robot(name: str) -> RobotParams:
    """A named robot preset (``t2-snake-3.1``)."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise SnakeshapeError(
            f"unknown robot preset {name!r}; known presets: {sorted(PRESETS)}"
        ) from None


class BodyPose(NamedTuple):
    """Whole-body pose from :func:`forward_kinematics` (world frame).

    Attributes:
        points: ``(2n+1, 3)``: head point, joints 1..2n-1, tail point.
        link_rotations: ``(2n, 3, 3)``: rotation of links 1..2n.
        wheel_centres: ``(n, 3)``: axle centres of active wheels 1..n.
        wheel_axles: ``(n, 3)``: unit axle direction (link y, pointing left).
    """

    points: np.ndarray
    link_rotations: np.ndarray
    wheel_centres: np.ndarray
    wheel_axles: np.ndarray


def check_joint_vector(robot: RobotParams, psi: ArrayLike, name: str = "psi") -> np.ndarray:
    """Return ``psi`` as a float array of length ``2n-1`` or raise."""
    arr = np.asarray(psi, dtype=float)
    if arr.shape != (robot.n_joints,):
        raise SnakeshapeError(
            f"{name} must have shape ({robot.n_joints},) for n_wheels={robot.n_wheels}, "
            f"got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise SnakeshapeError(f"{name} must be finite, got {arr}")
    return arr


def forward_kinematics(
    robot: RobotParams,
    psi: ArrayLike,
    head_position: ArrayLike = (0.0, 0.0, 0.0),
    head_rotation: ArrayLike | None = None,
) -> BodyPose:
    """Pose of every link, joint and wheel axle (docs/method.md §1 frames).

    Args:
        robot: robot parameters.
        psi: joint angles, head to tail, shape ``(2n-1,)``.
        head_position: world position of the head point (joint 0).
        head_rotation: world rotation of link 1 (identity: x forward, z up).
    """
    q = check_joint_vector(robot, psi)
    l = robot.link_length
    R = np.eye(3) if head_rotation is None else np.array(head_rotation, dtype=float)
    P = np.array(head_position, dtype=float)
    n_l = robot.n_links
    points = np.empty((n_l + 1, 3))
    rots = np.empty((n_l, 3, 3))
    points[0] = P
    for k in range(1, n_l + 1):
        rots[k - 1] = R
        P = P - l * R[:, 0]
        points[k] = P
        if k < n_l:
            c, s = math.cos(q[k - 1]), math.sin(q[k - 1])
            if k % 2 == 1:  # yaw: R Rz(ψ)
                x, y = R[:, 0].copy(), R[:, 1].copy()
                R = R.copy()
                R[:, 0] = c * x + s * y
                R[:, 1] = -s * x + c * y
            else:  # pitch: R Ry(ψ)
                x, z = R[:, 0].copy(), R[:, 2].copy()
                R = R.copy()
                R[:, 0] = c * x - s * z
                R[:, 2] = s * x + c * z
    wheel_idx = 2 * np.arange(1, robot.n_wheels + 1)
    centres = points[wheel_idx]
    axles = rots[wheel_idx - 1][:, :, 1]
    return BodyPose(points, rots, centres, axles)


def unit_up(up: ArrayLike) -> np.ndarray:
    """``up`` as a unit 3-vector (finite, non-zero) or raise."""
    u = np.asarray(up, dtype=float)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or float(u @ u) < 1e-12:
        raise SnakeshapeError(f"up must be a finite non-zero 3-vector, got {u}")
    return u / math.sqrt(float(u @ u))


def wheel_disc_centres(robot: RobotParams, pose: BodyPose) -> np.ndarray:
    """(2(n+1), 3) wheel centres: rows 2j, 2j+1 = left, right of pair j (0 = head dummy)."""
    lw = robot.wheel_offset
    centres = np.vstack([pose.points[0], pose.wheel_centres])
    axles = np.vstack([pose.link_rotations[0][:, 1], pose.wheel_axles])
    out = np.empty((2 * len(centres), 3))
    out[0::2] = centres + lw * axles
    out[1::2] = centres - lw * axles
    return out


def wheel_ground_points(
    robot: RobotParams, pose: BodyPose, up: ArrayLike = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """(n+1, 2, 3) lowest point of each wheel disc (pair 0 = head dummy; left, right)."""
    u = unit_up(up)
    centres = wheel_disc_centres(robot, pose).reshape(-1, 2, 3)
    axles = np.vstack([pose.link_rotations[0][:, 1], pose.wheel_axles])
    d = -u[None, :] + (axles @ u)[:, None] * axles  # down, in each wheel's plane
    norm = np.linalg.norm(d, axis=1)
    d = np.where(norm[:, None] > 1e-9, d / np.maximum(norm, 1e-9)[:, None], 0.0)
    return centres + robot.wheel_radius * d[:, None, :]
