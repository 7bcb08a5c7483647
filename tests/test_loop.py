"""The one loop drives a robot that is not MuJoCo: scripted phases and the field supervisor."""

import math
from dataclasses import replace

import numpy as np

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.drivers.field import FieldSupervisor, State
from snakeshape.drivers.scripted import ScriptedDriver, ScriptedPhase
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.interface import GroundTruth, Reading, RobotInterface, validate_command
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import preset_robot
from snakeshape.knowledge.belief import Belief, KnowledgeSource, place_body
from snakeshape.knowledge.onboard import OnboardKnowledge
from snakeshape.loop import HeadCommand, run_loop
from snakeshape.mapping.heightmap import FlatGround
from snakeshape.observers.log import MemoryLog
from snakeshape.results import EventKind

ROBOT = preset_robot("t2-snake-3.1")


class KinematicRobot:
    """Servos reach their targets in one period; the head rolls forward at the speed of
    the first wheel pair along x. ``stuck_until_arch``: a load under link 9 holds the
    robot until the pitch joints around it have lifted it (an arch of ≥ 0.3 rad); the
    wheels then stall (no speed, full torque). Its IMU reads gravity and no rotation;
    ``belly_sensors``: whether its readings carry belly forces (the preset has none)."""

    def __init__(self, period=0.05, stuck_until_arch=False, belly_sensors=False):
        self.robot, self.period = replace(ROBOT, belly_sensors=belly_sensors), period
        self.q = np.zeros(ROBOT.n_joints)
        self._target = self.q.copy()
        self._wheels = np.zeros((ROBOT.n_wheels, 2))
        self.head = np.array([0.0, 0.0, 0.05])
        self.k = 0
        self.stuck = stuck_until_arch
        self.sent = []

    def read(self) -> Reading:
        n = ROBOT.n_wheels
        belly = np.zeros(2 * n)
        torques = np.zeros((n, 2))
        wheels = self._wheels.copy()
        if self.stuck:
            belly[8] = 40.0
            torques[:] = 1.0
            wheels[:] = 0.0
        return Reading(
            time=self.k * self.period, joint_angles=self.q.copy(),
            joint_speeds=np.zeros_like(self.q), wheel_speeds=wheels, wheel_torques=torques,
            wheel_torque_limit=1.0, belly_forces=belly if self.robot.belly_sensors else None,
            imu_acc=np.array([0.0, 0.0, 9.81]),
            imu_gyro=np.zeros(3), joint_currents=np.zeros_like(self.q),
            wheel_currents=torques / 1.78,
        )  # fmt: skip

    def send(self, joint_targets, wheel_speeds):
        self._target, self._wheels = validate_command(ROBOT, joint_targets, wheel_speeds)
        self.sent.append(self._target.copy())

    def advance(self):
        self.q = self._target.copy()
        if self.stuck and np.max(np.abs(self.q[[7, 9]])) > 0.3:
            self.stuck = False  # the arch lifted link 9 off its load
        if not self.stuck:
            self.head[0] += self.period * ROBOT.wheel_radius * float(np.mean(self._wheels[0]))
        self.k += 1


class StandInKnowledge:
    """A knowledge source for the stand-in: its own head pose on flat ground (a test double)."""

    mode = "oracle"

    def __init__(self, robot: KinematicRobot):
        self.robot = robot

    def start(self, reading: Reading) -> Belief:
        return self.update(0, reading)

    def update(self, k: int, reading: Reading) -> Belief:
        pose = PoseEstimate(reading.time, self.robot.head.copy(), np.eye(3), np.zeros(3), 0.0)
        return Belief(pose, place_body(ROBOT, reading, pose), FlatGround(), self.mode)

    def summary(self) -> dict[str, object]:
        return {"mode": self.mode}


def test_blind_odometry_follows_a_straight_drive():
    """The onboard source (blind: no range sensor) on the stand-in driving straight."""
    robot = KinematicRobot()
    know = OnboardKnowledge(ROBOT, robot.period, robot.head.copy(), np.eye(3))
    ctl = SnakeController(ROBOT, robot.period)
    driver = ScriptedDriver([ScriptedPhase("drive", "shape_shift", 200, HeadCommand(0.05))])
    r = robot.read()
    know.start(r)
    for k in range(200):
        cmd = ctl.step(r.joint_angles, 0.05)
        robot.send(cmd.joint_targets, cmd.wheel_speeds)
        robot.advance()
        r = robot.read()
        b = know.update(k + 1, r)
    assert isinstance(know, KnowledgeSource) and driver.total_steps == 200
    # 0.5 m driven; the estimate is within 1 % of it (the first period counts half)
    assert abs(b.pose.position[0] - robot.head[0]) < 5e-3
    assert abs(b.pose.position[1]) < 5e-3


