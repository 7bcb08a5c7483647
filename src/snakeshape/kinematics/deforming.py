"""The deforming part and its kinematics in Σ_base (paper Sect. 3.2, Eq. 6; docs/method.md §4).

The deforming part runs from the pitch joint of its front-end wheel ``a`` to the
pitch joint of its rear-end wheel ``b``: joints ``2a..2b``, ``n_c = 2(b-a)+1``.
Σ_base has its origin on joint ``2a``, x along link ``2a`` toward the tail, z up,
y = z × x; Σ_end is the same construction on joint ``2b`` with x along link
``2b+1``. In Σ_base (B = I, r = 0 at joint 2a), for each deforming joint k:
axis ``a_k = B e_z`` (yaw) or ``-B e_y`` (pitch); ``B ← B Rz(ψ_k)`` or
``B Ry(-ψ_k)``; ``r ← r + l B e_x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.robot import RobotParams
from snakeshape.kinematics.so3 import cross_rows

F_BASE = np.diag([-1.0, -1.0, 1.0])
"""Σ_base = R_{2a} F_BASE in the world (x toward the tail, y right, z up); docs/method.md §4."""


@dataclass(frozen=True)
class DeformingPart:
    """Deforming part between front-end wheel ``front_wheel`` and rear-end wheel ``rear_wheel``.

    The paper's Exp. 4.1 uses wheels 3-7: joints 6-14, ``n_c = 9``, middle joint 10.
    A **tail part** (``rear_wheel = n``, beyond the paper; docs/method.md §4) ends at the
    tail wheel: joints ``2a..2n-1`` deform, the control point is the tail point and
    there is no trailing part.
    """

    robot: RobotParams
    front_wheel: int
    rear_wheel: int

    def __post_init__(self) -> None:
        n = self.robot.n_wheels
        a, b = self.front_wheel, self.rear_wheel
        for name, v in (("front_wheel", a), ("rear_wheel", b)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise SnakeshapeError(f"{name} must be an integer wheel number, got {v!r}")
        if not 1 <= a <= n - 1:
            raise SnakeshapeError(
                f"front_wheel must be in [1, {n - 1}] (wheel on a pitch joint), got {a}"
            )
        if not 1 <= b <= n:
            raise SnakeshapeError(
                f"rear_wheel must be in [4, {n}] (wheel {n} is the tail wheel); got {b}"
            )
        if b - a < 3:
            raise SnakeshapeError(
                f"the deforming part needs at least 6 joints (rear_wheel - front_wheel ≥ 3); "
                f"wheels {a}-{b} give {max(0, 2 * (b - a) + (b < n))}"
            )

    @property
    def tail(self) -> bool:
        """Whether the part ends at the tail wheel (no trailing part)."""
        return self.rear_wheel == self.robot.n_wheels

    @property
    def first_joint(self) -> int:
        """1-based index of the first deforming joint (2a)."""
        return 2 * self.front_wheel

    @property
    def last_joint(self) -> int:
        """1-based index of the last deforming joint (2b; 2n-1 for a tail part)."""
        return min(2 * self.rear_wheel, self.robot.n_joints)

    @property
    def rear_point(self) -> int:
        """Index of the control point among the body's points (joint 2b; 2n: the tail)."""
        return 2 * self.rear_wheel

    @property
    def n_links(self) -> int:
        """Links between joint 2a and the control point, ``2(b-a)``."""
        return 2 * (self.rear_wheel - self.front_wheel)

    @property
    def n_c(self) -> int:
        return self.last_joint - self.first_joint + 1

    @property
    def middle_index(self) -> int:
        """0-based index in the part of the middle joint (the ((n_c+1)/2)-th; for a tail
        part the joint half way to the tail point)."""
        return self.n_links // 2

    @property
    def middle_joint(self) -> int:
        return self.first_joint + self.middle_index

    @property
    def joint_slice(self) -> slice:
        """0-based slice of the full joint vector covered by the part."""
        return slice(self.first_joint - 1, self.last_joint)

    def leading_joints(self) -> slice:
        return slice(0, self.first_joint - 1)

    def trailing_joints(self) -> slice:
        return slice(self.last_joint, self.robot.n_joints)

    def limits(self) -> np.ndarray:
        return self.robot.joint_limits[self.joint_slice]


class PartState(NamedTuple):
    """Kinematics of the deforming part at one configuration, all in Σ_base.

    Attributes:
        r: ``(n_c, 3)`` joint positions (r[0] = 0 is joint 2a; r[-1] is the control point
            except for a tail part, whose control point lies one link past it).
        axes: ``(n_c, 3)`` joint axes.
        frames: ``(n_c, 3, 3)`` frame B after each joint (frames[-1] is Σ_end).
        p: control point position (joint 2b; the tail point for a tail part).
        R: control point orientation (Σ_end).
        J: ``(6, n_c)`` geometric Jacobian, rows [v; ω].
    """

    r: np.ndarray
    axes: np.ndarray
    frames: np.ndarray
    p: np.ndarray
    R: np.ndarray
    J: np.ndarray


