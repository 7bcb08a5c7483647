"""The general wheel rule: velocities checked against finite differences of the FK,
and the compiled backend against numpy."""

import numpy as np
import pytest

from snakeshape.control import kernels
from snakeshape.control.wheels import local_wheel_speeds
from snakeshape.kinematics.deforming import DeformingPart, chain_kinematics
from snakeshape.kinematics.so3 import log_so3

PARTS = [(3, 7), (1, 4), (2, 8), (5, 8)]
H = 1e-6


def _fd_speeds(robot, part, psi, dpsi):
    """The rule's formula with axle velocity and link angular velocity by central FD."""
    j0 = part.first_joint - 1
    l, lw, rw = robot.link_length, robot.wheel_offset, robot.wheel_radius

    def chain(q):
        return chain_kinematics(q[j0:], True, l)

    rp, _, fp = chain(psi + H * dpsi)
    rm, _, fm = chain(psi - H * dpsi)
    r0, _, f0 = chain(psi)
    out = np.zeros((robot.n_wheels, 2))
    for j in range(part.front_wheel, robot.n_wheels + 1):
        k = 2 * (j - part.front_wheel) if j < robot.n_wheels else -1
        pk = k if j < robot.n_wheels else len(r0) - 1
        fk = k if j < robot.n_wheels else len(f0) - 1
        v = (rp[pk] - rm[pk]) / (2 * H)
        w = log_so3(fp[fk] @ fm[fk].T) / (2 * H)  # world-side angular velocity
        B = f0[fk]
        roll, yaw, pitch = -(v @ B[:, 0]), w @ B[:, 2], -(w @ B[:, 1])
        out[j - 1] = [(roll - lw * yaw) / rw - pitch, (roll + lw * yaw) / rw - pitch]
    return out


@pytest.mark.parametrize("a,b", PARTS)
def test_wheel_rule_matches_finite_differences(robot, a, b):
    part = DeformingPart(robot, a, b)
    rng = np.random.default_rng(a * 10 + b)
    for _ in range(6):
        psi = rng.uniform(-0.6, 0.6, robot.n_joints)
        dpsi = rng.normal(size=robot.n_joints)
        np.testing.assert_allclose(
            local_wheel_speeds(part, psi, dpsi, backend="numpy"),
            _fd_speeds(robot, part, psi, dpsi), atol=1e-6,
        )  # fmt: skip


@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")
@pytest.mark.parametrize("a,b", PARTS)
def test_compiled_wheel_rule_matches_numpy(robot, a, b):
    part = DeformingPart(robot, a, b)
    rng = np.random.default_rng(a + 100 * b)
    for _ in range(6):
        psi = rng.uniform(-1.0, 1.0, robot.n_joints)
        dpsi = rng.normal(size=robot.n_joints)
        np.testing.assert_allclose(
            local_wheel_speeds(part, psi, dpsi, backend="numba"),
            local_wheel_speeds(part, psi, dpsi, backend="numpy"), atol=1e-12,
        )  # fmt: skip
