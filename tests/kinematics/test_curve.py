import math

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.curve import Constant, Curve, FunctionPiece, Helix, arc, straight


def test_constant_integrals_exact():
    c = Curve([Constant(0.5, 1.0, 2.0), Constant(0.5, -1.0, 0.0)])
    iy, ip = c.window_integrals([0.25], [0.75])
    assert iy[0] == pytest.approx(0.0) and ip[0] == pytest.approx(0.5)
    # extension with end values beyond the ends
    iy, ip = c.window_integrals([-1.0], [0.0])
    assert iy[0] == pytest.approx(1.0) and ip[0] == pytest.approx(2.0)
    iy, _ = c.window_integrals([1.0], [2.0])
    assert iy[0] == pytest.approx(-1.0)


def test_helix_integral_matches_quadrature():
    h = Helix(2.0, curvature=3.0, torsion=2.5, phase=0.3)
    f = FunctionPiece(2.0, h.kappa)
    for u0, u1 in [(0.0, 0.3), (0.1, 1.7), (1.2, 2.0)]:
        np.testing.assert_allclose(h.integral(u0, u1), f.integral(u0, u1), atol=1e-12)


def test_circle_geometry():
    kappa = 2.0
    c = Curve([arc(math.pi / kappa, kappa)])
    s = np.linspace(0, math.pi / kappa, 7)
    fr = c.frames(s)
    # a left-turning circle of radius 1/κ centred at (0, 1/κ)
    r = np.linalg.norm(fr.points - np.array([0, 1 / kappa, 0]), axis=1)
    np.testing.assert_allclose(r, 1 / kappa, atol=1e-12)
    np.testing.assert_allclose(fr.points[-1], [0, 2 / kappa, 0], atol=1e-12)


def test_pitch_positive_is_nose_down():
    c = Curve([Constant(0.1, 0.0, 1.0)])
    fr = c.frames(np.array([0.0, 0.1]))
    assert fr.points[1, 2] < 0


def test_helix_geometry():
    kappa, tau = 2.0, 1.5
    c = Curve([Helix(6.0, kappa, tau)])
    s = np.linspace(0, 6.0, 301)
    fr = c.frames(s, step=2e-3)
    # a helix has constant Frenet curvature and torsion: check via finite differences
    p = fr.points
    d1 = np.gradient(p, s, axis=0)
    d2 = np.gradient(d1, s, axis=0)
    k = np.linalg.norm(np.cross(d1, d2), axis=1) / np.linalg.norm(d1, axis=1) ** 3
    np.testing.assert_allclose(k[5:-5], kappa, rtol=2e-3)
    # points one full period of arc apart differ by the pitch, always along the axis
    pitch = 2 * math.pi * tau / (kappa**2 + tau**2)
    per = 2 * math.pi / math.sqrt(kappa**2 + tau**2)
    q = c.frames(np.array([0.0, 0.3, per, per + 0.3, 2 * per]), step=1e-3).points
    np.testing.assert_allclose(np.linalg.norm(q[2] - q[0]), pitch, rtol=1e-5)
    np.testing.assert_allclose(q[3] - q[1], q[2] - q[0], atol=1e-6)
    np.testing.assert_allclose(q[4] - q[2], q[2] - q[0], atol=1e-6)


def test_rolling_rotates_about_tangent():
    base = Curve([Constant(1.0, 1.5, 0.0)])
    rolled = base.with_roll(math.pi / 2)
    ky, kp = rolled.kappa([0.5])
    assert ky[0] == pytest.approx(0.0, abs=1e-15) and kp[0] == pytest.approx(-1.5)
    s = np.linspace(0, 1, 11)
    p0 = base.frames(s).points
    p1 = rolled.frames(s).points
    # rolling by +90° about x (the initial tangent) maps the left turn to an upward turn
    Rx = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    np.testing.assert_allclose(p1, p0 @ Rx.T, atol=1e-12)


def test_function_piece_frames_converge():
    fn = lambda u: (1.5 * np.sin(2 * np.pi * u / 1.2), 0.8 * np.cos(2 * np.pi * u / 0.9))  # noqa: E731
    c = Curve([FunctionPiece(1.6, fn)])
    s = np.array([0.0, 1.6])
    coarse = c.frames(s, step=4e-3).points[-1]
    fine = c.frames(s, step=5e-4).points[-1]
    finer = c.frames(s, step=2.5e-4).points[-1]
    assert np.linalg.norm(fine - finer) < 1e-6
    # second order: halving the step quarters the error
    assert np.linalg.norm(coarse - finer) / np.linalg.norm(fine - finer) > 20


def test_bad_segments():
    with pytest.raises(SnakeshapeError, match="length"):
        straight(0.0)
    with pytest.raises(SnakeshapeError, match="kappa_y"):
        Constant(1.0, float("nan"))
    with pytest.raises(SnakeshapeError, match="at least one"):
        Curve([])
