import math

import numpy as np
import pytest

from snakeshape.control.shape_shift import (
    ShapeShift,
    joint_angles,
    saturate,
    wheel_speed_factors,
)
from snakeshape.kinematics.curve import Constant, Curve, FunctionPiece, Helix
from snakeshape.kinematics.fit import fit_error
from snakeshape.kinematics.reconstruct import reconstruct_track
from snakeshape.kinematics.robot import forward_kinematics
from snakeshape.kinematics.track import CurvatureTrack


def test_zero_curvature_is_straight(robot):
    c = Curve([Constant(3.0)])
    psi = joint_angles(c, robot, 2.0)
    np.testing.assert_allclose(psi, 0.0, atol=1e-15)
    assert fit_error(robot, psi, c, 2.0).max_m < 1e-12


def test_constant_yaw_gives_circle(robot):
    ky = 1.2
    c = Curve([Constant(3.0, ky, 0.0)])
    psi = joint_angles(c, robot, 2.5)
    np.testing.assert_allclose(psi[0::2], -2 * robot.link_length * ky, rtol=1e-13)
    np.testing.assert_allclose(psi[1::2], 0.0, atol=1e-15)
    # joints of the discrete body lie on a circle (a regular polygon of chord l)
    pts = forward_kinematics(robot, psi).points
    yaw_pts = pts[0::2]  # points separated by the yaw joints' 2l windows
    centre_guess = np.mean(yaw_pts, axis=0)
    # fit circle: all yaw-joint-spaced points equidistant from a common centre
    A = np.c_[2 * yaw_pts[:, :2], np.ones(len(yaw_pts))]
    b = (yaw_pts[:, :2] ** 2).sum(1)
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    r = np.linalg.norm(yaw_pts[:, :2] - sol[:2], axis=1)
    assert np.ptp(r) < 1e-12
    assert np.allclose(pts[:, 2], 0.0) and centre_guess is not None


def test_helix_joint_angles_exact(robot):
    h = Helix(3.0, 1.0, 2.0, 0.4)
    exact = joint_angles(Curve([h]), robot, 2.5)
    quad = joint_angles(Curve([FunctionPiece(3.0, h.kappa)]), robot, 2.5)
    np.testing.assert_allclose(exact, quad, atol=1e-12)
    assert fit_error(robot, exact, Curve([h]), 2.5).max_m < 0.01


def test_rolling_rotates_shape_about_tangent(robot):
    base = Curve([Constant(3.0, 1.0, 0.0)])
    psi0 = joint_angles(base, robot, 2.5)
    psi90 = joint_angles(base.with_roll(math.pi / 2), robot, 2.5)
    # a left turn rolled by 90° becomes an upward (κ_p = -1) bend on the pitch joints
    np.testing.assert_allclose(psi90[1::2], 2 * robot.link_length * 1.0, rtol=1e-12)
    np.testing.assert_allclose(psi90[0::2], 0.0, atol=1e-14)
    assert psi0[0] == pytest.approx(-psi90[1])


def test_eq5_by_hand(robot):
    ky = 2.0
    c = Curve([Constant(3.0, ky, 0.0)])
    f = wheel_speed_factors(c, robot, 2.5)
    np.testing.assert_allclose(f[:, 0], 1 - 0.054 * 2.0)
    np.testing.assert_allclose(f[:, 1], 1 + 0.054 * 2.0)


def test_eq5_window_mean_on_eq17_curve(robot):
    rng = np.random.default_rng(1)
    psi = rng.uniform(-0.5, 0.5, 17)
    tr = reconstruct_track(robot, psi, 1.0)
    f = wheel_speed_factors(tr, robot, 1.0)
    l, lw = robot.link_length, robot.wheel_offset
    for j in range(1, 9):
        ky = -(psi[2 * j - 2] + psi[2 * j]) / (4 * l)
        assert f[j - 1, 0] == pytest.approx(1 - lw * ky)
    assert f[8, 1] == pytest.approx(1 + lw * (-psi[16] / (2 * l)))


def test_eq17_round_trip_exact(robot):
    rng = np.random.default_rng(0)
    for s_h in (0.0, 1.234, -7.5):
        psi = rng.uniform(-1.0, 1.0, 17)
        tr = reconstruct_track(robot, psi, s_h)
        np.testing.assert_allclose(joint_angles(tr, robot, s_h), psi, atol=1e-12, rtol=0)


