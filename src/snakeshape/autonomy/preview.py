"""Kinematic preview of local body shape control (paper Sect. 4.2).

The paper's operator simulated each setting on a PC before sending it to the
robot: joint angles integrated by the Euler method from the computed inputs. Here
the preview runs the very :class:`~snakeshape.control.controller.SnakeController` a robot
would run, against ideal servos (measured = commanded), and reports what an
operator checks: errors, d_c(t), V2(t), joint margin, joint speeds, and flags.

Beyond the paper: given the contacts at the start (:class:`SupportCheck`), the
preview also checks static stability along the way (flag ``com_outside_support``):
the body placed by the head IMU's orientation (the leading part is held in local
mode), the contacts those of the start minus the ones the arch lifts (the wheels
strictly inside the deforming part and the undersides of its links) plus the
part's two end wheels where they can reach the ground (``SupportCheck.end_reach``:
the arch stands on them, pressing them down), and the
centre of mass's margin to their support polygon
(:func:`~snakeshape.autonomy.stability.static_stability`) sampled every
``SupportCheck.every`` seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control.controller import SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import require_positive
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams, check_joint_vector


@dataclass(frozen=True)
class SupportCheck:
    """What the static-stability flag needs: the start's contacts and the head's attitude.

    Attributes:
        wheel_contact: bool (n+1, 2) (pair 0 = the head's dummy pair), at the start.
        link_contact: bool (2n,) link undersides in contact at the start.
        head_quat: head IMU orientation (w, x, y, z); None: level.
        end_reach: bool (n+1, 2): wheels close enough above the terrain to be pressed
            onto it (the part's end wheels count as contacts where True); None: none.
        min_margin: the flag is raised when the margin falls below this [m].
        every: sampling interval of the check [s].
    """

    wheel_contact: Any
    link_contact: Any
    head_quat: Any = None
    end_reach: Any = None
    min_margin: float = 0.0
    every: float = 0.5


def support_margins(
    robot: RobotParams, part: DeformingPart, psi: np.ndarray, check: SupportCheck, dt: float
) -> np.ndarray:
    """Static stability margin [m] at every ``check.every`` s of a previewed shape sequence."""
    from snakeshape.autonomy import support_kernel as _support
    from snakeshape.autonomy.stability import BodyGeometry, quat_to_rotation, static_stability

    wc = np.array(check.wheel_contact, dtype=bool)
    lc = np.array(check.link_contact, dtype=bool)
    a, b = part.front_wheel, part.rear_wheel
    wc[a + 1 : b] = False  # the arch lifts the wheels inside the part
    lc[2 * a : 2 * b] = False  # and the undersides of links 2a+1 .. 2b
    if check.end_reach is not None:  # it stands on its end wheels where they reach ground
        reach = np.asarray(check.end_reach, dtype=bool)
        wc[a] |= reach[a]
        wc[b] |= reach[b]
    stride = max(1, int(round(check.every / dt)))
    ks = list(range(0, len(psi), stride))
    if ks[-1] != len(psi) - 1:
        ks.append(len(psi) - 1)
    if _support.AVAILABLE:  # compiled: the same margins (tested), a fraction of the time
        R0 = np.eye(3) if check.head_quat is None else quat_to_rotation(check.head_quat)
        return _support.support_margins(psi[ks], R0, robot.link_length, robot.wheel_offset,
                                        robot.wheel_radius, wc, lc, BodyGeometry())  # fmt: skip
    out = np.empty(len(ks))
    for i, k in enumerate(ks):
        st = static_stability(robot, psi[k], wc, lc, check.head_quat)
        out[i] = st.margin if math.isfinite(st.margin) else -math.inf
    return out


@dataclass(frozen=True)
class PreviewSummary:
    """The summary of a preview; ``flags`` names the raised flags, ``checked`` all."""

    max_position_error_m: float
    max_orientation_error_rad: float
    d_c_initial_m: float
    d_c_at_T_m: float
    d_c_final_m: float
    v2_min: float
    v2_max: float
    max_joint_ratio: float
    min_joint_margin_rad: float
    max_joint_speed_rad_s: float
    middle_height_initial_m: float
    middle_height_final_m: float
    min_sigma: float
    singular_start: bool
    flags: tuple[str, ...]
    checked: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.flags

    def to_json(self) -> dict[str, Any]:
        """The documented JSON form: the numbers, ``flags`` as {name: bool}, ``ok``."""
        d: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("flags", "checked")
        }
        d["flags"] = {k: k in self.flags for k in self.checked}
        d["ok"] = self.ok
        return d


@dataclass
class PreviewResult:
    """Time series and summary of a kinematic preview (arrays indexed by period)."""

    robot: RobotParams
    part: DeformingPart
    settings: LocalSettings
    t: np.ndarray
    psi: np.ndarray  # (N+1, 2n-1), includes the start
    error: np.ndarray  # (N, 6)
    d_c: np.ndarray
    V: np.ndarray
    V2: np.ndarray
    sigma_min: np.ndarray
    u: np.ndarray  # (N, n_c)
    speed_scale: np.ndarray
    middle_height: np.ndarray
    flags: dict[str, bool] = field(default_factory=dict)

    @property
    def joint_ratio(self) -> np.ndarray:
        return np.max(np.abs(self.psi) / self.robot.joint_limits, axis=1)

    def summary(self) -> PreviewSummary:
        """What an operator checks, as a frozen record (JSON: :meth:`PreviewSummary.to_json`)."""
        T = self.settings.T
        k_T = int(np.argmin(np.abs(self.t - T)))
        return PreviewSummary(
            max_position_error_m=float(np.max(np.linalg.norm(self.error[:, :3], axis=1))),
            max_orientation_error_rad=float(np.max(np.linalg.norm(self.error[:, 3:], axis=1))),
            d_c_initial_m=float(self.d_c[0]),
            d_c_at_T_m=float(self.d_c[k_T]),
            d_c_final_m=float(self.d_c[-1]),
            v2_min=float(np.min(self.V2)),
            v2_max=float(np.max(self.V2)),
            max_joint_ratio=float(np.max(self.joint_ratio)),
            min_joint_margin_rad=float(np.min(self.robot.joint_limits - np.abs(self.psi))),
            max_joint_speed_rad_s=float(np.max(np.abs(self.u))),
            middle_height_initial_m=float(self.middle_height[0]),
            middle_height_final_m=float(self.middle_height[-1]),
            min_sigma=float(np.min(self.sigma_min)),
            singular_start=bool(self.sigma_min[0] < self.settings.sigma_eps),
            flags=tuple(sorted(k for k, v in self.flags.items() if v)),
            checked=tuple(sorted(self.flags)),
        )

    def metrics(self) -> dict[str, Any]:
        """:meth:`summary` as JSON (the preview command's ``metrics.json``)."""
        return self.summary().to_json()


def preview(
    robot: RobotParams,
    psi0: ArrayLike,
    part: DeformingPart,
    settings: LocalSettings,
    duration: float | None = None,
    dt: float = 0.05,
    joint_margin: float = 0.05,
    v2_limit: float = 1e8,
    support: SupportCheck | None = None,
) -> PreviewResult:
    """Simulate local control from ``psi0`` with ideal servos (Euler, period ``dt``).

    Flags: ``excessive_input`` (a joint speed had to be scaled to the servo limit),
    ``joint_limit`` (a joint came within ``joint_margin`` of its limit),
    ``singularity`` (V2 above ``v2_limit`` or σ_min under the damping threshold
    after the first second; a straight start is always singular and is damped),
    ``target_below_base`` (p_st under Σ_base's xy-plane), ``target_unreachable``
    (:func:`target_unreachable`), and with ``support``
    ``com_outside_support`` (the margin fell below ``support.min_margin``; module doc).
    """
    q0 = check_joint_vector(robot, psi0, "psi0")
    require_positive("dt", dt)
    dur = settings.T if duration is None else require_positive("duration", duration)
    steps = max(1, int(round(dur / dt)))
    sets = replace(settings, switch_back_after=None)
    ctl = SnakeController.from_joint_angles(robot, q0, dt)
    ctl.start_local(part, sets, force=True)
    ro = ctl.rollout_local(steps)  # the controller's own periods, ideal servos
    psi, err, d_c, V, V2, smin, u, scale = (
        ro.psi,
        ro.error,
        ro.d_c,
        ro.V,
        ro.V2,
        ro.sigma_min,
        ro.u,
        ro.speed_scale,
    )
    t = dt * np.arange(steps)
    heights = ro.middle_height
    settle = min(steps - 1, int(round(1.0 / dt)))
    flags = {
        "excessive_input": bool(np.any(scale < 1.0)),
        "joint_limit": bool(np.any(robot.joint_limits - np.abs(psi) < joint_margin)),
        # a straight start is singular (rank 4) and handled by damping: judge after 1 s
        "singularity": bool(
            np.any(V2[settle:] > v2_limit) or np.any(smin[settle:] < sets.sigma_eps)
        ),
        "target_below_base": settings.target_point[2] < 0.0,
        "target_unreachable": target_unreachable(robot, part, settings.target_point, d_c),
    }
    if support is not None:
        margins = support_margins(robot, part, psi, support, dt)
        flags["com_outside_support"] = bool(np.min(margins) < support.min_margin)
    return PreviewResult(
        robot, part, settings, t, psi, err, d_c, V, V2, smin, u, scale, heights, flags
    )


def target_unreachable(
    robot: RobotParams, part: DeformingPart, target: ArrayLike, d_c: np.ndarray
) -> bool:
    """True when the part cannot approach p_st: it lies more than one link beyond the
    middle joint's reach from Σ_base (``(middle - first joint) · l``), or the preview
    closed less than a tenth of a distance d_c that started above two links.

    p_st only attracts the middle joint through the null space (V3), so a point
    somewhat out of reach still shapes a useful arch; one metres away does not.
    """
    l = robot.link_length
    reach = (part.middle_joint - part.first_joint) * l
    far = float(np.linalg.norm(np.asarray(target, dtype=float))) > reach + l
    stalled = bool(d_c.size) and d_c[0] > 2 * l and d_c[-1] > 0.9 * d_c[0]
    return bool(far or stalled)
