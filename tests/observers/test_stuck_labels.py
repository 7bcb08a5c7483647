"""Stuck labels and the detector's figures against them, on constructed runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snakeshape.control.controller import Command, Mode
from snakeshape.loop import HeadCommand
from snakeshape.observers.stuck_labels import StuckEvaluation
from snakeshape.results import Event, EventKind

PERIOD = 0.05
SPEED = 0.08  # commanded head speed [m/s]
N_LINKS = 18


class Truth:
    """The twin's ground truth as the observer reads it: a head point and belly forces."""

    weight = 60.0

    def __init__(self) -> None:
        self.x = 0.0
        self.belly = np.zeros(N_LINKS)

    def com(self) -> np.ndarray:
        return np.zeros(3)

    def true_head_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([self.x, 0.0, 0.0]), np.eye(3)

    def joint_points(self) -> np.ndarray:
        return np.zeros((2 * N_LINKS + 1, 3))

    def obstacle_force(self) -> float:
        return float(self.belly.sum())

    def roll_angles(self) -> np.ndarray:
        return np.zeros(N_LINKS)

    def true_belly_forces(self) -> np.ndarray:
        return self.belly


class Driver:
    def __init__(self) -> None:
        self.events: list[Event] = []


CMD = Command(np.zeros(2 * N_LINKS - 1), np.zeros((N_LINKS // 2, 2)), Mode.SHAPE_SHIFT, None, 0.0)


def _run(stuck: list[bool], alarms: dict[int, bool] | None = None) -> StuckEvaluation:
    """Drive forward; in periods where ``stuck[k]`` the head stands on its belly (20 N on
    link 5), else it moves at the commanded speed. ``alarms``: period -> belly loaded."""
    alarms = alarms or {}
    truth, driver, ev = Truth(), Driver(), StuckEvaluation(PERIOD)
    ev.start(truth, None, None)  # type: ignore[arg-type]
    head = HeadCommand(v_c=SPEED)
    for k, s in enumerate(stuck):
        if not s:
            truth.x += SPEED * PERIOD
        truth.belly[:] = 0.0
        if s or alarms.get(k):
            truth.belly[4] = 20.0
        if k in alarms:
            driver.events.append(Event(k * PERIOD, EventKind.STUCK, "1-2"))
        ev.record(k, None, CMD, head, driver)  # type: ignore[arg-type]
    return ev


def test_a_stall_is_one_episode_and_an_alarm_in_it_detects_it():
    stuck = [False] * 40 + [True] * 40 + [False] * 40
    ev = _run(stuck, alarms={60: True})
    s = ev.summary()
    assert s["episodes"] == 1 and s["detected"] == 1
    assert s["alarms"] == 1 and s["true_alarms"] == 1
    assert s["recall"] == 1.0 and s["precision"] == 1.0
    start, end, delay = ev.episodes[0]
    # labelled once a window's progress is under a quarter of the commanded travel,
    # dated from that window's start: at most a quarter of its 9 steps (so 3 periods,
    # the 4th would be the stall's own first) before the stall
    assert (40 - 3) * PERIOD - 1e-9 <= start <= 40 * PERIOD
    assert end == pytest.approx(79 * PERIOD, abs=2 * PERIOD)
    assert delay == pytest.approx(60 * PERIOD - start, abs=1e-9)
    assert s["episodes_long"] == 1 and s["detected_long"] == 1


def test_a_one_period_break_in_a_stall_does_not_make_two_episodes():
    # the head creeps forward for one period in the middle of a 3 s stall
    stuck = [False] * 40 + [True] * 30 + [False] + [True] * 30 + [False] * 40
    s = _run(stuck).summary()
    assert s["episodes"] == 1 and s["detected"] == 0 and s["recall"] == 0.0


def test_two_stalls_apart_are_two_episodes():
    stuck = [False] * 40 + [True] * 30 + [False] * 40 + [True] * 12 + [False] * 40
    ev = _run(stuck, alarms={60: True})
    s = ev.summary()
    assert s["episodes"] == 2 and s["detected"] == 1 and s["recall"] == 0.5
    # the second lasts 12 periods, its label 3 fewer (the window fills): under a second
    assert s["episodes_long"] == 1 and s["detected_long"] == 1


def test_false_alarms_are_counted_and_split_by_the_belly():
    stuck = [False] * 120
    s = _run(stuck, alarms={30: False, 90: True}).summary()
    assert s["episodes"] == 0 and s["recall"] is None
    assert s["alarms"] == 2 and s["true_alarms"] == 0 and s["precision"] == 0.0
    assert s["false_alarms_belly_free"] == 1  # the other pressed on the belly


def test_an_alarm_within_the_grace_after_an_episode_detects_it():
    stuck = [False] * 40 + [True] * 30 + [False] * 60
    late = 70 + int(0.8 / PERIOD)  # 0.8 s after the stall ends (grace: 1 s)
    too_late = 70 + int(1.5 / PERIOD)
    s = _run(stuck, alarms={late: False, too_late: False}).summary()
    assert s["detected"] == 1 and s["true_alarms"] == 1 and s["alarms"] == 2
    assert math.isfinite(s["delays_s"][0])


def test_without_ground_truth_it_reports_nothing():
    ev = StuckEvaluation(PERIOD)
    ev.start(object(), None, None)  # type: ignore[arg-type]
    ev.record(0, None, CMD, HeadCommand(v_c=SPEED), Driver())  # type: ignore[arg-type]
    assert ev.summary() == {}
