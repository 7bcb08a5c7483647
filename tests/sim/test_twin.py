from dataclasses import replace

import numpy as np
import pytest

from snakeshape.control.controller import SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import RobotInterface
from snakeshape.kinematics.robot import preset_robot
from snakeshape.sensing.spec import SensorSpec
from snakeshape.sim.terrain import flat
from snakeshape.sim.twin import MujocoRobot

ROBOT = preset_robot("t2-snake-3.1")


def _twin():
    return MujocoRobot(ROBOT, terrain=flat(), head_position=(0.0, 0.0, 0.051))


def test_implements_interface():
    assert isinstance(_twin(), RobotInterface)


def test_straight_drive_speed_within_2_percent():
    tw = _twin()
    tw.settle(0.5)
    ctl = SnakeController(ROBOT)
    x0 = tw.com()[0]
    for _ in range(100):  # 5 s at 0.1 m/s
        cmd = ctl.step(tw.read().joint_angles, 0.1)
        tw.send(cmd.joint_targets, cmd.wheel_speeds)
        tw.advance()
    assert (tw.com()[0] - x0) / 0.5 == pytest.approx(1.0, abs=0.02)
    assert abs(tw.com()[1]) < 0.005


def test_servos_reach_targets():
    tw = _twin()
    tw.settle(0.5)
    q = np.zeros(17)
    q[0::2] = 0.3 * np.sin(np.arange(9))  # yaw wave against braked wheels' side friction
    for _ in range(40):
        tw.send(q, np.zeros((9, 2)))
        tw.advance()
    assert np.max(np.abs(tw.read().joint_angles - q)) < 0.05
    # in free fall (no load) every servo settles on its target within 0.3 s
    air = MujocoRobot(ROBOT, head_position=(0.0, 0.0, 2.0))
    q = 0.4 * np.cos(np.arange(17))
    for _ in range(6):
        air.send(q, np.zeros((9, 2)))
        air.advance()
    assert np.max(np.abs(air.read().joint_angles - q)) < 0.01


def test_send_refuses_bad_commands():
    tw = _twin()
    with pytest.raises(SnakeshapeError, match="NaN"):
        tw.send(np.full(17, np.nan), np.zeros((9, 2)))
    with pytest.raises(SnakeshapeError, match="exceeds its limit"):
        tw.send(np.full(17, 3.0), np.zeros((9, 2)))
    with pytest.raises(SnakeshapeError, match="wheel_speeds"):
        tw.send(np.zeros(17), np.zeros(9))
    fast = np.zeros((9, 2))
    fast[4, 1] = -ROBOT.wheel_speed_limit - 0.01
    with pytest.raises(SnakeshapeError, match=r"wheel 5 right speed -10\.010 rad/s exceeds"):
        tw.send(np.zeros(17), fast)


def test_reading_shapes():
    tw = _twin()
    r = tw.read()
    assert r.joint_angles.shape == (17,) and r.wheel_speeds.shape == (9, 2)
    assert r.joint_speeds.shape == (17,) and r.wheel_torques.shape == (9, 2)
    assert r.joint_currents.shape == (17,) and r.wheel_currents.shape == (9, 2)
    assert r.belly_forces is None  # the paper's robot has no belly sensors
    assert tw.true_belly_forces().shape == (18,)  # the twin's label, for evaluation
    with_belly = MujocoRobot(replace(ROBOT, belly_sensors=True), terrain=flat())
    assert with_belly.read().belly_forces.shape == (18,)
    assert r.imu_acc.shape == (3,) and r.imu_gyro.shape == (3,)
    assert r.time == 0.0 and r.range_scan is None  # the first scan is still in flight
    assert not hasattr(r, "imu_quat") and not hasattr(r, "head_position")
    scans = []
    for _ in range(10):
        tw.advance()
        if tw.read().range_scan is not None:
            scans.append(tw.read().range_scan)
    assert scans
    s = scans[-1]
    assert s.origin.shape == (3,) and s.directions.shape == (64, 3) and s.ranges.shape == (64,)
    assert s.points().shape == (64, 3)
    # on flat ground the scan's points are on the floor: within the noise of a few cm
    p, R = tw.true_head_pose()
    z = (p + s.points() @ R.T)[:, 2]
    assert np.nanmax(np.abs(z)) < 0.05 and np.isfinite(z).sum() > 50


def test_twin_defaults_to_datasheet_sensors_and_seed_zero():
    tw = _twin()
    assert tw.sensors == SensorSpec() and tw.seed == 0
    assert MujocoRobot(ROBOT, sensors=SensorSpec(seed=9)).seed == 9
    assert MujocoRobot(ROBOT, sensors=SensorSpec(seed=9), seed=4).seed == 4


@pytest.mark.parametrize(
    "roll, expect_deg, sides",
    [(0.0, 0.0, (True, True)), (np.pi / 2, 90.0, (False, True)), (np.pi, 180.0, (True, True))],
    ids=["upright", "side", "back"],
)
def test_start_roll_roll_angles_and_contact_masks(roll, expect_deg, sides):
    """``head_roll`` starts the robot rolled; ``roll_angles`` reads the full range (on its
    back ±180°, not 0); ``contact_masks`` names the wheels on the ground: all of them
    upright, the right ones on its left side, all (their tops) on its back."""
    tw = MujocoRobot(ROBOT, terrain=flat(), head_position=(0.0, 0.0, 0.08), head_roll=roll)
    tw.settle(1.0)
    r = np.degrees(tw.roll_angles())
    np.testing.assert_allclose(np.abs(r), expect_deg, atol=3.0)
    wheel, link = tw.contact_masks()
    assert wheel.shape == (ROBOT.n_wheels + 1, 2) and link.shape == (2 * ROBOT.n_wheels,)
    active = wheel[1:]  # the head's dummy pair may or may not touch
    assert tuple(bool(c) for c in active.all(axis=0)) == sides
    assert not any(active[:, i].any() for i in range(2) if not sides[i])
    assert not link.any()  # the wheels hold the links off the floor in all three


def test_contact_masks_see_a_link_on_a_box():
    """A box under links 9-10 (the Exp. 4.1 stuck point) shows in the link mask."""
    from snakeshape.sim.terrain import belly_box

    tw = MujocoRobot(ROBOT, terrain=belly_box(-9 * ROBOT.link_length, height=0.06),
                     head_position=(0.0, 0.0, 0.1))  # fmt: skip
    tw.settle(1.0)
    _, link = tw.contact_masks()
    assert link[8] or link[9]
    assert link.sum() <= 3