def chain_kinematics(
    psi: np.ndarray, first_is_pitch: bool, link_length: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, axes and frames along a joint chain starting at Σ_base.

    Returns ``r`` (m+1, 3): joint positions and the point one link past the last
    joint; ``axes`` (m, 3); ``frames`` (m, 3, 3): B after each joint.
    Scalar arithmetic on Python floats: for short chains this beats small numpy ops.
    """
    l = link_length
    x0, x1, x2 = 1.0, 0.0, 0.0
    y0, y1, y2 = 0.0, 1.0, 0.0
    z0, z1, z2 = 0.0, 0.0, 1.0
    rx = ry = rz = 0.0
    m = len(psi)
    r_out = [0.0] * (3 * (m + 1))
    a_out = [0.0] * (3 * m)
    f_out = [0.0] * (9 * m)
    pitch = first_is_pitch
    for k in range(m):
        q = float(psi[k])
        c, s = math.cos(q), math.sin(q)
        if pitch:
            a_out[3 * k : 3 * k + 3] = (-y0, -y1, -y2)
            # B Ry(-q): x' = c x + s z, z' = -s x + c z
            x0, x1, x2, z0, z1, z2 = (
                c * x0 + s * z0,
                c * x1 + s * z1,
                c * x2 + s * z2,
                -s * x0 + c * z0,
                -s * x1 + c * z1,
                -s * x2 + c * z2,
            )
        else:
            a_out[3 * k : 3 * k + 3] = (z0, z1, z2)
            # B Rz(q): x' = c x + s y, y' = -s x + c y
            x0, x1, x2, y0, y1, y2 = (
                c * x0 + s * y0,
                c * x1 + s * y1,
                c * x2 + s * y2,
                -s * x0 + c * y0,
                -s * x1 + c * y1,
                -s * x2 + c * y2,
            )
        f_out[9 * k : 9 * k + 9] = (x0, y0, z0, x1, y1, z1, x2, y2, z2)
        rx += l * x0
        ry += l * x1
        rz += l * x2
        r_out[3 * k + 3 : 3 * k + 6] = (rx, ry, rz)
        pitch = not pitch
    return (
        np.array(r_out).reshape(m + 1, 3),
        np.array(a_out).reshape(m, 3),
        np.array(f_out).reshape(m, 3, 3),
    )  # fmt: skip


def part_state(part: DeformingPart, psi_c: np.ndarray) -> PartState:
    """Forward kinematics and the 6×n_c geometric Jacobian in Σ_base (Eq. 6).

    Column k: ``J_k = [a_k × (p - r_k); a_k]``.
    """
    psi_c = np.asarray(psi_c, dtype=float)
    if psi_c.shape != (part.n_c,):
        raise SnakeshapeError(f"psi_c must have shape ({part.n_c},), got {psi_c.shape}")
    r_all, axes, frames = chain_kinematics(psi_c, True, part.robot.link_length)
    r = r_all[:-1]
    p = (r_all[-1] if part.tail else r[-1]).copy()
    d = p - r
    J = np.empty((6, part.n_c))
    J[0] = axes[:, 1] * d[:, 2] - axes[:, 2] * d[:, 1]
    J[1] = axes[:, 2] * d[:, 0] - axes[:, 0] * d[:, 2]
    J[2] = axes[:, 0] * d[:, 1] - axes[:, 1] * d[:, 0]
    J[3:] = axes.T
    return PartState(r, axes, frames, p, frames[-1], J)


def jacobian_derivative(state: PartState) -> np.ndarray:
    """∂J/∂ψ as ``(n_c, 6, n_c)``: ``dJ[k] = ∂J/∂ψ_k`` (docs/method.md §5).

    For k ≤ i: ∂J_i/∂ψ_k = [a_k × J_v,i; a_k × a_i]; for k > i: [a_i × J_v,k; 0].
    """
    a = state.axes
    Jv = state.J[:3].T
    n = a.shape[0]
    ak = a[:, None, :]
    c_v = cross_rows(ak, Jv[None, :, :])  # [k, i] = a_k × Jv_i
    c_w = cross_rows(ak, a[None, :, :])  # a_k × a_i
    c_t = cross_rows(a[None, :, :], Jv[:, None, :])  # [k, i] = a_i × Jv_k
    upper = np.triu(np.ones((n, n), dtype=bool))  # k ≤ i
    dv = np.where(upper[:, :, None], c_v, c_t)
    dw = np.where(upper[:, :, None], c_w, 0.0)
    return np.concatenate([dv, dw], axis=2).transpose(0, 2, 1)
