"""Travel along the path the head actually drives, and the commanded travel.

Each period the head's displacement is projected on its own horizontal heading
(the x axis of the head link, from the IMU orientation), and the projections are
summed: forward travel along the driven path, the same for a straight drive, a
turn or a climb, and blind to sideways slip. On hardware the position comes from
the robot's localisation (:attr:`~snakeshape.interface.Reading.head_position`).
"""

from __future__ import annotations

import math

import numpy as np

from snakeshape.interface import Reading


def heading_from_quat(quat: np.ndarray) -> tuple[float, float]:
    """Unit horizontal heading (x, y) of a body with orientation (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat)
    hx, hy = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z)  # first column of R
    n = math.hypot(hx, hy)
    return (hx / n, hy / n) if n > 1e-9 else (1.0, 0.0)


class HeadTravel:
    """Cumulative driven distance of the head and cumulative commanded distance [m]."""

    def __init__(self) -> None:
        self.distance = 0.0
        self.commanded = 0.0
        self._last: np.ndarray | None = None
        self._pos = np.zeros(3)

    def start(self, reading: Reading) -> None:
        self.distance = 0.0
        self.commanded = 0.0
        hp = reading.head_position
        self._last = None if hp is None else np.array(hp, dtype=float)

    def update(self, reading: Reading, commanded_step: float) -> None:
        """Add one period: the reading after it and the distance commanded in it."""
        self.commanded += commanded_step
        hp = reading.head_position
        if hp is None:
            return
        if self._last is None:
            self._last = np.array(hp, dtype=float)
            return
        hx, hy = heading_from_quat(reading.imu_quat)
        self.distance += (hp[0] - self._last[0]) * hx + (hp[1] - self._last[1]) * hy
        self._last[:] = hp
