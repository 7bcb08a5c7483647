"""Rebuild the target curve from joint angles (paper Eq. 17, docs/method.md §6)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.kinematics.robot import RobotParams, check_joint_vector
from snakeshape.kinematics.track import CurvatureTrack


def reconstruct_track(robot: RobotParams, psi: ArrayLike, s_head: float) -> CurvatureTrack:
    """Piecewise-constant curve whose Eq. 3 angles are exactly ``psi`` (Eq. 17).

    κ_y = -ψ_{2i-1}/(2l) on (s_h - 2il, s_h - 2(i-1)l], i = 1..n;
    κ_p = -ψ_{2i}/(2l) on (s_h - (2i+1)l, s_h - (2i-1)l], i = 1..n-1; κ_p = 0
    elsewhere. Each segment is its joint's Eq. 3 window, so shape shift resumes
    from the current shape without a jump. Cells are one link long, head cell
    ``(s_h - l, s_h]`` last.
    """
    q = check_joint_vector(robot, psi)
    n, l = robot.n_wheels, robot.link_length
    m = np.arange(2 * n)[::-1]  # cell m = (s_h-(m+1)l, s_h-ml], ordered tail → head
    edges = s_head - l * np.arange(2 * n, -1, -1, dtype=float)
    ky = -q[2 * (m // 2)] / (2 * l)  # joint 2i-1 with i = m//2 + 1 → index 2(m//2)
    i_p = (m + 1) // 2  # pitch joint 2i for 1 ≤ m ≤ 2n-2
    kp = np.where((m >= 1) & (m <= 2 * n - 2), -q[np.clip(2 * i_p - 1, 0, 2 * n - 2)], 0.0)
    kp = kp / (2 * l)
    return CurvatureTrack(edges, ky, kp)
