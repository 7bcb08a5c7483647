import math
from dataclasses import replace

import numpy as np
import pytest

from snakeshape.autonomy.stuck import StuckDetector, StuckRule, head_roll, locate_stuck_points
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading


def _reading(belly=None, torques=0.0, t=0.0, sensors=True):
    """A reading; ``sensors=False``: a robot without belly sensors (belly_forces None)."""
    forces = None if not sensors else np.zeros(18) if belly is None else np.asarray(belly, float)
    return Reading(time=t, joint_angles=np.zeros(17), joint_speeds=np.zeros(17),
                   wheel_speeds=np.zeros((9, 2)), wheel_torques=np.full((9, 2), torques),
                   wheel_torque_limit=1.0, belly_forces=forces,
                   imu_acc=np.array([0.0, 0.0, 9.81]), imu_gyro=np.zeros(3),
                   joint_currents=np.zeros(17),
                   wheel_currents=np.full((9, 2), torques / 1.78))  # fmt: skip


def test_exp41_load_is_between_wheels_4_and_5():
    f = np.zeros(18)
    f[8], f[9] = 22.6, 21.9  # links 9 and 10 (the twin's reading of Exp. 4.1)
    (p,) = locate_stuck_points(f, 4.0)
    assert (p.front_wheel, p.rear_wheel, p.links) == (4, 5, (9, 10))
    assert p.force == pytest.approx(44.5)


def test_two_points_and_ordering():
    f = np.zeros(18)
    f[[4, 5]] = [10.0, 3.0]  # links 5-6 (link 6 below threshold)
    f[[13, 14]] = [8.0, 20.0]  # links 14-15
    pts = locate_stuck_points(f, 4.0)
    assert len(pts) == 2
    assert (pts[0].front_wheel, pts[0].rear_wheel) == (7, 8)  # link 15, strongest first
    assert (pts[1].front_wheel, pts[1].rear_wheel) == (2, 3)  # link 5


def test_detector_needs_no_progress_and_a_cause():
    det = StuckDetector(StuckRule(window=1.0), period=0.05)
    loaded = np.zeros(18)
    loaded[9] = 30.0
    out = None
    for k in range(25):  # commanded 0.05 m/s, the robot does not move, belly loaded
        out = det.update(0.0025 * k, 0.0, _reading(loaded, t=0.05 * k), 0.0)
    assert out is not None and out.points[0].front_wheel == 4 and out.progress_ratio == 0.0
    det.reset()
    for k in range(25):  # moving at the commanded speed: not stuck, whatever the load
        out = det.update(0.0025 * k, 0.0025 * k, _reading(loaded), 0.0)
    assert out is None
    det.reset()
    for k in range(25):  # not moving but nothing under the belly and no saturation
        out = det.update(0.0025 * k, 0.0, _reading(), 0.0)
    assert out is None
    det.reset()
    for k in range(25):  # not moving, wheels saturated: stuck with no located point
        out = det.update(0.0025 * k, 0.0, _reading(torques=1.0), 0.0)
    assert out is not None and out.points == () and out.saturation_fraction == 1.0


def test_tipped_over():
    q = (math.cos(0.6), math.sin(0.6), 0, 0)  # rolled by 1.2 rad
    assert head_roll(np.array(q)) == pytest.approx(1.2)
    back = (math.cos(1.5), math.sin(1.5), 0, 0)  # rolled by 3.0 rad: on its back
    assert head_roll(np.array(back)) == pytest.approx(3.0)  # asin would read 0.14
    assert head_roll(np.array((math.cos(-1.5), math.sin(-1.5), 0, 0))) == pytest.approx(-3.0)
    out = StuckDetector().update(0.0, 0.0, _reading(), head_roll(np.array(q)))
    assert out is not None and out.tipped_over


def test_bad_rule():
    with pytest.raises(SnakeshapeError):
        StuckRule(window=0.0)
    with pytest.raises(SnakeshapeError):
        StuckRule(progress_ratio=1.5)


def _stuck_initial_reports(belly_sensors: bool, loads: bool = False) -> tuple[list, Reading]:
    """The detector's reports over 3 s of pushing at the twin's Exp. 4.1 start, and the
    last reading; ``loads``: feed it the contact loads estimated from the servos."""
    from snakeshape.control.controller import SnakeController
    from snakeshape.estimation.loads import LoadEstimator
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.kinematics.robot import forward_kinematics
    from snakeshape.sim.twin import MujocoRobot

    sc = load_scenario("stuck-initial")
    robot = replace(sc.robot, belly_sensors=belly_sensors)
    tw = MujocoRobot(robot, sc.sim, sc.terrain, sc.head_position)
    tw.settle(1.0)
    ctl = SnakeController(robot)
    det = StuckDetector()
    est = LoadEstimator(robot, sc.loads)
    kt = sc.sensors.resolved().servo.joint_torque_constant
    x0 = tw.joint_points()[0, 0]
    reports = []
    for k in range(1, 61):
        cmd = ctl.step(tw.read().joint_angles, 0.05)
        tw.send(cmd.joint_targets, cmd.wheel_speeds)
        tw.advance()
        r = tw.read()
        roll = float(tw.roll_angles()[0])  # the detector's rule, fed the true pose here
        p, R = tw.true_head_pose()
        body = forward_kinematics(robot, r.joint_angles, p, R)
        est_loads = (
            est.estimate(body, r.joint_currents * kt, r.wheel_torques, sc.terrain)
            if loads
            else None
        )
        rep = det.update(0.0025 * k, tw.joint_points()[0, 0] - x0, r, roll, est_loads)
        if rep is not None:
            reports.append(rep)
    return reports, tw.read()