def test_propagation_replays_head_command(robot):
    """Joint i replays the head's curvature delayed by i l / v_c."""
    dt, v = 0.05, 0.0905 / 0.5  # one link every 10 periods
    ss = ShapeShift(robot, dt=dt)
    history = []
    t = np.arange(400) * dt
    cmd_y = 1.5 * np.sin(0.7 * t)
    cmd_p = 1.0 * np.cos(0.4 * t)
    for k in range(len(t)):
        out = ss.step(v, cmd_y[k], cmd_p[k])
        history.append(out.joint_targets)
    h = np.array(history)
    l = robot.link_length
    delay = int(round(5 * l / v / dt))  # joint 5 (yaw): delay 5l/v
    # Eq. 3 on a piecewise-constant store written per period: ψ_5(t) is -∫ over its
    # window, i.e. -2l × the head command averaged over the window's travel time
    k = 300
    w = int(round(2 * l / v / dt))
    expected = -(cmd_y[k - delay - w // 2 + 1 : k - delay + w // 2 + 1].sum()) * v * dt
    assert h[k, 4] == pytest.approx(expected, rel=1e-9)
    # and the same shape, shifted by two joints, appears 2l/v later
    assert h[k, 6] == pytest.approx(h[k - 2 * w // 2, 4], rel=1e-9)
    assert h[k, 7] == pytest.approx(h[k - 2 * w // 2, 5], rel=1e-9)


def test_propagation_drops_old_data_and_reverses(robot):
    ss = ShapeShift(robot, dt=0.05)
    for k in range(2000):
        ss.step(0.1, math.sin(0.01 * k), 0.0)
    assert ss.track.s_start > ss.s_head - 20 * robot.link_length
    assert ss.track.edges.size < 400
    for _ in range(400):  # 2 m of constant curvature: longer than the body
        ss.step(0.1, 1.0, 0.0)
    before = ss.current().joint_targets.copy()
    for _ in range(10):
        ss.step(-0.1)
    after = ss.current().joint_targets
    np.testing.assert_allclose(before, after, atol=1e-12)  # constant curve: same shape


def test_saturation_counted_and_reported(robot):
    ss = ShapeShift(robot, dt=0.05)
    for _ in range(200):
        out = ss.step(0.1, 2 * robot.max_yaw_curvature, 0.0)
    assert np.all(np.abs(out.joint_targets) <= robot.joint_limits)
    assert out.saturated.any() and ss.saturation_count > 0
    psi, over = saturate(robot, np.full(17, 10.0))
    assert over.all() and np.all(psi == robot.joint_limits)


def test_method_fit_error_figure(robot):
    """docs/method.md §3: κ_y = 1.5 sin(2πs/1.2), κ_p = 0.8 cos(2πs/0.9): ~4.6 / 2.5 mm."""
    fn = lambda s: (1.5 * np.sin(2 * np.pi * s / 1.2), 0.8 * np.cos(2 * np.pi * s / 0.9))  # noqa: E731
    c = Curve([FunctionPiece(robot.body_length, fn)])
    psi = joint_angles(c, robot, robot.body_length)
    fe = fit_error(robot, psi, c, robot.body_length)
    assert fe.max_m == pytest.approx(4.6e-3, rel=0.05)
    assert fe.mean_m == pytest.approx(2.5e-3, rel=0.05)


def test_track_from_curve_matches_curve(robot):
    fn = lambda s: (np.sin(3 * s), 0.5 * np.cos(2 * s))  # noqa: E731
    c = Curve([FunctionPiece(3.0, fn)])
    tr = CurvatureTrack.from_curve(c, 0.0, 3.0, ds=robot.link_length / 10)
    a = joint_angles(c, robot, 2.5)
    b = joint_angles(tr, robot, 2.5)
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_current_matches_standalone_functions(robot):
    """The one-pass command equals Eq. 3 and Eq. 5 evaluated separately."""
    from snakeshape.control.shape_shift import wheel_link_pitch_curvature, wheel_motor_speeds

    ss = ShapeShift(robot, dt=0.05)
    for k in range(300):
        ss.step(0.07, 2.0 * math.sin(0.1 * k), 1.5 * math.cos(0.07 * k))
    v = 0.07
    cmd = ss.current(v)
    psi, _ = saturate(robot, joint_angles(ss.track, robot, ss.s_head))
    np.testing.assert_allclose(cmd.joint_targets, psi, atol=1e-13)
    roll = wheel_speed_factors(ss.track, robot, ss.s_head) * v
    pitch = wheel_link_pitch_curvature(ss.track, robot, ss.s_head) * v
    np.testing.assert_allclose(cmd.wheel_speeds, wheel_motor_speeds(robot, roll, pitch), atol=1e-12)
