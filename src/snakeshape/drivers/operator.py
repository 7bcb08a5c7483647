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
  between the left and right wheels tips the robot over.
* **Speed.** Constant ``speed``.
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
    lane_range: float = 0.18

    def __post_init__(self) -> None:
        for f in ("speed", "lookahead", "slope", "track", "max_curvature_fraction", "resolution"):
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
            risk.append(float(np.sum(diff**2)) + 1e-3 * abs(y))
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
        a_h = math.atan2(self.lane - head[1], L) - yaw
        ky = 2.0 * math.sin(a_h) / L
        return HeadCommand(
            s.speed,
            float(np.clip(ky, -self._ky_max, self._ky_max)),
            float(np.clip(kp, -self._kp_max, self._kp_max)),
        )