def test_detects_stuck_initial_in_the_twin():
    """Recorded signals: the twin's Exp. 4.1 start triggers the rule at the right place
    (a robot with belly sensors: the stuck point's location needs them)."""
    reports, _ = _stuck_initial_reports(True)
    assert reports and len(reports[-1].points) == 1
    assert (reports[-1].points[0].front_wheel, reports[-1].points[0].rear_wheel) == (4, 5)


def test_stuck_initial_without_belly_sensors_is_not_seen_by_the_rule():
    """The paper's robot (no belly sensors) on Exp. 4.1's box: the wheels spin freely
    (far below saturation), so the rule, left with no progress and saturation, reports
    nothing; the load shows in the servo currents instead (pitch joints 8 and 10, either
    side of the loaded links 9-10, carry the most)."""
    reports, r = _stuck_initial_reports(False)
    assert reports == [] and r.belly_forces is None
    assert float(np.max(np.abs(r.wheel_torques[:8]))) < 0.1 * r.wheel_torque_limit
    assert set(np.argsort(-np.abs(r.joint_currents))[:2]) == {7, 9}


def test_stuck_initial_without_belly_sensors_is_located_from_the_servos():
    """The same robot with the loads estimated from its servos' torques: high-centred
    within the share window, at the place the touch sensors would name (wheels 4-5),
    and the detector's score above its threshold."""
    reports, r = _stuck_initial_reports(False, loads=True)
    assert r.belly_forces is None and reports
    first = reports[0]
    pushed = first.time - 1.0  # the reading's clock includes the 1 s settle
    assert pushed <= StuckRule().share_window + 0.1 + 1e-9
    assert [(p.front_wheel, p.rear_wheel) for p in first.points] == [(4, 5)]


def test_locate_stuck_points_refuses_a_robot_without_belly_sensors():
    with pytest.raises(SnakeshapeError, match="belly forces"):
        locate_stuck_points(None, 4.0)  # type: ignore[arg-type]
    det = StuckDetector(period=0.05)
    det.update(0.0, 0.0, _reading(sensors=False), 0.0)
    out = None
    for k in range(1, 41):  # pushing, no progress, no saturation: no cause seen
        out = det.update(0.0025 * k, 0.0, _reading(sensors=False), 0.0) or out
    assert out is None


def test_sensed_share_reads_the_belly_sensors_instead_of_the_estimate():
    """``sensed_share``: the high-centring test takes the share of the weight the belly
    sensors measure (and skips the fit gate); the estimate alone saw no belly load.
    The wheels report odometry as if driving: the rule needs no lack of progress."""
    from snakeshape.estimation.loads import LoadEstimate

    # the estimate: the wheels carry all 60 N, a poor static fit
    est = LoadEstimate(np.zeros(18), np.full(10, 6.0), np.ones(10, bool), 1.0, 10.0)
    sensed = np.zeros(18)
    sensed[[9, 10]] = [25.0, 20.0]  # 45 N of 60 N under links 10-11: share 0.75
    rule = StuckRule(window=1.0, slip_ratio=0.0)
    outs = {}
    for flag in (False, True):
        det = StuckDetector(replace(rule, sensed_share=flag), period=0.05)
        out = None
        for k in range(12):  # commanded and "measured" alike (spinning wheels read as travel)
            out = det.update(0.005 * k, 0.005 * k, _reading(sensed, t=0.05 * k), 0.0, est)
            if out is not None:
                break
        outs[flag] = out
    assert outs[False] is None
    out = outs[True]
    assert out is not None and out.evidence == pytest.approx(rule.share_window)
    assert (out.points[0].front_wheel, out.points[0].rear_wheel) == (4, 5)  # link 10
    # without belly sensors the option has nothing to read: the estimate decides
    det = StuckDetector(replace(rule, sensed_share=True), period=0.05)
    for k in range(12):
        assert (
            det.update(0.005 * k, 0.005 * k, _reading(t=0.05 * k, sensors=False), 0.0, est) is None
        )


