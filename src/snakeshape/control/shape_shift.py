"""Shape shift control (paper Sect. 3.1, Eq. 3-5) and head-motion propagation.

* :func:`joint_angles` evaluates Eq. 3-4 on any curvature source, exactly for
  piecewise-constant and analytic pieces.
* :func:`wheel_speed_factors` gives the Eq. 5 factors ``1 ∓ l_w κ_y(s_j)``.
* :class:`ShapeShift` is the propagation loop of docs/method.md §3: each control period
  the operator gives ``v_c`` and the head curvature; ``s_h`` advances, the command
  is written onto the curve behind the head, and the body slides along it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from snakeshape.control import kernels
from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.kinematics.curve import CurvatureSource
from snakeshape.kinematics.robot import RobotParams
from snakeshape.kinematics.track import CurvatureTrack


def joint_arclengths(robot: RobotParams, s_head: float) -> np.ndarray:
    """``s_i = s_h - i l`` for joints i = 1..2n-1."""
    return s_head - robot.link_length * np.arange(1, robot.n_joints + 1)


def joint_angles(source: CurvatureSource, robot: RobotParams, s_head: float) -> np.ndarray:
    """Eq. 3-4: ψ_i = -∫_{s_i-l}^{s_i+l} f_κ(s, i) ds (κ_y odd i, κ_p even i).

    Returns the raw angles; see :func:`saturate` for the limits.
    """
    require_finite("s_head", s_head)
    s = joint_arclengths(robot, s_head)
    l = robot.link_length
    iy, ip = source.window_integrals(s - l, s + l)
    psi = -ip
    psi[0::2] = -iy[0::2]
    return psi


def saturate(robot: RobotParams, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip to the joint limits. Returns (clipped angles, mask of clipped joints)."""
    lim = robot.joint_limits
    over = np.abs(psi) > lim
    return np.clip(psi, -lim, lim), over


def wheel_arclengths(robot: RobotParams, s_head: float) -> np.ndarray:
    """Arc length of active wheels 1..n (wheel j at joint 2j, wheel n at the tail)."""
    return s_head - 2.0 * robot.link_length * np.arange(1, robot.n_wheels + 1)


def wheel_yaw_curvature(source: CurvatureSource, robot: RobotParams, s_head: float) -> np.ndarray:
    """κ_y at each wheel as the mean over the wheel's window (docs/method.md §3).

    Wheel j < n: mean over [s_j - 2l, s_j + 2l] (= -(ψ_{2j-1} + ψ_{2j+1})/4l on an
    Eq. 17 curve); tail wheel: mean over [s_n, s_n + 2l] (= -ψ_{2n-1}/2l). This is
    κ_y(s_j) of Eq. 5 wherever κ_y is constant around the wheel.
    """
    l = robot.link_length
    s = wheel_arclengths(robot, s_head)
    lo = s - 2 * l
    hi = s + 2 * l
    lo[-1] = s[-1]
    iy, _ = source.window_integrals(lo, hi)
    return iy / (hi - lo)


def wheel_speed_factors(source: CurvatureSource, robot: RobotParams, s_head: float) -> np.ndarray:
    """Eq. 5 factors, shape ``(n, 2)``: [1 - l_w κ_y(s_j), 1 + l_w κ_y(s_j)] (left, right)."""
    ky = wheel_yaw_curvature(source, robot, s_head)
    lw = robot.wheel_offset
    return np.stack([1.0 - lw * ky, 1.0 + lw * ky], axis=1)


def wheel_link_pitch_curvature(
    source: CurvatureSource, robot: RobotParams, s_head: float
) -> np.ndarray:
    """Mean κ_p over the link each wheel is mounted on (link 2j+1; tail wheel: link 2n).

    The link's pitch rate while sliding along the curve is ``v_c`` times this.
    """
    l = robot.link_length
    s = wheel_arclengths(robot, s_head)
    hi = s.copy()
    lo = s - l
    hi[-1] = s[-1] + l
    lo[-1] = s[-1]
    _, ip = source.window_integrals(lo, hi)
    return ip / l


