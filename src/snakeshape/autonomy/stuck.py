"""Stuck detection from a robot's own signals (beyond the paper, its Sect. 5).

The rule (all thresholds in :class:`StuckRule`):

1. **No progress**: over the last ``window`` seconds of shape shift the measured
   travel is below ``progress_ratio`` × the commanded travel (``v_c`` integrated);
2. **and a cause under the body**: some link's underside force is above
   ``belly_force`` N, or at least ``saturation_fraction`` of the wheel motors in
   ground contact run at ≥ ``saturation_level`` of their torque limit;
3. **and upright**: the head IMU's roll is below ``max_roll`` (a robot on its side
   is a different failure, reported as tipped over).

The stuck points are the clusters of adjacent links with underside force above
``belly_force``; link k lies between wheels ``(k-1)//2`` and ``(k-1)//2 + 1``
(wheel 0 is the head's dummy wheel), so Exp. 4.1's load on links 9-10 reads
"between the 4th and 5th wheels". Measured travel comes from the robot's pose
estimate (:mod:`snakeshape.estimation`), the roll from its attitude.

A robot without belly sensors (``Reading.belly_forces`` None, as the T² Snake-3.1)
has only the wheels for the cause in 2: the rule is no progress and wheel
saturation, and a report carries no stuck points (stuck, location unknown); its
callers decide what to do without a location.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from snakeshape.errors import SnakeshapeError, require_positive
from snakeshape.interface import Reading


@dataclass(frozen=True)
class StuckRule:
    """Thresholds of the stuck rule (defaults tuned on the twin; see module doc)."""

    window: float = 2.0
    progress_ratio: float = 0.25
    belly_force: float = 4.0
    saturation_level: float = 0.9
    saturation_fraction: float = 0.3
    max_roll: float = math.radians(60.0)

    def __post_init__(self) -> None:
        for f in ("window", "progress_ratio", "belly_force", "saturation_level",
                  "saturation_fraction", "max_roll"):  # fmt: skip
            require_positive(f, getattr(self, f))
        if self.progress_ratio >= 1.0 or self.saturation_level > 1.0:
            raise SnakeshapeError("progress_ratio must be < 1 and saturation_level ≤ 1")


class StuckPoint(NamedTuple):
    """A place where the underside carries load: links ``links`` between two wheels."""

    front_wheel: int  # 0 is the head's dummy wheel
    rear_wheel: int
    links: tuple[int, ...]
    force: float  # N


class StuckReport(NamedTuple):
    time: float
    points: tuple[StuckPoint, ...]
    progress_ratio: float
    saturation_fraction: float
    tipped_over: bool

    @property
    def multiple(self) -> bool:
        return len(self.points) > 1


def locate_stuck_points(belly_forces: np.ndarray, threshold: float) -> tuple[StuckPoint, ...]:
    """Clusters of adjacent loaded links, strongest first (needs belly forces)."""
    if belly_forces is None:
        raise SnakeshapeError("locate_stuck_points needs belly forces; this robot has none")
    f = np.asarray(belly_forces, dtype=float)
    loaded = np.flatnonzero(f > threshold) + 1  # 1-based link numbers
    clusters: list[list[int]] = []
    for k in loaded:
        if clusters and k == clusters[-1][-1] + 1:
            clusters[-1].append(int(k))
        else:
            clusters.append([int(k)])
    points = []
    for c in clusters:
        w = np.array([f[k - 1] for k in c])
        k_c = c[int(np.argmax(w))]  # the most loaded link names the interval
        front = (k_c - 1) // 2
        points.append(StuckPoint(front, front + 1, tuple(c), float(w.sum())))
    return tuple(sorted(points, key=lambda p: -p.force))


def head_roll(quat: np.ndarray) -> float:
    """Roll of the head link about its own x axis from its (w, x, y, z) quaternion, in (-π, π].

    ``atan2(R[2, 1], R[2, 2])``: the link's y and z axes against world up (0 upright,
    ±π on its back; ``asin(R[2, 1])`` would read 0 on its back).
    """
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


class StuckDetector:
    """Applies :class:`StuckRule` to a stream of readings (one per control period)."""

    def __init__(self, rule: StuckRule | None = None, period: float = 0.05):
        self.rule = rule or StuckRule()
        self.period = require_positive("period", period)
        n = max(2, int(round(self.rule.window / self.period)))
        self._n = n
        self._cmd: deque[float] = deque(maxlen=n)
        self._meas: deque[float] = deque(maxlen=n)

    def reset(self) -> None:
        """Forget the window (after a recovery or a mode switch)."""
        self._cmd.clear()
        self._meas.clear()

    def update(
        self, commanded: float, measured: float, reading: Reading, roll: float
    ) -> StuckReport | None:
        """Feed cumulative commanded and measured (estimated) travel [m] and the head's
        estimated roll [rad]; returns a report when stuck (without stuck points when
        the reading has no belly forces)."""
        r = self.rule
        self._cmd.append(commanded)
        self._meas.append(measured)
        if abs(roll) > r.max_roll:
            return StuckReport(reading.time, (), 0.0, 0.0, True)
        if len(self._cmd) < self._n:
            return None
        dc = self._cmd[-1] - self._cmd[0]
        if dc <= 1e-6:
            return None
        ratio = (self._meas[-1] - self._meas[0]) / dc
        if ratio >= r.progress_ratio:
            return None
        tq = np.abs(np.asarray(reading.wheel_torques)) / max(reading.wheel_torque_limit, 1e-9)
        sat = float(np.mean(tq >= r.saturation_level))
        belly = reading.belly_forces
        # without belly sensors: the wheels' saturation alone, no location
        points = () if belly is None else locate_stuck_points(belly, r.belly_force)
        if not points and sat < r.saturation_fraction:
            return None
        return StuckReport(reading.time, points, float(ratio), sat, False)
