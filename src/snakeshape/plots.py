"""Figures for reports (matplotlib, no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .robot import RobotParams

plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 9})


def _equal_3d(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 1e-3
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


def plot_joint_angles(ax, robot: RobotParams, psi: np.ndarray, label: str = "ψ") -> None:
    """Bar chart of joint angles against their limits."""
    j = np.arange(1, robot.n_joints + 1)
    lim = robot.joint_limits
    colors = ["tab:blue" if k % 2 else "tab:orange" for k in j]
    ax.bar(j, psi, color=colors, label=label)
    ax.step(np.r_[j - 0.5, j[-1] + 0.5], np.r_[lim, lim[-1]], "k--", where="post", lw=0.8)
    ax.step(np.r_[j - 0.5, j[-1] + 0.5], -np.r_[lim, lim[-1]], "k--", where="post", lw=0.8)
    ax.set_xlabel("joint (odd: yaw, even: pitch)")
    ax.set_ylabel("angle [rad]")
    ax.set_xticks(j)


def curve_figure(
    path: Path,
    robot: RobotParams,
    curve_points: np.ndarray,
    body_points: np.ndarray,
    psi: np.ndarray,
    title: str = "",
) -> None:
    """3-D curve with the fitted body, and joint angles against limits."""
    fig = plt.figure(figsize=(10, 4.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot(*curve_points.T, "-", color="0.5", lw=2, label="backbone curve")
    ax.plot(*body_points.T, "o-", color="tab:red", ms=3, lw=1, label="body (fitted)")
    ax.plot(*body_points[:1].T, "k^", ms=6, label="head")
    _equal_3d(ax, np.vstack([curve_points, body_points]))
    ax.legend(loc="upper left", fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    plot_joint_angles(ax2, robot, psi)
    ax2.set_title("joint angles (dashed: limits)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def body_before_after_figure(
    path: Path, before: np.ndarray, after: np.ndarray, marks: Sequence[np.ndarray] = ()
) -> None:
    fig = plt.figure(figsize=(6, 4.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*before.T, "o-", color="0.6", ms=3, label="before")
    ax.plot(*after.T, "o-", color="tab:red", ms=3, label="after")
    for m in marks:
        ax.plot(*np.atleast_2d(m).T, "k*", ms=9)
    _equal_3d(ax, np.vstack([before, after]))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
