import math

import numpy as np
import pytest

from snakeshape.autonomy.stability import (
    BodyGeometry,
    Support,
    body_roll,
    centre_of_mass,
    convex_hull_2d,
    link_rolls,
    quat_to_rotation,
    static_stability,
    support_stability,
)
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.robot import forward_kinematics, preset_robot, wheel_ground_points
from snakeshape.sim.model import SimParams

ROBOT = preset_robot("t2-snake-3.1")
N = ROBOT.n_wheels
L = ROBOT.link_length
STRAIGHT = np.zeros(ROBOT.n_joints)
ALL_WHEELS = np.ones((N + 1, 2), bool)
NO_WHEELS = np.zeros((N + 1, 2), bool)
NO_LINKS = np.zeros(2 * N, bool)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _quat_x(a: float) -> np.ndarray:
    return np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])


def test_defaults_are_the_twins_masses_and_section():
    g, s = BodyGeometry(), SimParams()
    assert (g.link_mass, g.wheel_mass, g.link_width, g.link_height, g.link_fill) == (
        s.link_mass, s.wheel_mass, s.link_width, s.link_height, s.link_fill)  # fmt: skip


def test_flat_straight_body_margin_is_the_half_track():
    """All wheels on flat ground: the polygon is the rectangle |y| ≤ l_w from the head
    dummy pair (x = 0) to the tail pair (x = -2nl); the centre of mass lies on the axis
    at x = -nl, so the nearest edge is a side, l_w away; its height above the contact
    line is r_w, so the force angle is atan(l_w / r_w)."""
    st = static_stability(ROBOT, STRAIGHT, ALL_WHEELS, NO_LINKS)
    assert st.support is Support.POLYGON
    assert st.com == pytest.approx([-N * L, 0.0, 0.0], abs=1e-12)
    assert st.margin == pytest.approx(ROBOT.wheel_offset, abs=1e-12)
    assert st.force_angle == pytest.approx(math.atan2(ROBOT.wheel_offset, ROBOT.wheel_radius))
    assert len(st.hull) == 4 and set(st.contact_labels[i] for i in st.hull) == {
        "w0l", "w0r", f"w{N}l", f"w{N}r"}  # fmt: skip


def test_body_on_a_ridge_is_a_line_support_with_zero_margin():
    """Only the bellies of links 4 and 16 touch (a straight bridge over two prisms):
    the support is the segment between them, on the axis through the centre of mass."""
    lc = NO_LINKS.copy()
    lc[[3, 15]] = True
    st = static_stability(ROBOT, STRAIGHT, NO_WHEELS, lc)
    assert st.support is Support.LINE
    assert st.margin == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(st.force_angle)
    assert set(st.contact_labels) == {"b4f", "b4r", "b16f", "b16r"}


def test_centre_of_mass_outside_is_negative():
    """Only wheel pairs 1 and 2 touch (x = -2l .. -4l); the centre of mass at x = -9l
    is 5l behind the polygon's rear edge; force angle -atan(5l / r_w)."""
    wc = NO_WHEELS.copy()
    wc[1:3] = True
    st = static_stability(ROBOT, STRAIGHT, wc, NO_LINKS)
    assert st.support is Support.POLYGON
    assert st.margin == pytest.approx(-5 * L, abs=1e-12)
    assert st.force_angle == pytest.approx(-math.atan2(5 * L, ROBOT.wheel_radius))


def test_one_sided_wheels_are_a_line_off_the_centre_of_mass():
    wc = NO_WHEELS.copy()
    wc[:, 0] = True  # left wheels only
    st = static_stability(ROBOT, STRAIGHT, wc, NO_LINKS)
    assert st.support is Support.LINE
    assert st.margin == pytest.approx(-ROBOT.wheel_offset, abs=1e-12)


def test_single_point_and_no_contact():
    wc = NO_WHEELS.copy()
    wc[N, 1] = True
    st = static_stability(ROBOT, STRAIGHT, wc, NO_LINKS)
    assert st.support is Support.POINT
    assert st.margin == pytest.approx(-math.hypot(N * L, ROBOT.wheel_offset), abs=1e-12)
    st = static_stability(ROBOT, STRAIGHT, NO_WHEELS, NO_LINKS)
    assert st.support is Support.NONE and st.margin == -math.inf


def test_rolled_body_moves_the_contact_and_the_margin():
    """Whole body rolled by φ about its axis (hand geometry): each wheel disc's lowest
    point is at y = ±l_w cos φ + r_w sin φ; the centre of mass stays on the axis, so
    the margin (to the low side) is l_w cos φ - r_w sin φ."""
    phi = 0.3
    st = static_stability(ROBOT, STRAIGHT, ALL_WHEELS, NO_LINKS, head_quat=_quat_x(phi))
    lw, rw = ROBOT.wheel_offset, ROBOT.wheel_radius
    # axle y_k = (0, cos φ, sin φ); the disc's down direction in its plane is
    # -up + (up·y) y = (0, sin φ cos φ, -cos² φ) / cos φ = (0, sin φ, -cos φ)
    ys = sorted({round(p[1], 12) for p in st.contact_points})
    assert ys == pytest.approx(
        sorted([-lw * math.cos(phi) + rw * math.sin(phi), lw * math.cos(phi) + rw * math.sin(phi)])
    )
    assert st.margin == pytest.approx(lw * math.cos(phi) - rw * math.sin(phi), abs=1e-12)
    # past atan(l_w / r_w) the centre of mass is outside
    tipped = static_stability(ROBOT, STRAIGHT, ALL_WHEELS, NO_LINKS, head_quat=_quat_x(1.0))
    assert tipped.margin < 0 and tipped.force_angle < 0