def wheel_motor_speeds(
    robot: RobotParams,
    rolling_speed: np.ndarray,
    link_pitch_rate: np.ndarray,
) -> np.ndarray:
    """Motor angular speeds [rad/s] from rolling speeds [m/s], shape ``(n, 2)``.

    The motor turns the wheel relative to its link (docs/method.md §3): rolling speed / r_w
    minus the link's pitch rate about the axle.
    """
    return rolling_speed / robot.wheel_radius - link_pitch_rate[:, None]


class ShapeShiftCommand(NamedTuple):
    """One period of shape shift control.

    Attributes:
        joint_targets: saturated joint angles (2n-1,) [rad], head to tail.
        wheel_speeds: motor angular speeds (n, 2) [rad/s], columns left, right.
        saturated: mask of joints that the curve asked past their limit.
        s_head: the head's arc length after this period.
    """

    joint_targets: np.ndarray
    wheel_speeds: np.ndarray
    saturated: np.ndarray
    s_head: float


class ShapeShift:
    """Head-motion propagation along a stored curve (docs/method.md §3).

    Args:
        robot: robot parameters.
        track: the curve under the body; defaults to a straight line.
        s_head: the head's arc length on ``track``; defaults to its end.
        dt: control period [s].
        backend: "numpy" (default), "numba" or "auto" (numba when installed): the
            compiled step is 2.3× faster (``benchmarks/bench_shape_shift.py``).
    """

    def __init__(
        self,
        robot: RobotParams,
        track: CurvatureTrack | None = None,
        s_head: float | None = None,
        dt: float = 0.05,
        backend: str = "numpy",
    ):
        if backend not in ("auto", "numpy", "numba"):
            raise SnakeshapeError(f"backend must be auto, numpy or numba, got {backend!r}")
        if backend == "numba" and not kernels.AVAILABLE:
            raise SnakeshapeError("backend 'numba' needs numba: pip install 'snakeshape[fast]'")
        # "numba": the compiled step (kernels.shape_shift_command; the same command to
        # ~1e-15); "auto": numba when installed. The default stays numpy so that runs
        # reproduce the published study results bit for bit (chaotic step fields turn
        # 1e-15 into different trajectories).
        self.backend = "numba" if backend != "numpy" and kernels.AVAILABLE else "numpy"
        self.robot = robot
        self.dt = require_positive("dt", dt)
        span = (robot.n_links + 1) * robot.link_length
        if track is None:
            track = CurvatureTrack.constant(-span, 0.0)
        self.track = track
        self.s_head = track.s_end if s_head is None else float(s_head)
        require_finite("s_head", self.s_head)
        self.saturation_count = 0
        self._span = span
        self._build_queries()

    def reset(self, track: CurvatureTrack, s_head: float) -> None:
        """Continue on a new curve (e.g. one rebuilt by Eq. 17)."""
        self.track = track
        self.s_head = float(s_head)

    def _build_queries(self) -> None:
        """Offsets (from s_h) of every window edge one period needs, evaluated in one pass."""
        r, l = self.robot, self.robot.link_length
        sj = joint_arclengths(r, 0.0)
        sw = wheel_arclengths(r, 0.0)
        lo_w, hi_w = sw - 2 * l, sw + 2 * l
        lo_w[-1] = sw[-1]
        lo_l, hi_l = sw - l, sw.copy()
        lo_l[-1], hi_l[-1] = sw[-1], sw[-1] + l
        self._offsets = np.concatenate([sj - l, sj + l, lo_w, hi_w, lo_l, hi_l])
        nj, nw = r.n_joints, r.n_wheels
        self._cuts = np.cumsum([nj, nj, nw, nw, nw])
        self._query = np.empty_like(self._offsets)
        # linear maps from the running integrals at the query points to the outputs
        q = self._offsets.size
        a, b, c, d, e = self._cuts
        My = np.zeros((nj + 2 * nw, q))
        Mp = np.zeros((nj + 2 * nw, q))
        for j in range(nj):
            M = My if j % 2 == 0 else Mp  # 0-based even index = odd joint = yaw
            M[j, j], M[j, a + j] = 1.0, -1.0  # ψ = -∫κ over [s_j - l, s_j + l]
        w_len = hi_w - lo_w
        for i in range(nw):
            My[nj + i, c + i], My[nj + i, b + i] = 1.0 / w_len[i], -1.0 / w_len[i]
            Mp[nj + nw + i, e + i], Mp[nj + nw + i, d + i] = 1.0 / l, -1.0 / l
        self._My, self._Mp = My, Mp
        self._nj, self._nw, self._inv_rw = nj, nw, 1.0 / r.wheel_radius
        self._lim = r.joint_limits.copy()
        self._neg_lim = -self._lim
        self._lw_over_rw = r.wheel_offset / r.wheel_radius

    def current(self, v_c: float = 0.0) -> ShapeShiftCommand:
        """The command for the current ``s_h`` at head speed ``v_c`` (no advance).

        Joint angles by Eq. 3, wheel rolling speeds by Eq. 5 (window-mean κ_y),
        motor speeds by :func:`wheel_motor_speeds` with the link pitch rate
        ``v_c ×`` mean κ_p over the wheel's link. The window edges are evaluated in
        one interpolation pass; the returned arrays are fresh (not reused).
        """
        if self.backend == "numba":
            e, fy_e, fp_e, ky_c, kp_c, lo, hi = self.track.buffers()
            psi, speeds, over = kernels.shape_shift_command(
                self._offsets, self.s_head, e, fy_e, fp_e, ky_c, kp_c, lo, hi, self._My,
                self._Mp, self._lim, float(v_c), self._inv_rw, self._lw_over_rw,
            )  # fmt: skip
            return ShapeShiftCommand(psi, speeds, over, self.s_head)
        np.add(self._offsets, self.s_head, out=self._query)
        fy, fp = self.track.cumulative(self._query)
        # [ψ_raw (Eq. 3), window-mean κ_y at wheels, mean κ_p over wheel links] at once
        z = self._My @ fy
        z += self._Mp @ fp
        nj, nw = self._nj, self._nw
        psi = z[:nj].copy()
        over = np.abs(psi) > self._lim
        np.minimum(psi, self._lim, out=psi)
        np.maximum(psi, self._neg_lim, out=psi)
        ky = z[nj : nj + nw]
        kp_link = z[nj + nw :]
        # Eq. 5 rolling speeds / r_w minus the link pitch rate (wheel_motor_speeds)
        speeds = np.empty((nw, 2))
        np.multiply(kp_link, -v_c, out=speeds[:, 0])
        speeds[:, 0] += v_c * self._inv_rw
        speeds[:, 1] = speeds[:, 0]
        ky *= self._lw_over_rw * v_c
        speeds[:, 0] -= ky
        speeds[:, 1] += ky
        return ShapeShiftCommand(psi, speeds, over, self.s_head)

    def step(
        self,
        v_c: float,
        kappa_y: float = 0.0,
        kappa_p: float = 0.0,
        roll: float = 0.0,
    ) -> ShapeShiftCommand:
        """Advance one period with the operator's head command.

        Args:
            v_c: head speed along the curve [m/s] (negative drives backward).
            kappa_y, kappa_p: curvature at the head [1/m], before rolling.
            roll: rolling angle θ of Eq. 2 [rad] applied to the head command.
        """
        for name, v in (("v_c", v_c), ("kappa_y", kappa_y), ("kappa_p", kappa_p), ("roll", roll)):
            if not math.isfinite(v):
                raise SnakeshapeError(f"{name} must be finite, got {v}")
        c, s = math.cos(roll), math.sin(roll)
        ky, kp = s * kappa_p + c * kappa_y, c * kappa_p - s * kappa_y  # Eq. 2
        s_old = self.s_head
        s_new = s_old + v_c * self.dt
        if s_new > self.track.s_end:
            if self.track.s_end > s_old:
                self.track.truncate_after(s_old)
            self.track.write_head(s_new, float(ky), float(kp))
        self.s_head = s_new
        self.track.drop_before(s_new - self._span)
        cmd = self.current(v_c)
        self.saturation_count += int(cmd.saturated.sum())
        return cmd
