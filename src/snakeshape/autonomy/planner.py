"""Recovery planning: from stuck points to a deforming part and shape target point.

The paper's operator chose the deforming part and p_st by trial and error and
checked them with a kinematic preview (Sect. 4.2). :func:`plan_recovery` does the
same automatically:

1. **Candidates.** Every deforming part of ``spans`` wheel intervals whose range
   covers the stuck interval(s), with the middle joint's target point above the
   chord of the part at each height in ``heights`` (Σ_base: x half the shortened
   chord, as the paper's (0.25, 0, 0.25) for wheels 3-7). Two stuck points inside
   one part get one arch over both: an extra target point above each (V3 summed
   over target points). Options: ``extra_single`` puts an extra target over a
   single stuck point too; ``world_up`` lifts along the world's up (from the head
   IMU) instead of Σ_base z. Both crossed fewer fields in the step-field study.
2. **Preview.** Each candidate runs the kinematic preview from the commanded shape;
   given the contacts now, it also checks that the centre of mass stays over the
   support polygon of the contacts the arch keeps (``support_check``).
3. **Choice.** A candidate passes with no flag (joint limit, excessive input,
   singularity, target below base, centre of mass outside the support) and a lift
   of at least ``min_clearance`` at every stuck point; the first passing candidate
   in candidate order wins: the span of Exp. 4.1 first, the stuck point centred in
   the part.

:func:`paper_plan` is the paper's fixed setting for comparison: the span of
Exp. 4.1 (four wheel intervals, the stuck interval second) and p_st = (0.25, 0, 0.25).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from snakeshape.autonomy.preview import SupportCheck, preview
from snakeshape.autonomy.stuck import StuckPoint
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import SnakeshapeError, require_positive
from snakeshape.kinematics.deforming import F_BASE, DeformingPart
from snakeshape.kinematics.robot import RobotParams, forward_kinematics


@dataclass(frozen=True)
class PlannerSettings:
    """Candidate grid and acceptance thresholds of :func:`plan_recovery`."""

    spans: tuple[int, ...] = (4, 3, 5)
    heights: tuple[float, ...] = (0.25, 0.15)
    min_clearance: float = 0.06
    max_candidates: int = 16
    extra_single: bool = False  # an extra target point over a single stuck point too
    world_up: bool = False  # lift along the world's up (head IMU) instead of Σ_base z
    support_check: bool = True  # flag plans whose preview leaves the CoM off the support
    min_support_margin: float = 0.0  # [m] the flag's threshold
    end_wheel_reach: float = 0.08  # [m] an end wheel this close above ground supports the arch
    base: LocalSettings = field(default_factory=LocalSettings)

    def __post_init__(self) -> None:
        if not self.spans or any(s < 3 for s in self.spans):
            raise SnakeshapeError(
                f"spans must be ≥ 3 wheel intervals (≥ 7 joints), got {self.spans}"
            )
        if not self.heights or any(h <= 0 for h in self.heights):
            raise SnakeshapeError(f"heights must be > 0, got {self.heights}")
        require_positive("min_clearance", self.min_clearance)
        if self.max_candidates < 1:
            raise SnakeshapeError(f"max_candidates must be ≥ 1, got {self.max_candidates}")


class Verdict(enum.StrEnum):
    """What the preview said of a candidate plan."""

    OK = "ok"  # no flag, lifts every stuck point by at least min_clearance
    FLAGGED = "preview flags"  # the preview raised a flag (see RecoveryPlan.flags)
    LOW_LIFT = "lift below min_clearance"  # flag-free, but a stuck point rises too little
    FIXED = "paper setting"  # the paper's fixed setting, not previewed


@dataclass(frozen=True)
class RecoveryPlan:
    """A deforming part and settings, with what the preview said of them."""

    part: DeformingPart
    settings: LocalSettings
    verdict: Verdict
    clearance: float  # smallest lift of a stuck point in the preview [m]
    joint_ratio: float
    flags: tuple[str, ...]
    key: tuple[int, int, float]

    @property
    def passed(self) -> bool:
        return self.verdict in (Verdict.OK, Verdict.FIXED)

    @property
    def reason(self) -> str:
        """Human-readable verdict (for reports; code branches on :attr:`verdict`)."""
        if self.verdict == Verdict.FLAGGED:
            return "preview flags: " + ", ".join(self.flags)
        if self.verdict == Verdict.LOW_LIFT:
            return f"lift {self.clearance:.3f} m below min_clearance at the stuck point"
        return self.verdict.value

    def describe(self) -> str:
        tp = self.settings.target_point
        return (
            f"wheels {self.part.front_wheel}-{self.part.rear_wheel}, p_st = "
            f"({tp[0]:.2f}, {tp[1]:.2f}, {tp[2]:.2f}), lift {self.clearance:.3f} m"
        )


def stuck_joint(point: StuckPoint) -> int:
    """The yaw joint in the middle of the stuck interval (joint 2f+1)."""
    return 2 * point.front_wheel + 1


def _covering_parts(
    robot: RobotParams, points: Sequence[StuckPoint], span: int
) -> list[DeformingPart]:
    n = robot.n_wheels
    lo = min(p.front_wheel for p in points)
    hi = max(p.rear_wheel for p in points)
    parts = []
    for a in range(max(1, hi - span), min(lo, n - 1 - span) + 1):
        b = a + span
        if a <= lo and hi <= b and b <= n - 1:
            parts.append(DeformingPart(robot, a, b))
    # the stuck interval as close to the middle as possible first; on a tie, the part
    # reaching further back (as the paper's wheels 3-7 for a stuck point at 4-5)
    mid = 0.5 * (lo + hi)
    return sorted(parts, key=lambda p: (abs(0.5 * (p.front_wheel + p.rear_wheel) - mid),
                                        -p.rear_wheel))  # fmt: skip


def _lift(robot: RobotParams, part: DeformingPart, psi0: np.ndarray, psi1: np.ndarray,
          joints: Iterable[int]) -> float:  # fmt: skip
    """Smallest rise (Σ_base z) of ``joints`` between two shapes."""
    rises = []
    for q in (psi0, psi1):
        pose = forward_kinematics(robot, q)
        z = pose.link_rotations[part.first_joint - 1][:, 2]
        o = pose.points[part.first_joint]
        rises.append([float((pose.points[j] - o) @ z) for j in joints])
    return float(np.min(np.array(rises[1]) - np.array(rises[0])))


def evaluate_plan(
    robot: RobotParams,
    psi: np.ndarray,
    part: DeformingPart,
    settings: LocalSettings,
    points: Sequence[StuckPoint],
    min_clearance: float,
    support: SupportCheck | None = None,
    key: tuple[int, int, float] | None = None,
) -> RecoveryPlan:
    """Preview one candidate and judge it (``support``: also the static-stability flag).

    ``key``: the candidate's name in a tried-plan list (default: its wheels and target z).
    """
    res = preview(robot, psi, part, settings, duration=settings.T, dt=0.05, support=support)
    m = res.metrics()
    flags = [k for k, v in m["flags"].items() if v]
    joints = [stuck_joint(p) for p in points if part.first_joint < stuck_joint(p) < part.last_joint]
    lift = _lift(robot, part, res.psi[0], res.psi[-1], joints) if joints else 0.0
    verdict = Verdict.OK
    if flags:
        verdict = Verdict.FLAGGED
    elif lift < min_clearance:
        verdict = Verdict.LOW_LIFT
    if key is None:
        key = (part.front_wheel, part.rear_wheel, round(settings.target_point[2], 3))
    return RecoveryPlan(
        part, settings, verdict, lift, float(m["max_joint_ratio"]), tuple(flags), key
    )


def plan_recovery(
    robot: RobotParams,
    psi: np.ndarray,
    points: Sequence[StuckPoint],
    settings: PlannerSettings | None = None,
    exclude: Iterable[tuple[int, int, float]] = (),
    up: np.ndarray | None = None,
    support: SupportCheck | None = None,
) -> list[RecoveryPlan]:
    """Ranked recovery plans for ``points`` (passing plans first, best first).

    Args:
        up: the world's up direction in the head link's frame (from the head IMU:
            ``R_head^T e_z``). Target points are then placed above the part in the
            world's sense, not along a tilted Σ_base z; None assumes the head level.
        support: the contacts and head attitude now; with ``settings.support_check``
            a plan whose preview leaves the centre of mass outside the support
            polygon is flagged (``com_outside_support``) and rejected.
    """
    s = settings or PlannerSettings()
    if not points:
        raise SnakeshapeError("plan_recovery needs at least one stuck point")
    l = robot.link_length
    banned = set(exclude)
    plans: list[RecoveryPlan] = []
    tried = 0
    for span in s.spans:
        for part in _covering_parts(robot, points, span):
            for h in s.heights:
                key = (part.front_wheel, part.rear_wheel, round(h, 3))
                if key in banned or tried >= s.max_candidates:
                    continue
                tried += 1
                fwd, lift = _directions(robot, part, psi, up if s.world_up else None)
                chord = (part.n_c - 3) * l  # the part after the pull shortens it by 2l

                def at(frac: float, fwd=fwd, lift=lift, chord=chord, h=h) -> tuple:
                    return tuple(float(c) for c in fwd * (frac * chord) + lift * h)

                extras = (
                    tuple(
                        (j, at((j - part.first_joint) / (part.n_c - 1)))
                        for j in (stuck_joint(p) for p in points)
                        if part.first_joint < j < part.last_joint and j != part.middle_joint
                    )
                    if (len(points) > 1 or s.extra_single)
                    else ()
                )
                ls = replace(s.base, target_point=at(0.5), extra_targets=extras)
                chk = None
                if support is not None and s.support_check:
                    chk = replace(support, min_margin=s.min_support_margin)
                # keyed by the candidate's height, as ``exclude`` is (the target's z
                # differs from it where the lift is not along Σ_base z)
                plans.append(evaluate_plan(robot, psi, part, ls, points, s.min_clearance, chk, key))
    # passing plans first, in candidate order: the paper's span first, the stuck point
    # centred. (Ranking by lift instead, highest or lowest arch first, crossed fewer
    # fields in the step-field study: other spans tipped the robot over.)
    plans.sort(key=lambda p: not p.passed)
    return plans


LOW_LIFT_FLOOR = 0.015  # [m] a low-lift fallback must raise the stuck point at least this


def choose_plan(
    robot: RobotParams,
    psi: np.ndarray,
    points: Sequence[StuckPoint],
    settings: PlannerSettings | None = None,
    exclude: Iterable[tuple[int, int, float]] = (),
    up: np.ndarray | None = None,
    support: SupportCheck | None = None,
) -> RecoveryPlan | None:
    """The automatic method's plan for ``points``: the one rule of the field supervisor
    and the console's Suggest.

    :func:`plan_recovery` on all stuck points, or, when no part covers them all, on the
    strongest alone; the first plan that passes; else (next to a part's end a stuck
    point cannot rise much) the flag-free plan with the highest lift above
    :data:`LOW_LIFT_FLOOR`; None when there is none. ``exclude``: keys of plans
    already tried at this stuck state; ``psi``: the commanded shape local control
    will start from.
    """
    if not points:
        return None
    plans = plan_recovery(robot, psi, points, settings, exclude, up, support)
    if not plans and len(points) > 1:  # no single arch covers both: strongest first
        plans = plan_recovery(robot, psi, points[:1], settings, exclude, up, support)
    passing = [p for p in plans if p.passed]
    if passing:
        return passing[0]
    low = [p for p in plans if p.verdict == Verdict.LOW_LIFT and p.clearance > LOW_LIFT_FLOOR]
    return max(low, key=lambda p: p.clearance) if low else None


def _directions(
    robot: RobotParams, part: DeformingPart, psi: np.ndarray, up: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """In Σ_base: the unit chord toward the rear-end wheel, and the lift direction.

    The lift is the world's up made orthogonal to the chord (Σ_base z when level).
    """
    pose = forward_kinematics(robot, psi)  # head frame
    Rb = pose.link_rotations[part.first_joint - 1] @ F_BASE
    chord = Rb.T @ (pose.points[part.last_joint] - pose.points[part.first_joint])
    fwd = chord / max(float(np.linalg.norm(chord)), 1e-9)
    u = Rb.T @ (np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=float))
    u = u - (u @ fwd) * fwd
    nu = float(np.linalg.norm(u))
    lift = u / nu if nu > 1e-6 else np.array([0.0, 0.0, 1.0])
    return fwd, lift


def paper_plan(
    robot: RobotParams, point: StuckPoint, base: LocalSettings | None = None
) -> RecoveryPlan | None:
    """The paper's fixed setting placed at ``point`` (span 4, stuck interval second).

    Returns None where no such part fits (stuck at the head or at the tail link).
    """
    n = robot.n_wheels
    a = min(max(1, point.front_wheel - 1), n - 5)
    b = a + 4
    if a < 1 or b > n - 1 or not (a <= point.front_wheel and point.rear_wheel <= b):
        return None
    ls = replace(base or LocalSettings(), target_point=(0.25, 0.0, 0.25), extra_targets=())
    part = DeformingPart(robot, a, b)
    return RecoveryPlan(part, ls, Verdict.FIXED, float("nan"), float("nan"), (), (a, b, 0.25))
