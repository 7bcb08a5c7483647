"""The mode-owning controller: shape shift → local body shape control → Eq. 17 → shape shift.

:class:`SnakeController` is what runs on a robot: each control period it takes the
measured joint angles and the operator's head command and returns the full command
(joint targets, wheel motor speeds, mode). It keeps no global state; everything
lives in the instance and is reported in the :class:`Command`.

Local mode (docs/method.md §4, §4b): the leading part is frozen; the deforming part
integrates ``ψ_cmd += Δt·u(ψ_measured)`` (integral action against sag) inside a
safety band around the measurement; the trailing part follows the stored curve
shifted by ``σ_t = l·min(2t/T, 2)``; wheels follow the general wheel rule.
Switching back rebuilds the curve from the commanded shape by Eq. 17, so neither
switch makes the joint targets jump. In every mode the joint commands move by at
most ``joint_speed_limit · dt`` per period (counted in ``rate_limited_count``).
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control.local_control import LocalController, LocalSettings, LocalStep
from snakeshape.control.shape_shift import ShapeShift, joint_arclengths
from snakeshape.control.wheels import local_wheel_speeds
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.reconstruct import reconstruct_track
from snakeshape.kinematics.robot import RobotParams, check_joint_vector
from snakeshape.kinematics.track import CurvatureTrack


class Mode(StrEnum):
    SHAPE_SHIFT = "shape_shift"
    LOCAL = "local"


class Command(NamedTuple):
    """What the controller sends to the robot for one period.

    Attributes:
        joint_targets: (2n-1,) joint angles [rad], always finite and within limits.
        wheel_speeds: (n, 2) motor speeds [rad/s], columns left/right.
        mode: the mode that produced this command.
        local: diagnostics of the local control law (None in shape shift).
        t_local: time since the switch to local control [s] (0 in shape shift).
    """

    joint_targets: np.ndarray
    wheel_speeds: np.ndarray
    mode: Mode
    local: LocalStep | None
    t_local: float


class SnakeController:
    """Shape shift control with switches to and from local body shape control.

    Args:
        robot: robot parameters.
        dt: control period [s] (the paper uses 0.05).
        track: initial curve (default: straight).
        s_head: the head's arc length on ``track`` (default: its end).
    """

    def __init__(
        self,
        robot: RobotParams,
        dt: float = 0.05,
        track: CurvatureTrack | None = None,
        s_head: float | None = None,
    ):
        self.robot = robot
        self.shape_shift = ShapeShift(robot, track, s_head, dt)
        self.dt = self.shape_shift.dt
        self.mode = Mode.SHAPE_SHIFT
        self.psi_cmd = self.shape_shift.current().joint_targets.copy()
        self.part: DeformingPart | None = None
        self.local: LocalController | None = None
        self.k_local = 0  # control periods since the switch to local control
        self._frozen_track: CurvatureTrack | None = None
        self.rate_limited_count = 0  # periods in which a joint command was rate limited
        self._s_frozen = 0.0
        self._trail = slice(0, 0)
        self._trail_edges = np.zeros(0)
        self._trail_yaw = np.zeros(0, dtype=bool)

    @classmethod
    def from_joint_angles(
        cls, robot: RobotParams, psi: ArrayLike, dt: float = 0.05
    ) -> SnakeController:
        """Start from a measured shape: the curve is rebuilt from it by Eq. 17."""
        q = np.clip(check_joint_vector(robot, psi), -robot.joint_limits, robot.joint_limits)
        return cls(robot, dt, reconstruct_track(robot, q, 0.0), 0.0)

    @property
    def t_local(self) -> float:
        """Time since the switch to local control [s], ``k_local · dt`` (never a running sum)."""
        return self.k_local * self.dt

    @property
    def s_head(self) -> float:
        return self.shape_shift.s_head

    # --------------------------------------------------------------- switches
    def start_local(
        self, part: DeformingPart, settings: LocalSettings, force: bool = False
    ) -> None:
        """Switch to local body shape control of ``part``.

        A shape target point below Σ_base's xy-plane drives the middle joint into
        the floor (docs/method.md §4b); it is refused unless ``force``.
        """
        if part.robot != self.robot:
            raise SnakeshapeError("the deforming part was made for another robot")
        if settings.target_point[2] < 0.0 and not force:
            raise SnakeshapeError(
                f"target_point z must be ≥ 0 in Σ_base (above the deforming part), "
                f"got {settings.target_point[2]}; preview it and pass force=True to insist"
            )
        self.part = part
        self.local = LocalController(part, settings, self.psi_cmd[part.joint_slice])
        self.k_local = 0
        self._frozen_track = self.shape_shift.track.copy()
        self._s_frozen = self.shape_shift.s_head
        # trailing joints' window edges on the frozen curve: [s_i - l, s_i + l] (shifted
        # by σ_t each period); [lo..., hi...] so that one interpolation pass gives both
        self._trail = part.trailing_joints()
        l = self.robot.link_length
        s_tr = joint_arclengths(self.robot, self._s_frozen)[self._trail]
        self._trail_edges = np.concatenate([s_tr - l, s_tr + l])
        self._trail_yaw = np.arange(self._trail.start, self._trail.stop) % 2 == 0
        self.mode = Mode.LOCAL

    def resume_shape_shift(self) -> None:
        """Rebuild the curve from the commanded shape (Eq. 17) and resume shape shift."""
        self.rebuild_curve(self.psi_cmd)
        self.mode = Mode.SHAPE_SHIFT
        self.local = None
        self.part = None

    def rebuild_curve(self, psi: ArrayLike) -> None:
        """Shape shift's curve rebuilt (Eq. 17) from joint angles ``psi`` at the present
        head position: with ``v_c = 0`` the next command is exactly ``psi`` (a motion
        outside the controller, e.g. self-righting, hands the body back this way)."""
        q = check_joint_vector(self.robot, psi, "psi")
        ss = self.shape_shift
        ss.reset(reconstruct_track(self.robot, q, ss.s_head), ss.s_head)

    # ------------------------------------------------------------------- step
    def step(
        self,
        measured_psi: ArrayLike,
        v_c: float = 0.0,
        kappa_y: float = 0.0,
        kappa_p: float = 0.0,
        roll: float = 0.0,
    ) -> Command:
        """One control period.

        Args:
            measured_psi: measured joint angles (2n-1,), head to tail.
            v_c, kappa_y, kappa_p, roll: the operator's head command (shape shift
                only; in local mode the leading part is held).
        """
        meas = check_joint_vector(self.robot, measured_psi, "measured_psi")
        if self.mode == Mode.LOCAL:
            assert self.local is not None
            sb = self.local.settings.switch_back_after
            if sb is not None and self.t_local >= sb - 1e-9:
                self.resume_shape_shift()
        if self.mode == Mode.SHAPE_SHIFT:
            out = self.shape_shift.step(v_c, kappa_y, kappa_p, roll)
            self.psi_cmd = self._limit_rate(out.joint_targets)
            return Command(self.psi_cmd.copy(), out.wheel_speeds, Mode.SHAPE_SHIFT, None, 0.0)
        return self._local_step(meas)

    def _local_step(self, meas: np.ndarray) -> Command:
        assert self.part is not None and self.local is not None
        part, robot, dt = self.part, self.robot, self.dt
        sl = part.joint_slice
        band = self.local.settings.safety_band
        lim = robot.joint_limits
        info = self.local.step(meas[sl], self.t_local)
        new = self.psi_cmd.copy()
        dc = new[sl] + dt * info.u
        np.minimum(dc, meas[sl] + band, out=dc)
        np.maximum(dc, meas[sl] - band, out=dc)
        new[sl] = dc
        # trailing part: the stored curve shifted toward the head by σ_t
        T = self.local.settings.T
        t1 = (self.k_local + 1) * dt
        l = robot.link_length
        sigma = l * min(2.0 * t1 / T, 2.0)
        assert self._frozen_track is not None
        tr, m = self._trail, self._trail_edges.size // 2
        fy, fp = self._frozen_track.cumulative(self._trail_edges + sigma)  # one pass
        new[tr] = np.where(self._trail_yaw, fy[:m] - fy[m:], fp[:m] - fp[m:])  # -∫κ, Eq. 3
        new = self._limit_rate(new)
        np.minimum(new, lim, out=new)
        np.maximum(new, -lim, out=new)
        psi_dot = (new - self.psi_cmd) / dt
        wheels = local_wheel_speeds(part, new, psi_dot, self.local.backend)
        self.psi_cmd = new
        self.k_local += 1
        if not (math.isfinite(float(np.add.reduce(new))) and math.isfinite(float(wheels.sum()))):
            raise SnakeshapeError("controller produced a non-finite command")
        return Command(new.copy(), wheels, Mode.LOCAL, info, t1)

    def _limit_rate(self, target: np.ndarray) -> np.ndarray:
        """Move from the last command toward ``target`` no faster than the servo limit."""
        r = self.robot.joint_speed_limit * self.dt
        step = target - self.psi_cmd
        if float(np.maximum.reduce(np.abs(step))) > r:
            self.rate_limited_count += 1
            np.minimum(step, r, out=step)
            np.maximum(step, -r, out=step)
            return self.psi_cmd + step
        return np.asarray(target, dtype=float)
