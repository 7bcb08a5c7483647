import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, jacobian_derivative, part_state
from snakeshape.kinematics.robot import forward_kinematics
from snakeshape.kinematics.so3 import log_so3

H = 1e-6
PARTS = [(3, 7), (1, 4), (2, 8), (4, 7), (5, 8), (5, 9), (6, 9), (2, 9)]  # 9: tail parts


def _configs(part, count=8, seed=0):
    rng = np.random.default_rng(seed)
    lim = part.limits()
    return [rng.uniform(-0.8, 0.8, part.n_c) * lim for _ in range(count)]


def test_paper_part(robot):
    p = DeformingPart(robot, 3, 7)
    assert (p.first_joint, p.last_joint, p.n_c, p.middle_joint) == (6, 14, 9, 10)
    assert not p.tail and (p.rear_point, p.n_links) == (14, 8)


def test_tail_part(robot):
    """Wheels 5-9 end at the tail wheel: joints 10-17 deform, the tail point is the
    control point, no joint trails; the middle joint lies half way to the tail point."""
    p = DeformingPart(robot, 5, 9)
    assert p.tail and (p.first_joint, p.last_joint, p.n_c) == (10, 17, 8)
    assert (p.rear_point, p.n_links, p.middle_joint) == (18, 8, 14)
    assert p.trailing_joints() == slice(17, 17)


@pytest.mark.parametrize(
    "a, b, needle",
    [(3, 4, "at least 6 joints"), (3, 5, "at least 6 joints"), (0, 5, "front_wheel"),
     (7, 9, "at least 6 joints"), (3, 10, "tail wheel"), (3, 12, "rear_wheel"),
     (2.0, 6, "integer")],
)  # fmt: skip
def test_invalid_parts(robot, a, b, needle):
    with pytest.raises(SnakeshapeError, match=needle):
        DeformingPart(robot, a, b)


@pytest.mark.parametrize("ab", PARTS)
def test_fk_matches_whole_body_fk(robot, ab):
    part = DeformingPart(robot, *ab)
    rng = np.random.default_rng(3)
    psi = rng.uniform(-0.6, 0.6, robot.n_joints)
    pose = forward_kinematics(robot, psi, head_position=[0.3, -0.2, 0.1])
    st = part_state(part, psi[part.joint_slice])
    F = np.diag([-1.0, -1, 1])
    Rb = pose.link_rotations[part.first_joint - 1] @ F  # Σ_base in the world
    ob = pose.points[part.first_joint]
    world = ob + st.r @ Rb.T
    np.testing.assert_allclose(
        world, pose.points[part.first_joint : part.last_joint + 1], atol=1e-12
    )
    # the control point: joint 2b, or the tail point for a tail part
    np.testing.assert_allclose(ob + Rb @ st.p, pose.points[part.rear_point], atol=1e-12)
    # Σ_end: x along link 2b+1 toward the tail
    R_end_world = Rb @ st.R
    np.testing.assert_allclose(R_end_world, pose.link_rotations[part.last_joint] @ F, atol=1e-12)


@pytest.mark.parametrize("ab", PARTS)
def test_jacobian_finite_differences(robot, ab):
    part = DeformingPart(robot, *ab)
    for q in _configs(part):
        st = part_state(part, q)
        J_fd = np.empty((6, part.n_c))
        for k in range(part.n_c):
            dq = np.zeros(part.n_c)
            dq[k] = H
            sp, sm = part_state(part, q + dq), part_state(part, q - dq)
            J_fd[:3, k] = (sp.p - sm.p) / (2 * H)
            J_fd[3:, k] = log_so3(sp.R @ sm.R.T) / (2 * H)
        np.testing.assert_allclose(st.J, J_fd, atol=1e-8)


@pytest.mark.parametrize("ab", PARTS)
def test_jacobian_derivative_finite_differences(robot, ab):
    part = DeformingPart(robot, *ab)
    for q in _configs(part, seed=1):
        dJ = jacobian_derivative(part_state(part, q))
        for k in range(part.n_c):
            dq = np.zeros(part.n_c)
            dq[k] = H
            fd = (part_state(part, q + dq).J - part_state(part, q - dq).J) / (2 * H)
            np.testing.assert_allclose(dJ[k], fd, atol=1e-7)


def test_straight_part_has_rank_4(robot):
    st = part_state(DeformingPart(robot, 3, 7), np.zeros(9))
    assert np.linalg.matrix_rank(st.J, tol=1e-9) == 4
