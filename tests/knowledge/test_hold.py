"""The onboard source's position hold: local control adds a bounded σ once, righting a
σ that grows with time; the position stays while held and moves again after."""

from __future__ import annotations

import math

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.knowledge.onboard import LOCAL_HOLD_SIGMA, OnboardKnowledge
from tests.estimation.standin import Noise, StandIn, Straight

PERIOD = 0.05
V = 0.1  # the wheels roll at this speed all along: odometry would count it


def _drive(robot, hold, steps=300, start=40, stop=240):
    """Drive straight; hold the position for ``hold`` from ``start`` to ``stop``."""
    si = StandIn(robot, Straight(robot, V), PERIOD, 0, Noise.perfect())
    know = OnboardKnowledge(robot, PERIOD, *si.truth(0))
    know.start(si.reading(0))
    xs, sig = [], []
    for k in range(1, steps):
        if k == start:
            know.suspend_odometry(True, hold)
        if k == stop:
            know.suspend_odometry(False, hold)
        b = know.update(k, si.reading(k))
        xs.append(float(b.pose.position[0]))
        sig.append(float(np.max(b.pose.position_sigma)))
    return np.array(xs), np.array(sig)


def test_local_control_holds_the_position_with_a_bounded_sigma(robot):
    x, s = _drive(robot, "local")
    held = slice(40, 238)  # updates 41..238 (index k - 1)
    assert np.ptp(x[held]) < 1e-12  # the head stays: no invented travel
    before = s[38]
    # σ rises once, in quadrature, and stays for the whole 10 s hold
    assert s[39] == pytest.approx(math.hypot(before, LOCAL_HOLD_SIGMA), rel=1e-9)
    assert np.ptp(s[held]) < 1e-12
    assert x[-1] - x[238] > 0.5 * V * 60 * PERIOD  # driving again after the hold


def test_righting_lets_the_sigma_grow_with_the_time_held(robot):
    x, s = _drive(robot, "righting")
    held = slice(40, 238)
    assert np.ptp(x[held]) < 1e-12
    growth = np.diff(s[held])
    assert np.allclose(growth, 0.015 * PERIOD, rtol=1e-6)  # 0.015 m/s, as measured
    assert s[237] > math.hypot(s[38], LOCAL_HOLD_SIGMA)  # 10 s of righting: more than local


def test_an_unknown_motion_is_refused(robot):
    si = StandIn(robot, Straight(robot, V), PERIOD, 0, Noise.perfect())
    know = OnboardKnowledge(robot, PERIOD, *si.truth(0))
    with pytest.raises(SnakeshapeError, match="motion must be one of"):
        know.suspend_odometry(True, "driving")