def test_force_angle_falls_as_the_centre_of_mass_rises():
    """Same polygon, centre of mass raised: the margin is unchanged, the force angle falls."""
    pts = np.array([[0, -0.05, 0], [0, 0.05, 0], [-1, 0.05, 0], [-1, -0.05, 0.0]])
    low = support_stability([-0.5, 0, 0.05], pts)
    high = support_stability([-0.5, 0, 0.25], pts)
    assert low.margin == pytest.approx(0.05) and high.margin == pytest.approx(0.05)
    assert low.force_angle == pytest.approx(math.atan(1.0))
    assert high.force_angle == pytest.approx(math.atan(0.2))


def test_tilted_gravity_uses_the_ground_plane_normal_to_it():
    """A support on a 0.2 rad slope seen with gravity tilted the other way: the same
    numbers as the body rolled on level ground."""
    pts = np.array([[0, -0.05, 0], [0, 0.05, 0], [-1, 0.05, 0], [-1, -0.05, 0.0]])
    up = _rx(0.2) @ np.array([0.0, 0.0, 1.0])
    st = support_stability([-0.5, 0, 0.05], pts, up=up)
    # ground projection of (y, z) on the axis normal to up: y cos + z sin ...
    c, s = math.cos(0.2), math.sin(0.2)
    assert st.margin == pytest.approx(0.05 * c - 0.05 * s)


def test_hull_drops_inner_and_collinear_points():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 0.5], [0, 1]])
    h = convex_hull_2d(pts)
    assert sorted(h) == [0, 2, 3, 5]
    assert convex_hull_2d(np.array([[0, 0], [1, 1], [2, 2]])) in ([0, 2], [2, 0])
    assert convex_hull_2d(np.array([[1, 1], [1, 1]])) == [0]


def test_com_and_poses_match_the_twin():
    mujoco = pytest.importorskip("mujoco")  # noqa: F841
    from snakeshape.sim.twin import MujocoRobot

    q = np.random.default_rng(0).uniform(-0.5, 0.5, ROBOT.n_joints)
    twin = MujocoRobot(ROBOT, initial_joint_angles=q, head_yaw=0.4)
    pos, R = twin.true_head_pose()
    pose = forward_kinematics(ROBOT, q, pos, R)
    np.testing.assert_allclose(pose.points, twin.joint_points(), atol=1e-9)
    np.testing.assert_allclose(centre_of_mass(ROBOT, pose), twin.com(), atol=1e-9)
    # the full-range roll of the twin's link frames
    R = twin.data.xmat[twin.link_body_ids].reshape(-1, 3, 3)
    np.testing.assert_allclose(link_rolls(pose), np.arctan2(R[:, 2, 1], R[:, 2, 2]), atol=1e-9)


def test_rolls_tell_upright_side_and_back():
    for phi in (0.0, 0.5, math.pi / 2, -2.0, math.pi):
        pose = forward_kinematics(ROBOT, STRAIGHT, head_rotation=_rx(phi))
        r = link_rolls(pose)
        np.testing.assert_allclose(np.cos(r), math.cos(phi), atol=1e-12)
        np.testing.assert_allclose(np.sin(r), math.sin(phi), atol=1e-12)
        assert math.cos(body_roll(pose) - phi) == pytest.approx(1.0)


def test_wheel_points_on_a_flat_body_are_at_the_rims():
    pose = forward_kinematics(ROBOT, STRAIGHT)
    wp = wheel_ground_points(ROBOT, pose)
    assert wp.shape == (N + 1, 2, 3)
    np.testing.assert_allclose(wp[:, :, 2], -ROBOT.wheel_radius)
    np.testing.assert_allclose(wp[:, 0, 1], ROBOT.wheel_offset)


def test_quaternion_matches_rotation():
    np.testing.assert_allclose(quat_to_rotation(_quat_x(0.7)), _rx(0.7), atol=1e-12)


@pytest.mark.parametrize(
    "call",
    [
        lambda: static_stability(ROBOT, STRAIGHT, np.ones((N, 2), bool), NO_LINKS),
        lambda: static_stability(ROBOT, STRAIGHT, ALL_WHEELS, np.ones(3, bool)),
        lambda: static_stability(ROBOT, np.zeros(3), ALL_WHEELS, NO_LINKS),
        lambda: support_stability([0, 0, np.nan], np.zeros((1, 3))),
        lambda: support_stability([0, 0, 0], np.zeros((1, 3)), up=(0, 0, 0)),
        lambda: quat_to_rotation([0, 0, 0, 0]),
        lambda: BodyGeometry(link_mass=-1.0),
        lambda: BodyGeometry(link_fill=1.5),
    ],
)
def test_bad_input_raises(call):
    with pytest.raises(SnakeshapeError):
        call()


def test_batched_ground_points_equal_the_per_shape_ones(robot):
    from snakeshape.autonomy.stability import (
        belly_ground_points,
        ground_points_batch,
    )
    from snakeshape.kinematics.robot import forward_kinematics, wheel_ground_points
    from snakeshape.kinematics.so3 import exp_so3

    rng = np.random.default_rng(8)
    psi = rng.uniform(-1.2, 1.2, (5, robot.n_joints))
    R = exp_so3(np.array([0.3, -0.5, 1.1]))
    head = np.array([0.4, -0.2, 0.15])
    got = ground_points_batch(robot, psi, head, R)
    for q, row in zip(psi, got, strict=True):
        pose = forward_kinematics(robot, q, head, R)
        w = wheel_ground_points(robot, pose).reshape(-1, 3)
        b = belly_ground_points(robot, pose)
        links = np.stack([b[:, 0], 0.5 * (b[:, 0] + b[:, 1]), b[:, 1]], axis=1).reshape(-1, 3)
        np.testing.assert_allclose(row, np.concatenate([w, links]), atol=1e-12)
