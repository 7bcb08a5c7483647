"""Fit quality: how well the discrete body approximates a curve (docs/method.md §3)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.kinematics.curve import Curve
from snakeshape.kinematics.robot import RobotParams, forward_kinematics


class FitError(NamedTuple):
    """Joint-position deviation after the best rigid alignment.

    Attributes:
        max_m, mean_m: max and mean deviation over head, joints and tail [m].
        deviations_m: per point, head to tail.
        body_points: body points moved onto the curve (2n+1, 3).
        curve_points: the matching curve points c(s_h - i l).
    """

    max_m: float
    mean_m: float
    deviations_m: np.ndarray
    body_points: np.ndarray
    curve_points: np.ndarray


def rigid_align(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Kabsch/Procrustes: ``source`` moved by the rotation+translation closest to ``target``."""
    mu_s = source.mean(axis=0)
    mu_t = target.mean(axis=0)
    H = (source - mu_s).T @ (target - mu_t)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d if d != 0 else 1.0])
    R = Vt.T @ D @ U.T
    return (source - mu_s) @ R.T + mu_t


def fit_error(robot: RobotParams, psi: ArrayLike, curve: Curve, s_head: float) -> FitError:
    """Deviation of the body with angles ``psi`` from ``curve`` with the head at ``s_head``.

    The body's head, joints and tail are compared with ``c(s_h - i l)``,
    i = 0..2n, after the best rigid alignment (docs/method.md §3): placing the head on the
    curve without aligning shows a drift that is an artefact, not a fit error.
    """
    body = forward_kinematics(robot, psi).points
    s = s_head - robot.link_length * np.arange(robot.n_links + 1)
    frames = curve.frames(s[::-1])
    pts = frames.points[::-1]
    moved = rigid_align(body, pts)
    dev = np.linalg.norm(moved - pts, axis=1)
    return FitError(float(dev.max()), float(dev.mean()), dev, moved, pts)
