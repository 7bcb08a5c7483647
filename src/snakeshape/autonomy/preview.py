"""Kinematic preview of local body shape control (paper Sect. 4.2).

The paper's operator simulated each setting on a PC before sending it to the
robot: joint angles integrated by the Euler method from the computed inputs. Here
the preview runs the very :class:`~snakeshape.control.controller.SnakeController` a robot
would run, against ideal servos (measured = commanded), and reports what an
operator checks: errors, d_c(t), V2(t), joint margin, joint speeds, and flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import require_positive
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams, check_joint_vector, forward_kinematics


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

    @property
    def joint_ratio(self) -> np.ndarray:
        return np.max(np.abs(self.psi) / self.robot.joint_limits, axis=1)

    def metrics(self) -> dict[str, Any]:
        T = self.settings.T
        k_T = int(np.argmin(np.abs(self.t - T)))
        return {
            "max_position_error_m": float(np.max(np.linalg.norm(self.error[:, :3], axis=1))),
            "max_orientation_error_rad": float(np.max(np.linalg.norm(self.error[:, 3:], axis=1))),
            "d_c_initial_m": float(self.d_c[0]),
            "d_c_at_T_m": float(self.d_c[k_T]),
            "d_c_final_m": float(self.d_c[-1]),
            "v2_min": float(np.min(self.V2)),
            "v2_max": float(np.max(self.V2)),
            "max_joint_ratio": float(np.max(self.joint_ratio)),
            "min_joint_margin_rad": float(np.min(self.robot.joint_limits - np.abs(self.psi))),
            "max_joint_speed_rad_s": float(np.max(np.abs(self.u))),
            "middle_height_initial_m": float(self.middle_height[0]),
            "middle_height_final_m": float(self.middle_height[-1]),
            "min_sigma": float(np.min(self.sigma_min)),
            "singular_start": bool(self.sigma_min[0] < self.settings.sigma_eps),
            "flags": dict(self.flags),
            "ok": not any(self.flags.values()),
        }


def preview(
    robot: RobotParams,
    psi0: ArrayLike,
    part: DeformingPart,
    settings: LocalSettings,
    duration: float | None = None,
    dt: float = 0.05,
    joint_margin: float = 0.05,
    v2_limit: float = 1e8,
) -> PreviewResult:
    """Simulate local control from ``psi0`` with ideal servos (Euler, period ``dt``).

    Flags: ``excessive_input`` (a joint speed had to be scaled to the servo limit),
    ``joint_limit`` (a joint came within ``joint_margin`` of its limit),
    ``singularity`` (V2 above ``v2_limit`` or σ_min under the damping threshold
    after the first second; a straight start is always singular and is damped),
    ``target_below_base`` (p_st under Σ_base's xy-plane).
    """
    q0 = check_joint_vector(robot, psi0, "psi0")
    require_positive("dt", dt)
    dur = settings.T if duration is None else require_positive("duration", duration)
    steps = max(1, int(round(dur / dt)))
    sets = LocalSettings(**{**settings.__dict__, "switch_back_after": None})
    ctl = SnakeController.from_joint_angles(robot, q0, dt)
    ctl.start_local(part, sets, force=True)
    psi = np.empty((steps + 1, robot.n_joints))
    psi[0] = ctl.psi_cmd
    err = np.empty((steps, 6))
    d_c = np.empty(steps)
    V = np.empty(steps)
    V2 = np.empty(steps)
    smin = np.empty(steps)
    u = np.empty((steps, part.n_c))
    scale = np.empty(steps)
    for k in range(steps):
        cmd = ctl.step(ctl.psi_cmd)
        assert cmd.mode == Mode.LOCAL and cmd.local is not None
        info = cmd.local
        psi[k + 1] = cmd.joint_targets
        err[k] = info.error
        d_c[k] = info.d_c
        V[k] = info.V
        V2[k] = info.V2
        smin[k] = info.sigma_min
        u[k] = info.u
        scale[k] = info.speed_scale
    t = dt * np.arange(steps)
    mid = part.middle_joint
    heights = np.array([_middle_height(robot, part, psi[k], mid) for k in range(steps + 1)])
    settle = min(steps - 1, int(round(1.0 / dt)))
    flags = {
        "excessive_input": bool(np.any(scale < 1.0)),
        "joint_limit": bool(np.any(robot.joint_limits - np.abs(psi) < joint_margin)),
        # a straight start is singular (rank 4) and handled by damping: judge after 1 s
        "singularity": bool(
            np.any(V2[settle:] > v2_limit) or np.any(smin[settle:] < sets.sigma_eps)
        ),
        "target_below_base": settings.target_point[2] < 0.0,
    }
    return PreviewResult(
        robot, part, settings, t, psi, err, d_c, V, V2, smin, u, scale, heights, flags
    )


def _middle_height(robot: RobotParams, part: DeformingPart, psi: np.ndarray, mid: int) -> float:
    """Height of the middle joint above the front-end wheel's axle, in Σ_base (z up)."""
    pose = forward_kinematics(robot, psi)
    base_R = pose.link_rotations[part.first_joint - 1]
    z = base_R[:, 2]
    return float((pose.points[mid] - pose.points[part.first_joint]) @ z)
