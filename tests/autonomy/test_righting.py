import math

import numpy as np
import pytest

from snakeshape.autonomy.righting import (
    Phase,
    RightingMotion,
    RightingSettings,
    arc_joint_angles,
)
from snakeshape.control.shape_shift import joint_angles
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.curve import Curve, arc
from snakeshape.kinematics.robot import forward_kinematics, preset_robot
from snakeshape.kinematics.so3 import matrix_from_quat

ROBOT = preset_robot("t2-snake-3.1")
N = ROBOT.n_wheels
DT = 0.05


def _quat_x(a: float) -> np.ndarray:
    return np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])


def _reading(psi: np.ndarray, roll: float, k: int) -> Reading:
    z = np.zeros((N, 2))
    return Reading(time=k * DT, joint_angles=psi, joint_speeds=np.zeros_like(psi),
                   wheel_speeds=z, wheel_torques=z, wheel_torque_limit=1.0,
                   belly_forces=np.zeros(2 * N), imu_acc=np.zeros(3), imu_gyro=np.zeros(3),
                   joint_currents=np.zeros_like(psi), wheel_currents=z)  # fmt: skip


def _rot_x(roll: float) -> np.ndarray:
    return matrix_from_quat(_quat_x(roll))


def _follow(start_roll: float, follows: bool = True, steps: int = 800):
    """A kinematic stand-in for the ground: the body's roll is -θ of the arc (a flat arc);
    ``follows=False``: a body that neither bends nor rolls."""
    mot = RightingMotion(ROBOT, np.zeros(ROBOT.n_joints), dt=DT)
    psi, roll = np.zeros(ROBOT.n_joints), start_roll
    for k in range(steps):
        cmd = mot.step(_reading(psi, roll, k), _rot_x(roll))
        if cmd.done:
            return mot, k
        if follows:  # the joints reach their targets and the body rolls under the arc
            psi = cmd.joint_targets
            if mot.phase is Phase.ROLL:
                roll = -mot.theta
    return mot, steps


def test_arc_angles_are_eq3_of_the_rolled_arc():
    """Eq. 2-3 on a constant arc equal the general Eq. 3 evaluator on the same curve."""
    for theta in (0.0, 0.7, -2.0, math.pi):
        curve = Curve([arc(5.0, 3.0, theta)], s_start=-2.0)
        np.testing.assert_allclose(
            arc_joint_angles(ROBOT, 3.0, theta), joint_angles(curve, ROBOT, 1.0), atol=1e-12
        )


def test_arc_bent_at_minus_roll_lies_in_the_ground_plane():
    """The bend direction θ = -φ keeps a body rolled by φ flat: every point at one height.

    Exact where only one joint family bends (φ a multiple of π/2); in between, the
    alternating yaw and pitch rotations make the discrete arc a slight helix."""
    for phi in (math.pi / 2, -math.pi / 2, math.pi, 0.0):
        c, s = math.cos(phi), math.sin(phi)
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        pose = forward_kinematics(ROBOT, arc_joint_angles(ROBOT, 3.0, -phi), head_rotation=R)
        assert np.ptp(pose.points[:, 2]) < 1e-12
        assert np.ptp(pose.points[:, 1]) > 0.3  # and it is really bent


def test_upright_start_is_done_at_once():
    mot = RightingMotion(ROBOT, np.zeros(ROBOT.n_joints), dt=DT)
    q, w, done = mot.step(_reading(np.zeros(ROBOT.n_joints), 0.05, 0), _rot_x(0.05))
    assert done and mot.righted and not np.any(q) and not np.any(w)


@pytest.mark.parametrize("roll", [math.pi / 2, -math.pi / 2, math.pi, -3.0])
def test_rights_when_the_body_follows_the_arc(roll):
    mot, k = _follow(roll)
    assert mot.righted and mot.attempt == 1
    # bend, roll |φ| at roll_rate, straighten, settle
    s = mot.settings
    expected = 2 * s.bend_time + abs(roll) / s.roll_rate + s.settle_time
    assert k * DT == pytest.approx(expected, abs=0.25)


