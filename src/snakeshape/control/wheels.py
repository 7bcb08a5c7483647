"""General wheel rule for local body shape control (docs/method.md §3, all modes).

A wheel's rolling speed is its axle centre's velocity along the link's x axis
(toward the head), minus/plus ``l_w`` times the link's yaw rate for left/right;
the motor command is rolling speed / r_w minus the link's pitch rate about the
axle (the motor turns the wheel relative to its link). Velocities come from the
chain kinematics in Σ_base with the base (front-end wheel of the deforming part)
held still, which is what local control assumes. In shape shift on a fixed curve
the rule reduces to Eq. 5.
"""

from __future__ import annotations

import numpy as np

from snakeshape.control import kernels
from snakeshape.kinematics.deforming import DeformingPart, chain_kinematics
from snakeshape.kinematics.so3 import cross_rows


def local_wheel_speeds(
    part: DeformingPart, psi: np.ndarray, psi_dot: np.ndarray, backend: str = "auto"
) -> np.ndarray:
    """Motor speeds ``(n, 2)`` [rad/s] (left, right) with the leading part held still.

    Args:
        part: the deforming part (its front-end wheel is the fixed base).
        psi: full joint vector (2n-1,).
        psi_dot: full joint-rate vector (2n-1,); leading entries are ignored.
        backend: "numpy", "numba" (:func:`snakeshape.control.kernels.wheel_speeds`) or
            "auto" (numba when installed); both give the same speeds (tested).
    """
    robot = part.robot
    if backend != "numpy" and kernels.AVAILABLE:
        j0 = part.first_joint - 1
        return kernels.wheel_speeds(
            np.ascontiguousarray(psi[j0:], dtype=float),
            np.ascontiguousarray(psi_dot[j0:], dtype=float), part.front_wheel, robot.n_wheels,
            robot.link_length, robot.wheel_offset, robot.wheel_radius,
        )  # fmt: skip
    n = robot.n_wheels
    j0 = part.first_joint - 1  # 0-based index of joint 2a
    q = psi[j0:]
    dq = psi_dot[j0:]
    r, axes, frames = chain_kinematics(q, True, robot.link_length)
    # frames[k] is the link after chain joint k; r[k] joint k, r[-1] the tail point
    wa = axes * dq[:, None]
    omega = np.cumsum(wa, axis=0)  # angular velocity of the link after joint k
    W = np.zeros_like(r)
    C = np.zeros_like(r)
    W[1:] = omega
    C[1:] = np.cumsum(cross_rows(wa, r[:-1]), axis=0)
    vel = cross_rows(W, r) - C  # velocity of each chain point
    speeds = np.zeros((n, 2))
    a = part.front_wheel
    # chain index of joint 2j for wheels a..n-1; the tail wheel sits at the chain's end
    k = np.append(2 * np.arange(a, n) - 1 - j0, -1)
    vk = vel[k].copy()
    vk[-1] = vel[-1]
    wk = np.vstack([omega[k[:-1]], omega[-1:]])
    Bk = np.concatenate([frames[k[:-1]], frames[-1:]])
    roll = -np.einsum("ij,ij->i", vk, Bk[:, :, 0])
    yaw = np.einsum("ij,ij->i", wk, Bk[:, :, 2])
    pitch = -np.einsum("ij,ij->i", wk, Bk[:, :, 1])
    lw, rw = robot.wheel_offset, robot.wheel_radius
    speeds[a - 1 :, 0] = (roll - lw * yaw) / rw - pitch
    speeds[a - 1 :, 1] = (roll + lw * yaw) / rw - pitch
    return speeds
