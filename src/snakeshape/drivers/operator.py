"""An operator for the field: steers the head from the known terrain ahead.

The paper's operator steered the head by sight (v_c and the head curvature). This
policy does it from the terrain map and the head's measured pose:

* **Path.** The head (the dummy wheel's axle) should ride at ``r_w + clearance``
  above the terrain under the robot's track (the highest box within ``track/2`` of
  the centre line). Steps are ramped by a cone dilation: the path at x is the
  highest terrain point within reach, lowered by ``slope`` × its distance beyond a
  ``plateau``; so the head rises before a step up and comes down after a step down
  at no more than ``slope``.
* **Steering.** Pure pursuit in the vertical and horizontal planes toward the path
  point ``lookahead`` ahead: κ = 2 sin(α)/L_d, α the angle between the head's
  heading and the line to that point; κ_p = -κ_vertical (κ_p > 0 pitches the nose
  down), κ_y = κ_horizontal toward the centre line y = 0. Both are clipped to
  ``max_curvature_fraction`` of the limit curvature ψ_lim / 2l.
* **Lane.** Like an operator picking a line, it drives along the straight lane
  y = const (within ``lane_range``) whose left and right wheel tracks see the
  smallest height differences (sum of squares along the terrain): a 180 mm step
  between the left and right wheels tips the robot over. With ``lane_height_weight``
  w > 0 the risk also counts w × the sum of squared heights under the lane's centre
  line (a lane over lower prisms keeps the centre of mass lower).
* **Weave** (a wider yaw posture): the horizontal target is the lane plus
  ``weave_amplitude`` sin(2π x / ``weave_wavelength``); the body, following the
  head's curve (shape shift), lies in a zig-zag whose wheels spread across the
  lane, so the support polygon is wider than the straight body's 2 l_w.
* **Roll compensation** (Eq. 2): with ``roll_compensation`` = g > 0 the head
  command is rotated about the head's tangent by θ = -g φ, φ the head IMU's roll
  (``atan2(R[2, 1], R[2, 2])``): a rolled head then still bends the curve in the
  world's vertical and horizontal planes instead of in its own tilted ones.
* **Speed.** ``speed``, slowed where the body's static stability is low: with
  ``slow_force_angle`` > 0, scaled by the force angle (Papadopoulos & Rey; from
  the joint angles, head IMU and estimated contacts) over ``slow_force_angle``,
  down to ``min_speed_fraction`` (at a force angle ≤ 0 or without a polygon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snakeshape.autonomy.stability import Stability
from snakeshape.errors import require_positive
from snakeshape.kinematics.robot import RobotParams
from snakeshape.loop import HeadCommand
from snakeshape.sim.terrain import Terrain


@dataclass(frozen=True)
class OperatorSettings:
    speed: float = 0.05
    lookahead: float = 0.15
    clearance: float = 0.01
    slope: float = 1.0
    plateau: float = 0.03
    track: float = 0.14
    max_curvature_fraction: float = 0.6
    resolution: float = 0.005
    lane: float | None = None  # None: choose the lane from the terrain
    lane_range: float = 0.12  # 0.18 reached the field's side edges (docs/stepfield.md)
    weave_amplitude: float = 0.0  # [m] lateral weave about the lane (0: straight)
    weave_wavelength: float = 0.6  # [m]
    slow_force_angle: float = 0.0  # [rad] full speed above this force angle (0: constant)
    min_speed_fraction: float = 0.5
    roll_compensation: float = 0.5  # gain g of θ = -g φ_head (Eq. 2); 0: off
    lane_height_weight: float = 0.0  # weight of the lane's heights in its risk

    def __post_init__(self) -> None:
        for f in ("speed", "lookahead", "slope", "track", "max_curvature_fraction", "resolution",
                  "weave_wavelength", "min_speed_fraction"):  # fmt: skip
            require_positive(f, getattr(self, f))


class TerrainOperator:
    """Head commands (v_c, κ_y, κ_p) from the terrain map and the head pose."""

    def __init__(
        self,
        robot: RobotParams,
        terrain: Terrain,
        settings: OperatorSettings | None = None,
        x_range: tuple[float, float] = (-3.0, 8.0),
    ):
        self.robot = robot
        self.settings = s = settings or OperatorSettings()
        self.x = np.arange(x_range[0], x_range[1], s.resolution)
        self.lane = s.lane if s.lane is not None else self._choose_lane(robot, terrain)
        h = np.zeros_like(self.x)
        for b in terrain.boxes:
            if abs(b.y - self.lane) - b.width / 2 <= s.track / 2:
                m = np.abs(self.x - b.x) <= b.length / 2
                h[m] = np.maximum(h[m], b.height)
        self.ground = h
        self.path = self._dilate(h + robot.wheel_radius + s.clearance)
        self._ky_max = s.max_curvature_fraction * robot.max_yaw_curvature
        self._kp_max = s.max_curvature_fraction * robot.max_pitch_curvature

    def _profile(self, terrain: Terrain, y: float) -> np.ndarray:
        h = np.zeros_like(self.x)
        for b in terrain.boxes:
            if abs(y - b.y) <= b.width / 2:
                m = np.abs(self.x - b.x) <= b.length / 2
                h[m] = np.maximum(h[m], b.height)
        return h

    def _choose_lane(self, robot: RobotParams, terrain: Terrain) -> float:
        s = self.settings
        if not terrain.boxes:
            return 0.0
        lanes = np.arange(-s.lane_range, s.lane_range + 1e-9, 0.015)
        lw = robot.wheel_offset
        risk = []
        for y in lanes:
            diff = self._profile(terrain, y + lw) - self._profile(terrain, y - lw)
            r = float(np.sum(diff**2)) + 1e-3 * abs(y)
            if s.lane_height_weight > 0.0:
                r += s.lane_height_weight * float(np.sum(self._profile(terrain, y) ** 2))
            risk.append(r)
        return float(lanes[int(np.argmin(risk))])

    def _dilate(self, z: np.ndarray) -> np.ndarray:
        s = self.settings
        reach = z.max() - z.min()
        k = int(math.ceil((s.plateau + reach / s.slope) / s.resolution))
        out = z.copy()
        for d in range(1, k + 1):
            drop = max(0.0, d * s.resolution - s.plateau) * s.slope
            out[d:] = np.maximum(out[d:], z[:-d] - drop)
            out[:-d] = np.maximum(out[:-d], z[d:] - drop)
        return out

    def path_height(self, x: float) -> float:
        return float(np.interp(x, self.x, self.path))

    def lane_y(self, x: float) -> float:
        """The horizontal target at ``x``: the lane plus the weave."""
        s = self.settings
        if s.weave_amplitude <= 0.0:
            return self.lane
        return self.lane + s.weave_amplitude * math.sin(2.0 * math.pi * x / s.weave_wavelength)

    def speed(self, stability: Stability | None) -> float:
        """Head speed: ``speed`` scaled by the force angle (module doc)."""
        s = self.settings
        if s.slow_force_angle <= 0.0 or stability is None:
            return s.speed
        fa = stability.force_angle
        frac = 0.0 if not math.isfinite(fa) else fa / s.slow_force_angle
        return s.speed * min(1.0, max(s.min_speed_fraction, frac))

    def command(
        self, head: np.ndarray, head_rotation: np.ndarray, stability: Stability | None = None
    ) -> HeadCommand:
        """(v_c, κ_y, κ_p) for the head at ``head`` with link-1 rotation ``head_rotation``.

        ``stability``: the body's static stability this period (slows down when low).
        """
        s = self.settings
        ex = head_rotation[:, 0]
        pitch = math.atan2(ex[2], math.hypot(ex[0], ex[1]))
        yaw = math.atan2(ex[1], ex[0])
        L = s.lookahead
        dz = self.path_height(head[0] + L) - head[2]
        a_v = math.atan2(dz, L) - pitch
        kp = -2.0 * math.sin(a_v) / math.hypot(L, dz)
        y_t = self.lane_y(head[0] + L)
        a_h = math.atan2(y_t - head[1], L) - yaw
        ky = 2.0 * math.sin(a_h) / L
        theta = 0.0
        if s.roll_compensation > 0.0:
            phi = math.atan2(head_rotation[2, 1], head_rotation[2, 2])
            theta = -s.roll_compensation * phi
        return HeadCommand(
            self.speed(stability),
            float(np.clip(ky, -self._ky_max, self._ky_max)),
            float(np.clip(kp, -self._kp_max, self._kp_max)),
            theta,
        )