def test_respects_limits_and_the_servo_speed():
    mot = RightingMotion(ROBOT, np.zeros(ROBOT.n_joints), RightingSettings(curvature=20.0), DT)
    psi, prev = np.zeros(ROBOT.n_joints), np.zeros(ROBOT.n_joints)
    for k in range(200):
        q, w, done = mot.step(_reading(psi, math.pi / 2, k), _rot_x(math.pi / 2))
        assert np.all(np.abs(q) <= ROBOT.joint_limits + 1e-12)
        assert np.max(np.abs(q - prev)) <= ROBOT.joint_speed_limit * DT + 1e-12
        assert w.shape == (N, 2) and not np.any(w)
        prev = psi = q
        if done:
            break


def test_a_body_that_does_not_roll_is_given_up():
    """θ waits for the body (max_lead), stalls, bends again, and after the attempts stops."""
    mot, _ = _follow(math.pi / 2, follows=False, steps=4000)
    assert mot.done and not mot.righted
    assert mot.attempt == mot.settings.attempts and mot.elapsed < mot.settings.timeout
    assert abs(mot.theta + math.pi / 2) <= mot.settings.max_lead + 1e-9  # θ waited


@pytest.mark.parametrize(
    "kw",
    [
        {"curvature": 0.0},
        {"attempts": 0},
        {"attempts": 1.5},
        {"upright_tolerance": 2.0},
        {"roll_rate": -1.0},
    ],
)
def test_bad_settings_raise(kw):
    with pytest.raises(SnakeshapeError):
        RightingSettings(**kw)


def test_bad_start_raises():
    with pytest.raises(SnakeshapeError):
        RightingMotion(ROBOT, np.zeros(3))


# ------------------------------------------------------------------ the twin
def _twin_lying(roll: float):
    """The twin started with the head link rolled about its x axis by ``roll``."""
    from snakeshape.sim.twin import MujocoRobot

    twin = MujocoRobot(ROBOT, head_position=(0.0, 0.0, 0.08), head_roll=roll)
    twin.settle(1.0)
    return twin


@pytest.mark.parametrize("roll", [math.pi / 2, math.pi], ids=["side", "back"])
def test_twin_rights_itself(roll):
    pytest.importorskip("mujoco")
    twin = _twin_lying(roll)
    reading = twin.read()
    assert abs(twin.roll_angles()).min() > 1.0 or roll == math.pi
    mot = RightingMotion(ROBOT, reading.joint_angles, dt=twin.period)
    # the motion under test is fed the true head attitude here (the estimator has its own tests)
    assert abs(mot.measure_roll(reading, twin.head_rotation())) > 1.4
    for _ in range(int(20.0 / twin.period)):
        q, w, done = mot.step(reading, twin.head_rotation())
        if done:
            break
        twin.send(q, w)
        twin.advance()
        reading = twin.read()
    assert done and mot.righted, (mot.phase, mot.roll)
    assert mot.elapsed < 12.0
    R = twin.data.xmat[twin.link_body_ids].reshape(-1, 3, 3)
    assert np.all(R[:, 2, 2] > math.cos(mot.settings.upright_tolerance))  # every link upright


def test_a_second_attempt_is_aimed_at_the_roll_measured_then():
    """The first attempt leaves the body on its back (π) instead of its side: the next
    bend is aimed at θ = -π (not at the last θ = 0), rolls it, and it is righted."""
    mot = RightingMotion(ROBOT, np.zeros(ROBOT.n_joints), dt=DT)
    psi, roll = np.zeros(ROBOT.n_joints), math.pi / 2
    thetas = []
    for k in range(1200):
        cmd = mot.step(_reading(psi, roll, k), _rot_x(roll))
        if cmd.done:
            break
        psi = cmd.joint_targets
        if mot.attempt == 1:
            roll = math.pi  # the first roll went the wrong way: on its back
        elif mot.phase is Phase.ROLL:
            roll = -mot.theta
            thetas.append(mot.theta)
    assert mot.righted and mot.attempt == 2
    assert thetas[0] == pytest.approx(-math.pi, abs=0.05)  # aimed at the measured roll
