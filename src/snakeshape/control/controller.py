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
most ``joint_speed_limit · dt`` per period (counted in ``rate_limited_count``), and
no wheel command exceeds ``wheel_speed_limit``: in local mode a period whose wheel rule
asks more is slowed as a whole (joint step and wheels scaled alike), in shape shift
the head's speed ``v_c`` is lowered until Eq. 5's fastest wheel fits (both counted in
``wheel_limited_count``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from enum import StrEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control.local_control import LocalController, LocalSettings, LocalStep
from snakeshape.control.multi_part import MultiLocalController, check_parts, check_targets
from snakeshape.control.shape_shift import ShapeShift, joint_arclengths
from snakeshape.control.wheels import local_wheel_speeds
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, part_state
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


class LocalRollout(NamedTuple):
    """Periods of local mode against ideal servos (:meth:`SnakeController.rollout_local`).

    Attributes:
        psi: (N+1, 2n-1) commanded joint angles, the start first.
        error, d_c, V, V2, sigma_min, u, speed_scale: per period, as in
            :class:`~snakeshape.control.local_control.LocalStep` (error (N, 6), u (N, n_c)).
        middle_height: (N+1,) the middle joint's height above the front-end wheel's
            axle along Σ_base z [m], at each commanded shape.
    """

    psi: np.ndarray
    error: np.ndarray
    d_c: np.ndarray
    V: np.ndarray
    V2: np.ndarray
    sigma_min: np.ndarray
    u: np.ndarray
    speed_scale: np.ndarray
    middle_height: np.ndarray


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
        #: the deforming parts in local mode, head to tail (``part`` is the first)
        self.parts: tuple[DeformingPart, ...] = ()
        self.local: LocalController | MultiLocalController | None = None
        self.k_local = 0  # control periods since the switch to local control
        #: the last local-control period's step (None in shape shift)
        self.last_local: LocalStep | None = None
        self._frozen_track: CurvatureTrack | None = None
        self.rate_limited_count = 0  # periods in which a joint command was rate limited
        #: periods in which the wheel rule asked more than ``wheel_speed_limit`` (the
        #: period's motion was slowed to fit)
        self.wheel_limited_count = 0
        # |wheel speed| per |v_c| is at most this on any curve within the joint limits (Eq. 5)
        self._wheel_bound = (
            1.0 + robot.wheel_offset * robot.max_yaw_curvature
        ) / robot.wheel_radius + robot.max_pitch_curvature
        self._s_frozen = 0.0
        self._deform: slice | np.ndarray = slice(0, 0)
        self._trail: slice | np.ndarray = slice(0, 0)
        self._trail_edges = np.zeros(0)
        self._trail_shift = np.zeros(0)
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
        self.local = LocalController(part, settings, self.psi_cmd[part.joint_slice])
        trail = part.trailing_joints()
        self._enter_local((part,), part.joint_slice, trail, np.ones(trail.stop - trail.start))

    def start_local_parts(
        self,
        parts: Sequence[DeformingPart],
        targets: Sequence[ArrayLike],
        settings: LocalSettings,
        force: bool = False,
    ) -> None:
        """Switch to local body shape control of several parts at once (docs/method.md §4c).

        Args:
            parts: disjoint deforming parts, head to tail, at least one joint apart.
            targets: one shape target point per part, in that part's Σ_base now; kept
                fixed in the world from then on.
            settings: gains, weights and T shared by all parts (``target_point`` and
                ``extra_targets`` unused).
            force: accept a target below its part's Σ_base xy-plane.

        The joints between parts and behind the last follow the stored curve shifted
        toward the head by the contractions of the parts ahead of them (σ_t each).
        One part is :meth:`start_local` exactly.
        """
        ps = check_parts(parts)
        tps = check_targets(targets, len(ps))
        if ps[0].robot != self.robot:
            raise SnakeshapeError("the deforming parts were made for another robot")
        if len(ps) == 1:
            self.start_local(ps[0], replace(settings, target_point=tps[0], extra_targets=()), force)
            return
        for i, tp in enumerate(tps):
            if tp[2] < 0.0 and not force:
                raise SnakeshapeError(
                    f"target point {i + 1} z must be ≥ 0 in its part's Σ_base, got {tp[2]}; "
                    "preview it and pass force=True to insist"
                )
        self.local = MultiLocalController(ps, tps, settings, self.psi_cmd)
        deform = self.local.layout.deforming
        n = self.robot.n_joints
        follow = np.setdiff1d(np.arange(ps[0].last_joint, n), deform)
        # parts ahead of each follower (all of them end before it): its shift in σ_t
        ahead = np.array([sum(p.last_joint <= i for p in ps) for i in follow], dtype=float)
        self._enter_local(ps, deform, follow, ahead)

    def _enter_local(
        self,
        parts: tuple[DeformingPart, ...],
        deform: slice | np.ndarray,
        trail: slice | np.ndarray,
        shift: np.ndarray,
    ) -> None:
        self.part = parts[0]
        self.parts = parts
        self.k_local = 0
        self.last_local = None
        self._frozen_track = self.shape_shift.track.copy()
        self._s_frozen = self.shape_shift.s_head
        # following joints' window edges on the frozen curve: [s_i - l, s_i + l] (shifted
        # by σ_t times the parts ahead each period); [lo..., hi...] so that one
        # interpolation pass gives both
        self._deform = deform
        self._trail = trail
        idx = np.arange(self.robot.n_joints)[trail]
        l = self.robot.link_length
        s_tr = joint_arclengths(self.robot, self._s_frozen)[idx]
        self._trail_edges = np.concatenate([s_tr - l, s_tr + l])
        self._trail_shift = np.concatenate([shift, shift])
        self._trail_yaw = idx % 2 == 0
        self.mode = Mode.LOCAL

    def resume_shape_shift(self) -> None:
        """Rebuild the curve from the commanded shape (Eq. 17) and resume shape shift."""
        self.rebuild_curve(self.psi_cmd)
        self.mode = Mode.SHAPE_SHIFT
        self.local = None
        self.last_local = None
        self.part = None
        self.parts = ()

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
            v = float(v_c)
            if abs(v) * self._wheel_bound > self.robot.wheel_speed_limit:
                # Eq. 5 is linear in v_c: slow the head so that the fastest wheel of the
                # present curve fits (the body keeps its shape and the wheels their pace)
                peak = float(np.max(np.abs(self.shape_shift.current(v).wheel_speeds)))
                if peak > self.robot.wheel_speed_limit:
                    v *= self.robot.wheel_speed_limit / peak
            out = self.shape_shift.step(v, kappa_y, kappa_p, roll)
            self.psi_cmd = self._limit_rate(out.joint_targets)
            wheels = out.wheel_speeds
            scale = self._wheel_scale(wheels)  # the curve moved on by one period: a backstop
            if scale < 1.0:
                wheels = wheels * scale
            elif v != v_c:
                self.wheel_limited_count += 1
            return Command(self.psi_cmd.copy(), wheels, Mode.SHAPE_SHIFT, None, 0.0)
        return self._local_step(meas)

    def rollout_local(self, steps: int) -> LocalRollout:
        """The next ``steps`` periods of local mode with ideal servos (measured = commanded).

        What ``steps`` calls of ``step(self.psi_cmd)`` would command, and the controller
        left in the state they would leave (wheel speeds are not computed). With the
        compiled backend the periods run in one kernel call
        (:func:`~snakeshape.control.kernels.local_rollout`); the kinematic preview
        runs on this.

        Raises:
            SnakeshapeError: not in local mode, a switch back would fall inside the
                rollout, or a non-finite command.
        """
        if self.mode != Mode.LOCAL or self.local is None or self.part is None:
            raise SnakeshapeError("rollout_local needs local mode (call start_local first)")
        if steps < 1:
            raise SnakeshapeError(f"rollout_local needs steps ≥ 1, got {steps}")
        sb = self.local.settings.switch_back_after
        if sb is not None and (self.k_local + steps) * self.dt >= sb - 1e-9:
            raise SnakeshapeError("rollout_local: the switch back falls inside the rollout")
        if self.local.backend == "numba" and isinstance(self.local, LocalController):
            return self._rollout_compiled(steps)
        if isinstance(self.local, MultiLocalController) and self.local.compiled:
            return self._rollout_compiled_multi(steps)
        return self._rollout_stepped(steps)

    def _rollout_stepped(self, steps: int) -> LocalRollout:
        assert self.part is not None
        part = self.part
        psi = np.empty((steps + 1, self.robot.n_joints))
        psi[0] = self.psi_cmd
        err = np.empty((steps, 6 * len(self.parts)))
        u = np.empty((steps, np.arange(self.robot.n_joints)[self._deform].size))
        rows = np.empty((6, steps))  # d_c, V, V2, sigma_min, speed_scale
        height = np.empty(steps + 1)
        mid = part.middle_index
        for k in range(steps):
            info = self.step(self.psi_cmd).local
            assert info is not None
            psi[k + 1] = self.psi_cmd
            err[k], u[k] = info.error, info.u
            rows[:, k] = (info.d_c, info.V, info.V2, info.sigma_min, info.speed_scale, 0.0)
            height[k] = info.state.r[mid, 2] - info.state.r[0, 2]
        r = part_state(part, self.psi_cmd[part.joint_slice]).r
        height[steps] = r[mid, 2] - r[0, 2]
        return LocalRollout(psi, err, rows[0], rows[1], rows[2], rows[3], u, rows[4], height)

    def _rollout_compiled(self, steps: int) -> LocalRollout:
        from snakeshape.control import kernels as _kernels

        assert self.part is not None and isinstance(self.local, LocalController)
        part, robot, dt = self.part, self.robot, self.dt
        o = _kernels.local_rollout(
            self.psi_cmd, part.joint_slice.start, part.n_c, *self.local.kernel_inputs,
            self.k_local, dt, self.local.settings.safety_band,
            robot.joint_speed_limit * dt, robot.joint_limits, part.last_joint,
            np.ascontiguousarray(self._trail_rows(steps)), part.middle_index,
        )  # fmt: skip
        return self._take_rollout(o, steps)

    def _take_rollout(self, o: Any, steps: int) -> LocalRollout:
        """A compiled rollout's result: the controller left where the periods leave it."""
        if not o.finite:
            raise SnakeshapeError("local control produced a non-finite joint speed")
        self.psi_cmd = o.psi[-1].copy()
        self.k_local += steps
        self.rate_limited_count += int(o.limited)
        return LocalRollout(o.psi, o.error, o.d_c, o.V, o.V2, o.sigma_min, o.u,
                            o.speed_scale, o.middle_height)  # fmt: skip

    def _trail_rows(self, steps: int) -> np.ndarray:
        """The following joints' targets for the next ``steps`` periods, (steps, m): the
        stored curve shifted toward the head by σ_t = l·min(2t/T, 2) per part ahead (Eq. 3
        over each joint's window), t the end of each period from the step count."""
        assert self._frozen_track is not None and self.local is not None
        l, T, dt = self.robot.link_length, self.local.settings.T, self.dt
        t1 = (self.k_local + 1 + np.arange(steps)) * dt  # each period's end, from counts
        sigma = l * np.minimum(2.0 * t1 / T, 2.0)
        return self._followers(self._trail_edges + sigma[:, None] * self._trail_shift)

    def _followers(self, edges: np.ndarray) -> np.ndarray:
        """Eq. 3 on the stored curve over shifted windows ``edges`` (..., 2m) = [lo..., hi...]
        of the following joints: their targets (..., m), one interpolation pass."""
        assert self._frozen_track is not None
        m = edges.shape[-1] // 2
        fy, fp = self._frozen_track.cumulative(edges.ravel())
        fy, fp = fy.reshape(edges.shape), fp.reshape(edges.shape)
        return np.where(self._trail_yaw, fy[..., :m] - fy[..., m:], fp[..., :m] - fp[..., m:])

    def _rollout_compiled_multi(self, steps: int) -> LocalRollout:
        from snakeshape.control import kernels as _kernels

        assert isinstance(self.local, MultiLocalController)
        loc, robot, dt = self.local, self.robot, self.dt
        lay = loc.layout
        trail = self._trail_rows(steps)
        follow = np.arange(robot.n_joints)[self._trail]
        o = _kernels.multi_rollout(
            self.psi_cmd, lay.start, lay.stop,
            np.array([p.first_joint - 1 for p in loc.parts], dtype=np.int64),
            np.array([p.n_c for p in loc.parts], dtype=np.int64),
            np.array(lay.middles, dtype=np.int64), *loc.kernel_inputs, self.k_local, dt,
            loc.settings.safety_band, robot.joint_speed_limit * dt, robot.joint_limits,
            follow.astype(np.int64), np.ascontiguousarray(trail),
        )  # fmt: skip
        return self._take_rollout(o, steps)

    def _local_step(self, meas: np.ndarray) -> Command:
        assert self.part is not None and self.local is not None
        part, robot, dt = self.part, self.robot, self.dt
        sl = self._deform
        band = self.local.settings.safety_band
        lim = robot.joint_limits
        if isinstance(self.local, LocalController):
            info = self.local.step(meas[sl], self.t_local)
        else:
            info = self.local.step(meas, self.t_local)
        new = self.psi_cmd.copy()
        dc = new[sl] + dt * info.u
        np.minimum(dc, meas[sl] + band, out=dc)
        np.maximum(dc, meas[sl] - band, out=dc)
        new[sl] = dc
        # the following joints: σ_t at this period's end (as _trail_rows), one period
        t1 = (self.k_local + 1) * dt
        sigma = robot.link_length * min(2.0 * t1 / self.local.settings.T, 2.0)
        new[self._trail] = self._followers(self._trail_edges + sigma * self._trail_shift)
        new = self._limit_rate(new)
        np.minimum(new, lim, out=new)
        np.maximum(new, -lim, out=new)
        psi_dot = (new - self.psi_cmd) / dt
        # the wheel rule is compiled for any parts (the several-part law runs in numpy)
        wheels = local_wheel_speeds(part, new, psi_dot, "auto")
        scale = self._wheel_scale(wheels)
        if scale < 1.0:
            # slow this period's whole motion (the wheel rule is linear in ψ̇), so the
            # wheels stay within their limit and keep pace with the joints
            new = self.psi_cmd + scale * (new - self.psi_cmd)
            wheels *= scale
        self.psi_cmd = new
        self.k_local += 1
        self.last_local = info
        if not (math.isfinite(float(np.add.reduce(new))) and math.isfinite(float(wheels.sum()))):
            raise SnakeshapeError("controller produced a non-finite command")
        return Command(new.copy(), wheels, Mode.LOCAL, info, t1)

    def _wheel_scale(self, wheels: np.ndarray) -> float:
        """1, or the factor that brings the fastest wheel command to ``wheel_speed_limit``
        (counted in ``wheel_limited_count``)."""
        peak = max(float(wheels.max()), -float(wheels.min()))
        lim = self.robot.wheel_speed_limit
        if peak <= lim:
            return 1.0
        self.wheel_limited_count += 1
        return lim / peak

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