def test_progress_gate_needs_a_flow_sensor_that_tracks_and_no_progress():
    """``progress_gate``: a high-centred estimate is not reported while a tracking flow
    sensor's estimate shows the body moving; without flow, or standing, it is."""
    from snakeshape.estimation.loads import LoadEstimate
    from snakeshape.interface import FlowReading

    belly = np.zeros(18)
    belly[[9, 10]] = [25.0, 20.0]  # 45 of 60 N under links 10-11
    est = LoadEstimate(belly, np.full(10, 1.5), np.ones(10, bool), 1.0, 1.0)
    flow = (FlowReading(np.zeros(2), 100, 2, np.zeros(3), 0.0044, 0.05, 0.015, 0.035),)
    lost = (flow[0]._replace(quality=0),)
    rule = StuckRule(window=1.0, slip_ratio=0.0, progress_gate=True)

    def first(moving: bool, fl, gate: bool = True):
        det = StuckDetector(replace(rule, progress_gate=gate), period=0.05)
        for k in range(12):
            r = _reading(t=0.05 * k, sensors=False)._replace(flow=fl)
            out = det.update(0.005 * k, 0.005 * k if moving else 0.0, r, 0.0, est)
            if out is not None:
                return out
        return None

    assert first(moving=True, fl=flow) is None  # measured progress: not stuck
    assert first(moving=False, fl=flow) is not None  # measured standstill: stuck
    assert first(moving=True, fl=lost) is not None  # no tracking: counted travel, ignored
    assert first(moving=True, fl=None) is not None  # no flow sensors at all
    assert first(moving=True, fl=flow, gate=False) is not None  # the default: no gate


def _dwell_run(rule: StuckRule, contact, speed: float = 0.05, steps: int = 80, sensors=True,
               loads=None):  # fmt: skip
    """Feed a detector: the wheels' odometry reads ``speed`` (as commanded) while the belly
    load sits where ``contact(k, travel)`` puts it (a link number, or None)."""
    det = StuckDetector(rule, period=0.05)
    reports = []
    for k in range(steps):
        x = speed * 0.05 * k
        f = np.zeros(18)
        link = contact(k, x)
        if link is not None:
            f[link - 1] = 20.0
        r = _reading(f, t=0.05 * k, sensors=sensors)
        est = loads(f) if loads is not None else None
        out = det.update(x, x, r, 0.0, est)
        if out is not None:
            reports.append((k, out))
    return reports


def test_contact_dwell_reads_a_contact_that_stays_put_as_spin():
    """Rule 5: odometry says 0.05 m/s; a contact that stays on link 10 says the body did
    not move over the obstacle (reported once the travel reaches the dwell, its span the
    evidence); a contact that slides back one link per link length of travel, no
    contact, or the rule off: no report."""
    rule = StuckRule(window=1.0, contact_dwell=0.15)
    reps = _dwell_run(rule, lambda k, x: 10, steps=130)
    assert reps, "a contact that stays put while the odometry counts travel"
    k, out = reps[0]
    assert 0.15 <= 0.05 * 0.05 * k < 0.15 + 0.01  # at the dwell distance, not before
    assert out.evidence == pytest.approx(0.05 * k, abs=1e-9)
    assert (out.points[0].front_wheel, out.points[0].rear_wheel) == (4, 5)
    assert not out.tipped_over and out.progress_ratio == pytest.approx(1.0)
    assert len(reps) == 2 and reps[1][0] - k >= 60  # one report per dwell, then a new dwell
    l = 0.0905
    assert _dwell_run(rule, lambda k, x: 8 + int(x / l)) == []  # slides back: moving
    assert _dwell_run(rule, lambda k, x: None) == []
    assert _dwell_run(replace(rule, contact_dwell=0.0), lambda k, x: 10) == []
    # standing still (no travel counted) is the no-progress rule's case, not this one's
    det = StuckDetector(replace(rule, belly_force=1e3), period=0.05)  # rules 1-2 blind
    for k in range(80):
        f = np.zeros(18)
        f[9] = 20.0
        assert det.update(0.0025 * k, 0.0, _reading(f, t=0.05 * k), 0.0) is None


def test_contact_dwell_needs_belly_sensors():
    """Estimated loads do not feed rule 5: a phantom load that rides with its link on
    flat ground must not read as spin (rule 4, high-centring, reads the estimate)."""
    from snakeshape.estimation.loads import LoadEstimate

    rule = StuckRule(window=1.0, contact_dwell=0.15, belly_share=1.0)  # rule 4 silent

    def est(f):  # the servos' estimate: a load that stays on link 12
        return LoadEstimate(f, np.full(10, 4.0), np.ones(10, bool), 1.0, 1.0)

    assert _dwell_run(rule, lambda k, x: 12, sensors=False, loads=est) == []
    assert _dwell_run(rule, lambda k, x: 12, sensors=False) == []
    assert _dwell_run(rule, lambda k, x: 12, loads=est)  # the belly sensors feel it


def test_contact_dwell_must_be_finite_and_not_negative():
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(SnakeshapeError, match="contact_dwell"):
            StuckRule(contact_dwell=bad)
