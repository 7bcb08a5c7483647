"""A stuck report takes back the travel odometry counted while the wheels spun: over the
report's evidence, nothing before it."""

from __future__ import annotations

import numpy as np
import pytest

from snakeshape.autonomy.stuck import StuckReport
from snakeshape.drivers.field import AutonomySettings, FieldSupervisor
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.kinematics.robot import forward_kinematics, preset_robot
from snakeshape.knowledge.belief import Belief
from snakeshape.mapping.heightmap import FlatGround

ROBOT = preset_robot("t2-snake-3.1")
PERIOD = 0.05
BACK = np.array([-0.12, 0.01, 0.0])


class _Knows:
    """A knowledge source that records what it was asked to undo."""

    def __init__(self) -> None:
        self.asked: list[float] = []

    def undo_travel(self, since: float) -> np.ndarray:
        self.asked.append(since)
        return BACK.copy()


def _belief(x: float = 0.5) -> Belief:
    pose = PoseEstimate(0.0, np.array([x, 0.0, 0.06]), np.eye(3), np.full(3, 0.02), 0.0)
    body = forward_kinematics(ROBOT, np.zeros(2 * ROBOT.n_wheels - 1), pose.position)
    return Belief(pose, body, FlatGround(), "onboard")


def _sup(know, **kw) -> FieldSupervisor:
    return FieldSupervisor(ROBOT, know, AutonomySettings(**kw), PERIOD, goal_x=2.0)


def test_a_report_undoes_its_evidence_and_moves_the_belief():
    know = _Knows()
    sup = _sup(know)
    sup._blank_until = 100
    rep = StuckReport(20.0, (), 0.1, 0.5, False, 2.0)
    b = sup._undo_spin(20.0, rep, _belief())
    assert know.asked == [pytest.approx(18.0)]  # the report's own 2 s: long after the blank
    assert np.allclose(b.pose.position, [0.38, 0.01, 0.06])
    assert np.allclose(b.body.points - _belief().body.points, BACK)
    assert np.allclose(b.body.wheel_centres - _belief().body.wheel_centres, BACK)
    assert sup.belief is b


def test_a_report_after_a_blank_undoes_its_own_evidence_only():
    know = _Knows()
    sup = _sup(know)
    sup._blank_until = 340  # blanked from 15 s to 17 s (after a resume or no plan)
    rep = StuckReport(17.5, (), 0.3, float("nan"), False, 0.5)  # 0.5 s of evidence
    sup._undo_spin(17.5, rep, _belief())
    assert know.asked == [pytest.approx(17.0)]  # the blank saw nothing: it is not undone


def test_undo_can_be_switched_off_and_needs_a_source_that_can():
    know = _Knows()
    b = _belief()
    rep = StuckReport(20.0, (), 0.1, 0.5, False, 2.0)
    assert _sup(know, undo_travel_when_stuck=False)._undo_spin(20.0, rep, b) is b
    assert know.asked == []
    assert _sup(object())._undo_spin(20.0, rep, b) is b  # the oracle: nothing to undo
