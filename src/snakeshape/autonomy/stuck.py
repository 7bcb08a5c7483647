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

**From the servos' torques**: with the contact loads the robot estimates from them
(:mod:`snakeshape.estimation.loads`, a :class:`~snakeshape.estimation.loads.LoadEstimate`
per period; every field run's belief has them), the rule also reads:

4. **High-centred**: over the last ``share_window`` seconds with the head commanded
   forward, the median share of the supported weight that
   the links' undersides carry is at least ``belly_share`` (the detector's
   :attr:`StuckDetector.statistic`), the grounded wheels push at ``slip_ratio`` or more
   of their friction limit (median traction ratio: they slip, or hang in the air) and
   the statics fit the torques (median residual at most ``fit_residual``: a robot
   at rest on its belly, not one in motion). Then the wheels carry too little of the
   robot to push it off its belly, whatever the odometry says (spinning wheels read
   as travel); the stuck points are the clusters of links whose force is above
   ``belly_force``: measured by belly sensors where the robot has them (the
   paper's "identify the stuck part by installing sensors"), else the window-mean
   estimated force; belly sensors that feel no load there overrule the estimate (no
   report). Belly sensors alone cannot tell spinning wheels from progress (odometry
   counts the spin); the loads can. With ``sensed_share`` (off by default; measured in
   docs/stuck-detection.md, "0.12") a robot with belly sensors takes the share from
   them (their total over the weight the loads carry) and skips the fit gate. With
   ``progress_gate`` (off by default; "0.14" there) a robot whose optical flow sensor
   tracks in the period (its progress measured, not counted from the wheels) is not
   reported while the estimated travel over the window reaches ``progress_ratio``.

5. **Contact dwell** (belly sensors only; ``contact_dwell`` > 0, 0.15 m by default,
   measured in docs/stuck-detection.md, "0.15"): the front-most link whose belly
   sensor reads more than ``belly_force`` stays the same link while the estimated
   travel and the commanded travel both grow by ``contact_dwell`` m. Over a static
   obstacle, moving on by that much would have slid the contact back along the belly;
   a contact that stays put says the travel was the wheels' spin, whatever the
   odometry counts. The report's evidence is the dwell's span (the supervisor takes
   that travel back). Estimated loads do not feed it: an estimate's bias rides with
   its link as the body drives (a phantom load on flat ground would read as spin).

Without loads, the rule is 1-3 and 5; without belly sensors there, the wheels'
saturation alone (a stall against a wall) and a report carries no stuck points
(stuck, location unknown).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.estimation.loads import LoadEstimate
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
    belly_share: float = 0.6
    share_window: float = 0.5
    slip_ratio: float = 0.5
    fit_residual: float = 3.0
    #: with belly sensors, the high-centring test reads the share they measure (their
    #: total over the weight the loads carry) instead of the estimate, and skips the
    #: fit gate (a measured force needs no static fit)
    sensed_share: bool = False
    #: while an optical flow sensor tracks (its progress is measured, not counted from
    #: the wheels), the high-centring test also needs no progress over its window
    #: (ratio below ``progress_ratio``); off by default, measured in
    #: docs/stuck-detection.md, "0.14"
    progress_gate: bool = False
    #: [m] the contact dwell (rule 5, belly sensors only): the front-most loaded link
    #: unchanged while the estimated travel grows by this much reads as spin (0: off)
    contact_dwell: float = 0.15

    def __post_init__(self) -> None:
        for f in ("window", "progress_ratio", "belly_force", "saturation_level",
                  "saturation_fraction", "max_roll", "belly_share", "share_window",
                  "fit_residual"):  # fmt: skip
            require_positive(f, getattr(self, f))
        if self.progress_ratio >= 1.0 or self.saturation_level > 1.0 or self.belly_share > 1.0:
            raise SnakeshapeError(
                "progress_ratio must be < 1, saturation_level ≤ 1 and belly_share ≤ 1"
            )
        require_finite("contact_dwell", self.contact_dwell)
        if self.contact_dwell < 0.0:
            raise SnakeshapeError(f"contact_dwell must be ≥ 0 m, got {self.contact_dwell}")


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
    evidence: float = 0.0  # the span of readings the report rests on [s]

    @property
    def multiple(self) -> bool:
        return len(self.points) > 1


def _flow_tracks(reading: Reading) -> bool:
    """Whether an optical flow sensor tracked in this reading's period."""
    return any(f.quality > 0 for f in reading.flow or ())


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
        self._ns = max(1, int(round(self.rule.share_window / self.period)))
        self._cmd: deque[float] = deque(maxlen=max(n, self._ns + 1))
        self._meas: deque[float] = deque(maxlen=max(n, self._ns + 1))
        self._share = np.full(self._ns, np.nan)  # ring buffers of the estimated loads
        self._slip = np.zeros(self._ns)
        self._res = np.zeros(self._ns)
        self._belly: np.ndarray | None = None
        self._k = 0  # loads seen since the last reset
        # rule 5: the front-most loaded link and the time, estimated and commanded travel
        # at which it became the front-most (-1: no loaded link)
        self._dwell_link = -1
        self._dwell_from = (0.0, 0.0, 0.0)
        # links loaded now (no per-period allocation)
        self._dwell_mask: np.ndarray = np.zeros(0, dtype=bool)
        # the rule's score (estimated loads): the window's median belly share where the
        # slip and fit conditions hold, 0 where they do not, NaN before a full window
        self.statistic = math.nan

    def reset(self) -> None:
        """Forget the window (after a recovery or a mode switch)."""
        self._cmd.clear()
        self._meas.clear()
        self._share[:] = np.nan
        self._k = 0
        self.statistic = math.nan
        self._dwell_link = -1

    def _dwell(self, commanded: float, measured: float, reading: Reading) -> StuckReport | None:
        """Rule 5: the front-most loaded link has not moved while the travel grew."""
        r = self.rule
        if r.contact_dwell <= 0.0:
            return None
        sensed = reading.belly_forces
        if sensed is None:  # an estimated load's bias rides with its link: no evidence
            return None
        forces = np.asarray(sensed, dtype=float)
        if self._dwell_mask.shape != forces.shape:
            self._dwell_mask = np.zeros(forces.shape, dtype=bool)
        loaded = np.greater(forces, r.belly_force, out=self._dwell_mask)
        front = int(np.argmax(loaded)) if loaded.any() else -1
        if front < 0 or front != self._dwell_link:
            self._dwell_link = front
            self._dwell_from = (reading.time, commanded, measured)
            return None
        t0, c0, m0 = self._dwell_from
        if commanded - c0 < r.contact_dwell or measured - m0 < r.contact_dwell:
            return None
        self._dwell_link = -1  # one report per dwell
        points = locate_stuck_points(forces, r.belly_force)
        ratio = (measured - m0) / (commanded - c0)
        return StuckReport(reading.time, points, float(ratio), math.nan, False, reading.time - t0)

    def _track_loads(self, loads: LoadEstimate, sensed: np.ndarray | None = None) -> None:
        if self._belly is None:
            self._belly = np.zeros((self._ns, len(loads.belly)))
        i = self._k % self._ns
        r = self.rule
        measured = r.sensed_share and sensed is not None
        if measured:
            assert sensed is not None
            weight = loads.belly_load + float(np.sum(loads.wheels))
            self._share[i] = float(np.sum(sensed)) / weight if weight > 1e-9 else math.nan
        else:
            self._share[i] = loads.belly_share
        tr = loads.traction_ratio
        self._slip[i] = tr if math.isfinite(tr) else 1.0  # no wheel carries load: no grip
        self._res[i] = loads.residual
        self._belly[i] = loads.belly
        self._k += 1
        full = self._k >= self._ns and not np.isnan(self._share).any()
        slips = float(np.median(self._slip)) >= r.slip_ratio
        fits = measured or float(np.median(self._res)) <= r.fit_residual
        # the rule's score: the belly share where the other two conditions hold, else 0
        self.statistic = (
            (float(np.median(self._share)) if slips and fits else 0.0) if full else (math.nan)
        )

    def update(
        self,
        commanded: float,
        measured: float,
        reading: Reading,
        roll: float,
        loads: LoadEstimate | None = None,
    ) -> StuckReport | None:
        """Feed cumulative commanded and measured (estimated) travel [m], the head's
        estimated roll [rad] and the period's estimated contact loads (None: rules 1-3
        and 5 only); returns a report when stuck (see module doc)."""
        rep = self._rules(commanded, measured, reading, roll, loads)
        dwell = self._dwell(commanded, measured, reading)
        return rep if rep is not None else dwell

    def _rules(
        self,
        commanded: float,
        measured: float,
        reading: Reading,
        roll: float,
        loads: LoadEstimate | None,
    ) -> StuckReport | None:
        """Rules 1-4 (see module doc)."""
        r = self.rule
        self._cmd.append(commanded)
        self._meas.append(measured)
        estimated = loads is not None
        if loads is not None:
            self._track_loads(loads, reading.belly_forces)
        if abs(roll) > r.max_roll:
            return StuckReport(reading.time, (), 0.0, 0.0, True)
        ns = self._ns + 1  # share_window's periods of travel: one more sample
        if (
            estimated
            and self.statistic >= r.belly_share
            and len(self._cmd) >= ns
            and self._cmd[-1] - self._cmd[-ns] > 1e-6
        ):
            assert self._belly is not None
            dm = self._meas[-1] - self._meas[-ns]
            ratio = dm / (self._cmd[-1] - self._cmd[-ns])
            moving = r.progress_gate and ratio >= r.progress_ratio and _flow_tracks(reading)
            sensed = reading.belly_forces
            forces = np.mean(self._belly, axis=0) if sensed is None else np.asarray(sensed)
            points = locate_stuck_points(forces, r.belly_force)
            if not moving and (points or sensed is None):  # belly sensors that feel
                # nothing overrule it
                return StuckReport(
                    reading.time, points, float(ratio), math.nan, False, r.share_window
                )
        if len(self._cmd) < self._n:
            return None
        dc = self._cmd[-1] - self._cmd[-self._n]
        if dc <= 1e-6:
            return None
        ratio = (self._meas[-1] - self._meas[-self._n]) / dc
        if ratio >= r.progress_ratio:
            return None
        tq = np.abs(np.asarray(reading.wheel_torques)) / max(reading.wheel_torque_limit, 1e-9)
        sat = float(np.mean(tq >= r.saturation_level))
        belly = reading.belly_forces
        # without belly sensors: the wheels' saturation alone, no location
        points = () if belly is None else locate_stuck_points(belly, r.belly_force)
        if not points and sat < r.saturation_fraction:
            return None
        return StuckReport(reading.time, points, float(ratio), sat, False, r.window)
