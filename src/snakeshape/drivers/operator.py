"""An operator for the field: steers the head from the map it has sensed so far.

The paper's operator steered the head by sight (v_c and the head curvature). This
policy does it from the robot's :class:`~snakeshape.mapping.HeightMap` (sensed,
oracle or flat) and its pose estimate, on a receding horizon:

* **Horizon.** Every ``replan_interval`` seconds the lane and the path are chosen
  anew from the map between ``behind`` metres behind and ``horizon`` metres ahead
  of the head, so they are revised as the map grows. Unknown cells stay unknown:
  they are never read as flat ground.
* **Path.** The head (the dummy wheel's axle) should ride at ``r_w + clearance``
  above the ground under the robot's track (the highest known height within
  ``track/2`` of the centre line). Steps are ramped by a cone dilation: the path at x
  is the highest ground within reach, lowered by ``slope`` × its distance beyond a
  ``plateau``; so the head rises before a step up and comes down after a step down
  at no more than ``slope``. Past the known ground the path holds the last known height.
* **Steering.** Pure pursuit in the vertical and horizontal planes toward the path
  point ``lookahead`` ahead: κ = 2 sin(α)/L_d, α the angle between the head's
  heading and the line to that point; κ_p = -κ_vertical (κ_p > 0 pitches the nose
  down), κ_y = κ_horizontal toward the lane. Both are clipped to
  ``max_curvature_fraction`` of the limit curvature ψ_lim / 2l.
* **Pitch delay** (an option, off by default). Under shape shift the head does not
  pitch when κ_p is commanded: the curvature reaches the first pitch joint only
  after the head has travelled about a link (measured in the twin: 0.97 link
  lengths, docs/stepfield.md, "0.11: the operator's steering"). Pursuit on the
  measured pitch therefore oscillates: on a flat floor the head bobs by up to
  0.35 rad. With ``pitch_delay_links`` > 0 the pitch it steers by is predicted: the
  estimated pitch plus the pitch still to come from the κ_p it commanded over that
  last distance (a Smith predictor, the delay in metres of commanded travel, not in
  time); :meth:`MapOperator.forget` clears that history when another motion has
  moved the body (local control, righting). It stops the bobbing, but on the
  step-field tuning seeds it crossed fewer fields (the same section), so it is
  not the default.
* **Lane.** Like an operator picking a line, it drives along the straight lane
  y = const (within ``lane_range`` of the mission's axis) whose left and right wheel
  tracks see the smallest height differences (sum of squares over the known ground
  ahead): a 180 mm step between the left and right wheels tips the robot over. An
  option, off by default: with ``lane_tolerance`` > 0 each difference is first
  reduced by that tolerance, so map noise alone never moves the lane (on the tuning seeds it
  changed nothing measurable: docs/stepfield.md, "0.11: the operator's steering"). With
  ``lane_height_weight`` w > 0 the risk also counts w × the squared heights under the
  lane's centre line. A new lane is taken only when its risk is below
  ``lane_hysteresis`` × the current lane's (no weaving between equal lanes).
* **Weave** (a wider yaw posture): the horizontal target is the lane plus
  ``weave_amplitude`` sin(2π x / ``weave_wavelength``).
* **Roll compensation** (Eq. 2): with ``roll_compensation`` = g > 0 the head
  command is rotated about the head's tangent by θ = -g φ, φ the estimated head roll.
* **Speed.** ``speed`` (0.08 m/s by default since 0.12; 0.05 before, and in the
  step-field and valley-field scenarios, which set it: docs/stepfield.md, "0.12: a
  faster crawl"), slowed where the body's static stability is low (with
  ``slow_force_angle`` > 0, scaled by the force angle down to ``min_speed_fraction``),
  and where the ground ahead is unknown: with the first unknown sample of the lane
  ``d`` metres ahead of the head, the speed is scaled by
  ``(d - stop_distance) / (slow_distance - stop_distance)`` clipped to [0, 1], never
  below ``unknown_speed_fraction`` while the range sensor keeps delivering scans
  (``scan_timeout``); with no scan for longer the head stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from snakeshape.autonomy.stability import Stability
from snakeshape.errors import require_positive
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.kinematics.robot import RobotParams
from snakeshape.loop import HeadCommand
from snakeshape.mapping.heightmap import HeightMap


@dataclass(frozen=True)
class OperatorSettings:
    speed: float = 0.08
    lookahead: float = 0.15
    clearance: float = 0.01
    slope: float = 1.0
    plateau: float = 0.03
    track: float = 0.14
    max_curvature_fraction: float = 0.6
    resolution: float = 0.005
    lane: float | None = None  # None: choose the lane from the map
    lane_range: float = 0.12  # 0.18 reached the field's side edges (docs/stepfield.md)
    weave_amplitude: float = 0.0  # [m] lateral weave about the lane (0: straight)
    weave_wavelength: float = 0.6  # [m]
    slow_force_angle: float = 0.0  # [rad] full speed above this force angle (0: constant)
    min_speed_fraction: float = 0.5
    roll_compensation: float = 0.5  # gain g of θ = -g φ_head (Eq. 2); 0: off
    lane_height_weight: float = 0.0  # weight of the lane's heights in its risk
    horizon: float = 1.5  # [m] ahead of the head that the lane and path look
    behind: float = 0.3  # [m] behind the head
    replan_interval: float = 0.5  # [s]
    lane_hysteresis: float = 0.7  # a new lane must be this much less risky
    lane_tolerance: float = 0.0  # [m] left/right differences below this count as none
    pitch_delay_links: float = 0.0  # [link lengths] of travel before κ_p pitches the head; 0: off
    stop_distance: float = 0.05  # [m] unknown ground this close ahead: creep or stop
    slow_distance: float = 0.25  # [m] unknown ground closer than this: slow down
    unknown_speed_fraction: float = 0.2  # creep while scans keep arriving
    scan_timeout: float = 1.0  # [s] no scan for longer: stop before unknown ground

    def __post_init__(self) -> None:
        for f in ("speed", "lookahead", "slope", "track", "max_curvature_fraction", "resolution",
                  "weave_wavelength", "min_speed_fraction", "horizon", "replan_interval",
                  "lane_hysteresis", "slow_distance", "scan_timeout"):  # fmt: skip
            require_positive(f, getattr(self, f))
        if not self.stop_distance < self.slow_distance:
            from snakeshape.errors import SnakeshapeError

            raise SnakeshapeError(
                f"operator.stop_distance ({self.stop_distance}) must be below "
                f"operator.slow_distance ({self.slow_distance})"
            )


_HISTORY = 1024  # periods of commanded curvature kept: covers the delay above 2 mm/s
_LINE_SPACING = 0.0075  # [m] between the map's sample lines across the lanes
_WHEEL_BAND = 0.03  # [m] a wheel's width and a little


class MapOperator:
    """Head commands (v_c, κ_y, κ_p, θ) from a height map and the head's pose estimate.

    Args:
        robot: robot parameters.
        settings: the operator's settings.
        period: control period [s] (the replanning interval is a step count).
        axis_y: the mission's axis (lanes are within ``lane_range`` of it).
    """

    def __init__(
        self,
        robot: RobotParams,
        settings: OperatorSettings | None = None,
        period: float = 0.05,
        axis_y: float = 0.0,
    ):
        self.robot = robot
        self.settings = s = settings or OperatorSettings()
        self.axis_y = float(axis_y)
        self._replan_steps = max(1, int(round(s.replan_interval / period)))
        self._k = 0
        self.lane = s.lane if s.lane is not None else self.axis_y
        self._lane_fixed = s.lane is not None
        self._lane_risk = math.inf
        self.x = np.zeros(0)
        self.ground = np.zeros(0)
        self.path = np.zeros(0)
        self._unknown_x = math.inf  # x of the first unknown sample ahead on the lane
        self._ky_max = s.max_curvature_fraction * robot.max_yaw_curvature
        self._kp_max = s.max_curvature_fraction * robot.max_pitch_curvature
        self._lanes = self.axis_y + np.arange(-s.lane_range, s.lane_range + 1e-9, 0.015)
        # the commanded pitch change per period and its travel, newest last (a ring)
        self._delay = s.pitch_delay_links * robot.link_length
        self._dpitch = np.zeros(_HISTORY)
        self._ds = np.zeros(_HISTORY)
        self._n_hist = 0
        self._period = float(period)

    def forget(self) -> None:
        """Clear the commanded-curvature history (another motion moved the body)."""
        self._n_hist = 0

    def pending_pitch(self) -> float:
        """The head pitch [rad] (nose up positive) still to come from the κ_p commanded
        over the last ``pitch_delay_links`` link lengths of commanded travel."""
        left, total = self._delay, 0.0
        if left <= 0.0:  # the option is off
            return 0.0
        n = min(self._n_hist, _HISTORY)
        for i in range(n):
            j = (self._n_hist - 1 - i) % _HISTORY
            ds = self._ds[j]
            if ds >= left:
                return total + self._dpitch[j] * (left / ds)
            total += self._dpitch[j]
            left -= ds
        return total

    # ---------------------------------------------------------------- planning
    def _sample(self, ground: HeightMap, x: np.ndarray) -> None:
        """Heights on a grid of lines across every lane's bands (one map query a replan)."""
        s = self.settings
        reach = max(self.robot.wheel_offset + _WHEEL_BAND / 2, s.track / 2) + _LINE_SPACING
        half = max(s.lane_range, abs(self.lane - self.axis_y)) + reach
        self._ys = self.axis_y + np.arange(-half, half + 1e-9, _LINE_SPACING)
        xx, yy = np.meshgrid(x, self._ys, indexing="ij")
        self._H = np.asarray(ground.heights(xx, yy), dtype=float)  # (len(x), len(ys))

    def _band(self, y: float, width: float) -> np.ndarray:
        """Highest known height across a band of ``width`` centred on y (NaN: none known)."""
        rows = np.abs(self._ys - y) <= width / 2 + 1e-9
        if not rows.any():
            rows[int(np.argmin(np.abs(self._ys - y)))] = True
        h = self._H[:, rows]
        with np.errstate(all="ignore"):
            out = np.max(np.where(np.isnan(h), -np.inf, h), axis=1)
        out[~np.isfinite(out)] = np.nan
        return out

    def _choose_lane(self) -> None:
        s = self.settings
        lw = self.robot.wheel_offset
        risks = np.empty(len(self._lanes))
        for i, y in enumerate(self._lanes):
            d = self._band(y + lw, _WHEEL_BAND) - self._band(y - lw, _WHEEL_BAND)
            d = np.maximum(np.abs(d) - s.lane_tolerance, 0.0)
            r = float(np.nansum(d**2)) + 1e-3 * abs(y - self.axis_y)
            if s.lane_height_weight > 0.0:
                r += s.lane_height_weight * float(np.nansum(self._band(y, 0.0) ** 2))
            risks[i] = r
        i = int(np.argmin(risks))
        cur = int(np.argmin(np.abs(self._lanes - self.lane)))
        if risks[i] < s.lane_hysteresis * risks[cur] or not math.isfinite(self._lane_risk):
            self.lane = float(self._lanes[i])
            self._lane_risk = float(risks[i])
        else:
            self._lane_risk = float(risks[cur])

    def replan(self, head_x: float, ground: HeightMap) -> None:
        """Lane and path over the horizon from the map as it is now."""
        s = self.settings
        x = np.arange(head_x - s.behind, head_x + s.horizon, s.resolution)
        self._sample(ground, x)
        if not self._lane_fixed:
            self._choose_lane()
        h = self._band(self.lane, s.track)
        known = ~np.isnan(h)
        ahead = (x > head_x) & ~known
        self._unknown_x = float(x[np.argmax(ahead)]) if ahead.any() else math.inf
        # past (or before) the known ground: hold the nearest known height
        if known.any():
            idx = np.where(known, np.arange(len(h)), -1)
            np.maximum.accumulate(idx, out=idx)
            first = int(np.argmax(known))
            idx[idx < 0] = first
            h = h[idx]
        else:
            h = np.zeros_like(x)
        self.x, self.ground = x, h
        self.path = self._dilate(h + self.robot.wheel_radius + s.clearance)

    def _dilate(self, z: np.ndarray) -> np.ndarray:
        s = self.settings
        reach = z.max() - z.min()
        k = min(len(z) - 1, int(math.ceil((s.plateau + reach / s.slope) / s.resolution)))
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

    # ------------------------------------------------------------------ speed
    def speed(self, stability: Stability | None, head_x: float = -math.inf,
              scan_age: float = 0.0) -> float:  # fmt: skip
        """Head speed: ``speed`` scaled by the force angle and the unknown ground ahead."""
        s = self.settings
        v = s.speed
        if s.slow_force_angle > 0.0 and stability is not None:
            fa = stability.force_angle
            frac = 0.0 if not math.isfinite(fa) else fa / s.slow_force_angle
            v *= min(1.0, max(s.min_speed_fraction, frac))
        d = self._unknown_x - head_x
        if math.isfinite(d):
            frac = (d - s.stop_distance) / (s.slow_distance - s.stop_distance)
            floor = s.unknown_speed_fraction if scan_age <= s.scan_timeout else 0.0
            v *= min(1.0, max(floor, frac))
        return v

    def command(
        self,
        pose: PoseEstimate,
        ground: HeightMap,
        stability: Stability | None = None,
        scan_age: float = 0.0,
    ) -> HeadCommand:
        """(v_c, κ_y, κ_p, θ) for the head at the estimated ``pose`` over ``ground``.

        ``stability``: the body's static stability this period (slows down when low);
        ``scan_age``: seconds since the last range scan reached the map.
        """
        s = self.settings
        head, R = pose.position, pose.rotation
        if self._k % self._replan_steps == 0 or not len(self.x):
            self.replan(float(head[0]), ground)
        self._k += 1
        ex = R[:, 0]
        pitch = math.atan2(ex[2], math.hypot(ex[0], ex[1]))
        yaw = math.atan2(ex[1], ex[0])
        L = s.lookahead
        dz = self.path_height(head[0] + L) - head[2]
        a_v = math.atan2(dz, L) - (pitch + self.pending_pitch())
        kp = -2.0 * math.sin(a_v) / math.hypot(L, dz)
        y_t = self.lane_y(head[0] + L)
        a_h = math.atan2(y_t - head[1], L) - yaw
        ky = 2.0 * math.sin(a_h) / L
        theta = 0.0
        if s.roll_compensation > 0.0:
            theta = -s.roll_compensation * math.atan2(R[2, 1], R[2, 2])
        v = self.speed(stability, float(head[0]), scan_age)
        kp = float(np.clip(kp, -self._kp_max, self._kp_max))
        ds = v * self._period
        if ds > 0.0:  # κ_p > 0 pitches the nose down: dθ/ds = -κ_p
            j = self._n_hist % _HISTORY
            self._dpitch[j], self._ds[j] = -kp * ds, ds
            self._n_hist += 1
        return HeadCommand(v, float(np.clip(ky, -self._ky_max, self._ky_max)), kp, theta)