def test_kinematic_robot_is_a_robot_but_has_no_ground_truth():
    r = KinematicRobot()
    assert isinstance(r, RobotInterface) and not isinstance(r, GroundTruth)


def test_scripted_phases_through_the_loop():
    robot = KinematicRobot()
    ctl = SnakeController(ROBOT, robot.period)
    part = DeformingPart(ROBOT, 3, 7)
    driver = ScriptedDriver([
        ScriptedPhase("drive", "shape_shift", 40, HeadCommand(0.05)),
        ScriptedPhase("lift", "local", 100, part=part, local=LocalSettings()),
        ScriptedPhase("resume", "shape_shift", 60, HeadCommand(0.05)),
    ])  # fmt: skip
    log = MemoryLog(ROBOT, driver.total_steps + 1)
    summary = run_loop(robot, ctl, driver, [log], driver.total_steps + 1)
    assert summary.steps == driver.total_steps == log.n == 200
    modes = log.modes
    assert np.all(modes[:40] == 0) and np.all(modes[40:140] == 1) and np.all(modes[140:] == 0)
    np.testing.assert_allclose(log.column("t"), 0.05 * np.arange(1, 201), atol=1e-12)
    # the head moved at the commanded pace while shape shift ran (measured by the log's own
    # wheel odometry: the robot has no ground truth; it averages each period's end speeds,
    # so the first period counts half: 0.05 m/s × 0.025 s = 1.25 mm short)
    drive = log.column("head_distance_m")
    assert abs(drive[39] - (40 * 0.05 * 0.05 - 0.00125)) < 2e-4
    assert ctl.mode == Mode.SHAPE_SHIFT
    for q in robot.sent:
        assert np.all(np.isfinite(q)) and np.all(np.abs(q) <= ROBOT.joint_limits + 1e-12)
    # ground-truth columns stay empty on a robot without ground truth
    assert np.all(np.isnan(log.column("com_x")))


def test_field_supervisor_recovers_a_kinematic_robot():
    """Stuck (no progress, load under link 9) → plan → local control → resume → crossed."""
    robot = KinematicRobot(stuck_until_arch=True, belly_sensors=True)
    settings = AutonomySettings(method="auto", time_limit=120.0, local_duration=12.0)
    # the stand-in's head moves by a rule no estimator models, so it tells its pose itself
    sup = FieldSupervisor(ROBOT, StandInKnowledge(robot), settings, robot.period, goal_x=1.7)
    ctl = SnakeController(ROBOT, robot.period)
    log = MemoryLog(ROBOT, sup.max_steps + 1)
    run_loop(robot, ctl, sup, [log], sup.max_steps + 1)
    kinds = [e.kind for e in sup.events]
    assert kinds[:3] == [EventKind.STUCK, EventKind.RECOVER, EventKind.RESUME], kinds
    assert kinds[-1] == EventKind.CROSSED and sup.state == State.DONE
    assert sup.outcome is not None and sup.outcome.value == "crossed"
    p = sup.episodes[0].report.points[0]
    assert (p.front_wheel, p.rear_wheel) == (4, 5)  # link 9: between wheels 4 and 5
    assert math.isfinite(log.column("d_c_m")[log.modes == 1].max())


def test_without_belly_sensors_stuck_is_seen_but_not_located():
    """The same stall on a robot without belly sensors: the saturated wheels make it a
    stuck state, with no location, so no plan; the log's belly columns are NaN (no
    reading, no ground truth), the servo currents are logged."""
    robot = KinematicRobot(stuck_until_arch=True)
    settings = AutonomySettings(method="auto", time_limit=8.0, local_duration=12.0)
    sup = FieldSupervisor(robot.robot, StandInKnowledge(robot), settings, robot.period,
                          goal_x=1.7)  # fmt: skip
    ctl = SnakeController(robot.robot, robot.period)
    log = MemoryLog(robot.robot, sup.max_steps + 1)
    run_loop(robot, ctl, sup, [log], sup.max_steps + 1)
    stuck = [e for e in sup.events if e.kind == EventKind.STUCK]
    assert stuck and all(e.detail == "location unknown" for e in stuck)
    assert EventKind.NO_PLAN in [e.kind for e in sup.events]
    assert EventKind.RECOVER not in [e.kind for e in sup.events]
    assert all(e.report.points == () and e.plan is None for e in sup.episodes)
    assert sup.outcome is not None and sup.outcome.value == "failed"
    assert np.all(np.isnan(log.column("belly_force_N"))) and np.all(np.isnan(log.column("belly9")))
    np.testing.assert_allclose(log.column("wheel_current1l"), 1.0 / 1.78)
