"""Stuck labels from ground truth, and the stuck detector measured against them.

An observer for evaluation only (it reads the twin's ground truth; no decision
sees it). Per control period:

* **Label.** The robot is *stuck* when the undersides of its links press on the
  terrain with more than ``label_force`` N in all (the twin's belly touch sensors,
  which every twin has whether or not the robot reads them) while, over the last
  ``window`` s of shape shift with the head commanded forward, the true head point
  advanced less than ``progress_ratio`` of the commanded travel; it has been stuck
  since the start of that window (an episode starts there, not before the drive).
  Periods outside shape shift (recovery, righting) are not labelled.
* **Alarms.** The driver's ``stuck`` events (its detector's reports).
* **Episodes.** Maximal runs of labelled periods; a run whose window reaches back
  to the previous episode (starts at most one period after its end: a brief break in
  the label) continues it. An alarm inside an episode, or at most ``grace`` s after
  its end, detects it (delay: from the episode's start); every other alarm is
  false. Recall: detected episodes / episodes; precision: true alarms / alarms.
* **Breakdown.** Episodes lasting at least ``grace`` s (``episodes_long``, of them
  ``detected_long``), and false alarms raised while nothing pressed on the belly
  (``false_alarms_belly_free``): what the figures above are made of.
* **Location.** At a true alarm, the error in links between each true contact
  cluster (links pressing with more than ``label_force`` N) and the nearest link the
  detector reported, over the clusters.
* **ROC data.** The detector's per-period statistic (``driver.detector.statistic``,
  when it has one) is counted into fixed bins, separately for labelled and
  unlabelled shape-shift periods, so that studies can add trials and draw the ROC
  over the threshold.

Memory is bounded: the window, the episode list (one entry per episode) and the bins.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from snakeshape.control.controller import Command, Mode, SnakeController
from snakeshape.interface import GroundTruth, Reading, RobotInterface
from snakeshape.loop import Driver, HeadCommand

#: Bin edges of the detector statistic (a share of the robot's weight: 0 .. 1.2).
ROC_BINS = np.linspace(0.0, 1.2, 61)


class StuckEvaluation:
    """Labels, alarms, episodes and detector figures of a field run (``summary()``).

    Args:
        period: control period [s].
        label_force: belly force (sum over links) of a stuck state [N].
        window: progress window [s].
        progress_ratio: true / commanded travel below which the head makes no progress.
        grace: an alarm this long after an episode still detects it [s].
    """

    def __init__(
        self,
        period: float,
        label_force: float = 4.0,
        window: float = 0.5,
        progress_ratio: float = 0.25,
        grace: float = 1.0,
    ):
        self.period = float(period)
        self.label_force = float(label_force)
        self.progress_ratio = float(progress_ratio)
        self.grace = float(grace)
        n = max(2, int(round(window / self.period)))
        self._x: deque[float] = deque(maxlen=n)
        self._c: deque[float] = deque(maxlen=n)
        self._truth: GroundTruth | None = None
        self._cmd = 0.0
        self.labelled = 0  # periods
        self.periods = 0  # shape-shift periods looked at
        self.episodes: list[list[float]] = []  # [start, end, delay or NaN]
        self._open = False
        self.alarms: list[tuple[float, bool]] = []  # (t, true)
        self.false_belly_free = 0  # false alarms with nothing pressing on the belly
        self.location_errors: list[int] = []
        self._n_events = 0
        self._pos = np.zeros(len(ROC_BINS) - 1, dtype=int)
        self._neg = np.zeros(len(ROC_BINS) - 1, dtype=int)

    # -- observer protocol
    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        self._truth = robot if isinstance(robot, GroundTruth) else None

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        truth = self._truth
        if truth is None:
            return
        t = k * self.period
        belly = np.asarray(truth.true_belly_forces(), dtype=float)
        driving = cmd.mode == Mode.SHAPE_SHIFT
        self._cmd += max(head.v_c, 0.0) * self.period
        if not driving or head.v_c <= 0.0:
            self._x.clear()
            self._c.clear()
            self._open = False
        else:
            p, _ = truth.true_head_pose()
            self._x.append(float(p[0]))
            self._c.append(self._cmd)
            self.periods += 1
            self._label(t, belly, driver)
        self._alarms(t, belly, driver)

    def _label(self, t: float, belly: np.ndarray, driver: Driver) -> None:
        full = len(self._x) == self._x.maxlen
        commanded = self._c[-1] - self._c[0] if full else 0.0
        moved = self._x[-1] - self._x[0] if full else math.inf
        stuck = (
            full
            and float(np.sum(belly)) > self.label_force
            and commanded > 1e-6
            and moved < self.progress_ratio * commanded
        )
        stat = _statistic(driver)
        if full and math.isfinite(stat):
            i = int(
                np.clip(np.searchsorted(ROC_BINS, stat, side="right") - 1, 0, len(self._pos) - 1)
            )
            (self._pos if stuck else self._neg)[i] += 1
        if stuck:
            self.labelled += 1
            if not self._open:
                start = t - (len(self._x) - 1) * self.period  # stuck since the window began
                # a window that reaches back to the last episode continues it
                if not self.episodes or start > self.episodes[-1][1] + self.period + 1e-9:
                    self.episodes.append([start, t, math.nan])
                self._open = True
            self.episodes[-1][1] = t
        else:
            self._open = False

    def _alarms(self, t: float, belly: np.ndarray, driver: Driver) -> None:
        events = getattr(driver, "events", None)
        if not isinstance(events, list):
            return
        if len(events) < self._n_events:
            self._n_events = 0
        for e in events[self._n_events :]:
            if getattr(getattr(e, "kind", None), "value", None) != "stuck":
                continue
            ep = self._episode_at(float(e.t))
            self.alarms.append((float(e.t), ep is not None))
            if ep is None:
                self.false_belly_free += int(float(np.sum(belly)) <= self.label_force)
                continue
            if math.isnan(ep[2]):
                ep[2] = max(0.0, float(e.t) - ep[0])
            err = _location_error(belly, self.label_force, _reported_links(driver))
            if err is not None:
                self.location_errors.append(err)
        self._n_events = len(events)

    def _episode_at(self, t: float) -> list[float] | None:
        for ep in reversed(self.episodes):
            if ep[0] - 1e-9 <= t <= ep[1] + self.grace + 1e-9:
                return ep
        return None

    def close(self, error: str | None) -> None:
        pass

    # -- results
    def summary(self) -> dict[str, Any]:
        """Figures for ``metrics.json`` (``stuck_detection``)."""
        if self._truth is None:
            return {}
        delays = [ep[2] for ep in self.episodes if not math.isnan(ep[2])]
        n_true = sum(1 for _, ok in self.alarms if ok)
        long = [ep for ep in self.episodes if ep[1] - ep[0] >= self.grace - 1e-9]
        return {
            "episodes": len(self.episodes),
            "detected": len(delays),
            "alarms": len(self.alarms),
            "true_alarms": n_true,
            "recall": len(delays) / len(self.episodes) if self.episodes else None,
            "precision": n_true / len(self.alarms) if self.alarms else None,
            "delays_s": [round(d, 3) for d in delays],
            "episodes_long": len(long),
            "detected_long": sum(1 for ep in long if not math.isnan(ep[2])),
            "false_alarms_belly_free": self.false_belly_free,
            "location_errors_links": list(self.location_errors),
            "labelled_periods": self.labelled,
            "periods": self.periods,
            "roc": {
                "bins": ROC_BINS.round(4).tolist(),
                "pos": self._pos.tolist(),
                "neg": self._neg.tolist(),
            },
        }


def _statistic(driver: Driver) -> float:
    det = getattr(driver, "detector", None)
    v = getattr(det, "statistic", math.nan)
    return float(v) if isinstance(v, int | float) else math.nan


def _reported_links(driver: Driver) -> tuple[int, ...]:
    """Links of the points in the driver's newest episode report (empty: unknown)."""
    eps = getattr(driver, "episodes", None)
    if not eps:
        return ()
    rep = getattr(eps[-1], "report", None)
    return tuple(k for p in getattr(rep, "points", ()) for k in p.links)


def _location_error(belly: np.ndarray, force: float, reported: tuple[int, ...]) -> int | None:
    """The largest, over true contact clusters, of the distance in links to the nearest
    reported link; None when nothing was reported or nothing truly presses."""
    loaded = np.flatnonzero(belly > force) + 1
    if not reported or len(loaded) == 0:
        return None
    clusters: list[list[int]] = []
    for k in loaded.tolist():
        if clusters and k == clusters[-1][-1] + 1:
            clusters[-1].append(k)
        else:
            clusters.append([k])
    rep = np.array(reported)
    return max(int(min(np.min(np.abs(rep - k)) for k in c)) for c in clusters)
