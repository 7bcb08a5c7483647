"""The onboard source takes back the travel odometry counted while a stuck body's wheels
spun: the position returns to the estimate at the time given, the σ widens by a
fraction of the distance undone, and driving goes on from there."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.knowledge.onboard import TRAVEL_HISTORY_S, UNDO_SIGMA_FRACTION, OnboardKnowledge
from tests.estimation.standin import Noise, StandIn, Straight

PERIOD = 0.05
V = 0.1


def _know(robot):
    si = StandIn(robot, Straight(robot, V), PERIOD, 0, Noise.perfect())
    know = OnboardKnowledge(robot, PERIOD, *si.truth(0))
    know.start(si.reading(0))
    return si, know


def test_undo_returns_the_position_to_the_estimate_then(robot):
    si, know = _know(robot)
    xs = {}
    for k in range(1, 81):
        b = know.update(k, si.reading(k))
        xs[k] = b.pose.position.copy()
    before = float(np.max(b.pose.position_sigma))
    d = know.undo_travel(60 * PERIOD)  # the wheels spun over the last second
    assert d[2] == 0.0  # the height is not odometry's to undo
    assert np.allclose(d[:2], xs[60][:2] - xs[80][:2], atol=1e-12)
    dist = math.hypot(d[0], d[1])
    assert dist == pytest.approx(V * 20 * PERIOD, rel=0.05)
    now = know.estimator.estimate()
    assert np.allclose(now.position[:2], xs[60][:2], atol=1e-12)
    assert float(np.max(now.position_sigma)) == pytest.approx(
        math.hypot(before, UNDO_SIGMA_FRACTION * dist), rel=1e-9
    )
    assert know.summary()["travel_undone_count"] == 1
    # driving goes on from the position put back
    b = know.update(81, si.reading(81))
    assert 0.0 < b.pose.position[0] - xs[60][0] < 2 * V * PERIOD


def test_undo_is_bounded_by_the_history_kept(robot):
    si, know = _know(robot)
    n = int(round(TRAVEL_HISTORY_S / PERIOD))
    for k in range(1, n + 40):
        b = know.update(k, si.reading(k))
    d = know.undo_travel(0.0)  # older than the history: clamped to the oldest kept
    assert math.hypot(d[0], d[1]) == pytest.approx(V * (n - 1) * PERIOD, rel=0.05)
    assert know.undo_travel(b.pose.time + 1.0)[:2] == pytest.approx([0.0, 0.0])


def test_undo_refuses_a_time_that_is_not_finite(robot):
    _, know = _know(robot)
    with pytest.raises(SnakeshapeError, match="finite time"):
        know.undo_travel(math.nan)
