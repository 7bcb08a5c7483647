import math

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.robot import RobotParams, forward_kinematics, preset_robot


def test_preset_values(robot):
    assert robot.n_wheels == 9 and robot.n_joints == 17 and robot.n_links == 18
    assert robot.link_length == pytest.approx(0.0905)
    assert robot.yaw_limit == pytest.approx(13 * math.pi / 36)
    assert robot.pitch_limit == pytest.approx(11 * math.pi / 18)
    lim = robot.joint_limits
    assert lim[0] == robot.yaw_limit and lim[1] == robot.pitch_limit
    assert robot.max_yaw_curvature == pytest.approx(robot.yaw_limit / (2 * 0.0905))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n_wheels": 1}, "n_wheels"),
        ({"n_wheels": 2.5}, "n_wheels"),
        ({"link_length": 0.0}, "link_length"),
        ({"link_length": -0.1}, "link_length"),
        ({"wheel_radius": float("nan")}, "wheel_radius"),
        ({"yaw_limit": 4.0}, "yaw_limit"),
    ],
)
def test_bad_params_name_the_field(kwargs, field):
    with pytest.raises(SnakeshapeError, match=field):
        RobotParams(**kwargs)


def test_unknown_preset():
    with pytest.raises(SnakeshapeError, match="unknown robot preset"):
        preset_robot("nope")


def test_fk_straight(robot):
    pose = forward_kinematics(robot, np.zeros(17))
    x = -robot.link_length * np.arange(19)
    np.testing.assert_allclose(pose.points[:, 0], x, atol=1e-15)
    np.testing.assert_allclose(pose.points[:, 1:], 0.0, atol=1e-15)
    np.testing.assert_allclose(pose.wheel_centres, pose.points[2::2])
    np.testing.assert_allclose(pose.wheel_axles, np.tile([0, 1, 0], (9, 1)), atol=1e-15)


def test_fk_signs(robot):
    # positive yaw on joint 1 turns the tail-side link to the left: tail goes to +y·(-x) side
    psi = np.zeros(17)
    psi[0] = 0.3
    pose = forward_kinematics(robot, psi)
    # link 2 x axis rotated by +0.3 about z; joint 2 lies behind joint 1 along -x_2
    d = pose.points[2] - pose.points[1]
    np.testing.assert_allclose(d, -robot.link_length * np.array([math.cos(0.3), math.sin(0.3), 0]))
    psi = np.zeros(17)
    psi[1] = 0.3  # pitch: tail-side link rotates about +y (left), x toward -z
    pose = forward_kinematics(robot, psi)
    d = pose.points[3] - pose.points[2]
    np.testing.assert_allclose(d, -robot.link_length * np.array([math.cos(0.3), 0, -math.sin(0.3)]))


def test_fk_rejects_bad_shape(robot):
    with pytest.raises(SnakeshapeError, match="shape"):
        forward_kinematics(robot, np.zeros(3))
    with pytest.raises(SnakeshapeError, match="finite"):
        forward_kinematics(robot, np.full(17, np.nan))
