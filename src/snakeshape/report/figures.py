"""Figures for reports (matplotlib, no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from snakeshape.kinematics.robot import RobotParams

plt.rcParams.update({"figure.dpi": 120, "savefig.dpi": 150, "font.size": 9})

#: One colour per recovery method, shared by every run and study figure (Okabe-Ito palette).
METHOD_COLORS: dict[str, str] = {"shape-shift": "#7f7f7f", "paper": "#0072B2", "auto": "#D55E00"}
#: Display names of the methods (legends, tables).
METHOD_NAMES: dict[str, str] = {
    "shape-shift": "(a) shape shift only",
    "paper": "(b) paper's fixed setting",
    "auto": "(c) automatic planning",
}
#: Short names for crowded axes (tick labels).
METHOD_SHORT: dict[str, str] = {"shape-shift": "shape shift", "paper": "paper", "auto": "auto"}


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


def body_before_after_figure(path: Path, before: np.ndarray, after: np.ndarray) -> None:
    """The body's points before and after, in 3-D."""
    fig = plt.figure(figsize=(6, 4.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*before.T, "o-", color="0.6", ms=3, label="before")
    ax.plot(*after.T, "o-", color="tab:red", ms=3, label="after")
    _equal_3d(ax, np.vstack([before, after]))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def error_figure(path: Path, t: np.ndarray, error: np.ndarray, title: str = "") -> None:
    """Fig. 9(b): components of e_w = w_d - w over time."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
    for i, lab in enumerate(["$e_1$ (x)", "$e_2$ (y)", "$e_3$ (z)"]):
        a1.plot(t, error[:, i] * 1e3, label=lab)
    for i, lab in enumerate(["$e_4$", "$e_5$", "$e_6$"]):
        a2.plot(t, error[:, 3 + i] * 1e3, label=lab)
    a1.set_ylabel("position error [mm]")
    a2.set_ylabel("orientation error [mrad]\n(rotation vector)")
    a2.set_xlabel("time [s]")
    a1.legend(ncol=3, fontsize=7)
    a2.legend(ncol=3, fontsize=7)
    a1.grid(alpha=0.3)
    a2.grid(alpha=0.3)
    if title:
        a1.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def v2_dc_figure(path: Path, t: np.ndarray, v2: np.ndarray, d_c: np.ndarray) -> None:
    """Fig. 9(c): V2 and d_c over time."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.semilogy(t, v2, color="tab:blue")
    ax.set_ylabel("$V_2 = 1/\\det(JJ^T)$", color="tab:blue")
    ax.set_xlabel("time [s]")
    ax2 = ax.twinx()
    ax2.plot(t, d_c, color="tab:red")
    ax2.set_ylabel("$d_c$ [m]", color="tab:red")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def joint_limits_figure(
    path: Path, robot: RobotParams, t: np.ndarray, psi: np.ndarray, joints: Sequence[int]
) -> None:
    """Joint angles of ``joints`` (1-based) over time against their limits."""
    fig, ax = plt.subplots(figsize=(6, 3.4))
    lim = robot.joint_limits
    for j in joints:
        ax.plot(t, psi[:, j - 1] / lim[j - 1], label=f"ψ{j}")
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.axhline(-1.0, color="k", ls="--", lw=0.8)
    ax.set_ylabel("ψ / limit")
    ax.set_xlabel("time [s]")
    ax.legend(ncol=5, fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


PHASE_COLORS = {"shape_shift": "0.92", "local": "#d8ecff", "recovery": "#d8ecff"}


def progress_figure(
    path: Path,
    t: np.ndarray,
    distance: np.ndarray,
    commanded: np.ndarray,
    spans: Sequence[tuple[str, str, float, float]],
    com_distance: np.ndarray | None = None,
    force: np.ndarray | None = None,
    force_label: str = "belly contact force [N]",
    events: Sequence[tuple[float, str]] = (),
) -> None:
    """Distance travelled vs commanded, phases shaded, optional contact force below."""
    rows = 2 if force is not None else 1
    fig, axes = plt.subplots(rows, 1, figsize=(7, 2.6 * rows + 0.4), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for name, mode, t0, t1 in spans:
        for a in axes[:, 0]:
            a.axvspan(t0, t1, color=PHASE_COLORS.get(mode, "0.95"), lw=0)
        ax.text(0.5 * (t0 + t1), 0.97, name, transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=7)  # fmt: skip
    ax.plot(t, commanded, "k--", lw=1, label="commanded (head)")
    ax.plot(t, distance, color="tab:red", lw=1.5, label="robot head")
    if com_distance is not None:
        ax.plot(t, com_distance, color="tab:orange", lw=1, label="centre of mass")
    merged: dict[float, list[str]] = {}
    for te, label in events:  # one label per instant ("stuck 1-2, recover 1-5")
        merged.setdefault(round(te, 3), []).append(label)
    for te, labels in merged.items():
        label = ", ".join(labels)
        for a in axes[:, 0]:
            a.axvline(te, color="tab:purple", lw=0.8, ls=":")
        ax.text(te, 0.02, label, transform=ax.get_xaxis_transform(), fontsize=6,
                rotation=90, color="tab:purple")  # fmt: skip
    ax.set_ylabel("distance [m]")
    ax.legend(loc="center left", fontsize=7)
    if force is not None:
        axes[1, 0].plot(t, force, color="tab:blue", lw=1)
        axes[1, 0].set_ylabel(force_label)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
