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
   singularity, target below base, centre of mass outside the support, a part of
   the body outside the arch pressed into the mapped ground or a located obstacle)
   and a lift of at least ``min_clearance`` at every stuck point; the first passing
   candidate in candidate order wins: the span of Exp. 4.1 first, the stuck point
   centred in the part.
4. **Several parts** (docs/method.md §4c). When no single arch passes for two or
   more stuck points, :func:`multi_part_plans` splits them head to tail into groups,
   gives each group a disjoint part, and previews the parts together; each part
   behind the first aims at its stuck point fixed in the world (it slides toward the
   head while the parts ahead contract), and the lift is measured under each stuck
   point's place in the world.

:func:`paper_plan` is the paper's fixed setting for comparison: the span of
Exp. 4.1 (four wheel intervals, the stuck interval second) and p_st = (0.25, 0, 0.25).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from snakeshape.autonomy.preview import SupportCheck, TerrainCheck, preview
from snakeshape.autonomy.stuck import StuckPoint
from snakeshape.control.controller import SnakeController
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
    terrain_check: bool = True  # flag plans that press the body outside the arch into the ground
    multi_part: bool = True  # several disjoint parts where no single arch passes
    #: parts ending at the tail wheel (no trailing part), previewed after every other
    #: candidate. Off by default: measured in docs/method.md §4, "Tail parts"
    tail_parts: bool = False
    max_multi_candidates: int = 8
    #: target-trajectory durations T [s] (Eq. 15) tried per candidate, shortest first:
    #: the first whose preview passes is kept; () tries ``base.T`` only (the paper's
    #: setting always keeps ``base.T``). Measured: docs/stepfield.md, "Shorter recoveries"
    durations: tuple[float, ...] = ()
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
        if self.max_multi_candidates < 0:
            raise SnakeshapeError(
                f"max_multi_candidates must be ≥ 0, got {self.max_multi_candidates}"
            )
        if any(not (d > 0 and np.isfinite(d)) for d in self.durations):
            raise SnakeshapeError(f"durations must be finite and > 0 s, got {self.durations}")
        object.__setattr__(self, "durations", tuple(sorted(float(d) for d in self.durations)))


class Verdict(enum.StrEnum):
    """What the preview said of a candidate plan."""

    OK = "ok"  # no flag, lifts every stuck point by at least min_clearance
    FLAGGED = "preview flags"  # the preview raised a flag (see RecoveryPlan.flags)
    LOW_LIFT = "lift below min_clearance"  # flag-free, but a stuck point rises too little
    FIXED = "paper setting"  # the paper's fixed setting, not previewed


PlanKey = tuple[float, ...]
"""A plan's name in a tried-plan list: (front, rear, height) of one part, then
(front, rear) of each further part."""

Point = tuple[float, float, float]


def plan_key(parts: Sequence[DeformingPart], height: float) -> PlanKey:
    """The tried-plan name of ``parts`` (head to tail) lifting to ``height`` [m]."""
    key: PlanKey = (parts[0].front_wheel, parts[0].rear_wheel, round(height, 3))
    return key + tuple(float(w) for q in parts[1:] for w in (q.front_wheel, q.rear_wheel))


def start_parts(
    controller: SnakeController,
    part: DeformingPart,
    settings: LocalSettings,
    more: Sequence[tuple[DeformingPart, Point]] = (),
    force: bool = False,
) -> None:
    """Start local control of ``part`` (``settings``, its extra targets kept) and the
    ``more`` parts behind it, switch back left to the caller (plans and the console's
    Execute alike)."""
    ls = replace(settings, switch_back_after=None)
    if more:
        parts = (part, *(q for q, _ in more))
        targets = (settings.target_point, *(t for _, t in more))
        controller.start_local_parts(parts, targets, ls, force)
    else:
        controller.start_local(part, ls, force)


def wheels_text(parts: Sequence[DeformingPart]) -> str:
    """The parts' wheels as reports name them: ``3-7`` or ``1-4+5-8``."""
    return "+".join(f"{p.front_wheel}-{p.rear_wheel}" for p in parts)


@dataclass(frozen=True)
class RecoveryPlan:
    """A deforming part and settings, with what the preview said of them.

    ``more``: further deforming parts behind ``part``, each with its target point in
    its own Σ_base (run together: :meth:`SnakeController.start_local_parts`).
    """

    part: DeformingPart
    settings: LocalSettings
    verdict: Verdict
    clearance: float  # smallest lift of a stuck point in the preview [m]
    joint_ratio: float
    flags: tuple[str, ...]
    key: PlanKey
    more: tuple[tuple[DeformingPart, Point], ...] = ()

    @property
    def passed(self) -> bool:
        return self.verdict in (Verdict.OK, Verdict.FIXED)

    @property
    def parts(self) -> tuple[DeformingPart, ...]:
        """Every deforming part, head to tail."""
        return (self.part, *(p for p, _ in self.more))

    @property
    def targets(self) -> tuple[Point, ...]:
        """Each part's target point, in its own Σ_base."""
        return (self.settings.target_point, *(t for _, t in self.more))

    def start(self, controller: SnakeController, force: bool = False) -> None:
        """Switch ``controller`` to this plan's local control (switch back left to the caller)."""
        start_parts(controller, self.part, self.settings, self.more, force)

    @property
    def wheels(self) -> str:
        """The parts' wheels, e.g. ``3-7`` or ``1-4+5-8``."""
        return wheels_text(self.parts)

    @property
    def reason(self) -> str:
        """Human-readable verdict (for reports; code branches on :attr:`verdict`)."""
        if self.verdict == Verdict.FLAGGED:
            return "preview flags: " + ", ".join(self.flags)
        if self.verdict == Verdict.LOW_LIFT:
            return f"lift {self.clearance:.3f} m below min_clearance at the stuck point"
        return self.verdict.value

    def describe(self) -> str:
        pts = "; ".join(f"({t[0]:.2f}, {t[1]:.2f}, {t[2]:.2f})" for t in self.targets)
        return (f"wheels {self.wheels}, p_st = {pts}, T = {self.settings.T:g} s, "
                f"lift {self.clearance:.3f} m")  # fmt: skip


def stuck_joint(point: StuckPoint) -> int:
    """The yaw joint in the middle of the stuck interval (joint 2f+1)."""
    return 2 * point.front_wheel + 1


def _covering_parts(
    robot: RobotParams, points: Sequence[StuckPoint], span: int, tail: bool = True
) -> list[DeformingPart]:
    """Parts of ``span`` wheel pitches covering every point (``tail``: parts may end at
    the tail wheel)."""
    n = robot.n_wheels
    lo = min(p.front_wheel for p in points)
    hi = max(p.rear_wheel for p in points)
    parts = []
    top = n if tail else n - 1  # the tail wheel ends a tail part (no trailing part)
    for a in range(max(1, hi - span), min(lo, top - span) + 1):
        b = a + span
        if a <= lo and hi <= b and b <= top:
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


def _world_lift(
    robot: RobotParams, base: DeformingPart, psi0: np.ndarray, psi1: np.ndarray,
    joints: Iterable[int],
) -> float:  # fmt: skip
    """Smallest rise of the body above each of ``joints``' places at ``psi0``, in the
    first part's Σ_base (fixed while the leading part is held): at ``psi1`` the lowest
    joint or link middle within half a link of the place horizontally, minus the joint's
    height at ``psi0``; a place no longer under the body counts one link of rise."""
    l = robot.link_length
    frames = []
    for q in (psi0, psi1):
        pose = forward_kinematics(robot, q)
        R = pose.link_rotations[base.first_joint - 1]
        o = pose.points[base.first_joint]
        pts = np.vstack([pose.points, 0.5 * (pose.points[:-1] + pose.points[1:])])
        frames.append(((pose.points - o) @ R, (pts - o) @ R))
    rises = []
    for j in joints:
        p0 = frames[0][0][j]
        body = frames[1][1]
        near = np.hypot(body[:, 0] - p0[0], body[:, 1] - p0[1]) <= 0.5 * l
        rises.append(float(np.min(body[near, 2]) - p0[2]) if np.any(near) else l)
    return float(min(rises))


def evaluate_plan(
    robot: RobotParams,
    psi: np.ndarray,
    part: DeformingPart,
    settings: LocalSettings,
    points: Sequence[StuckPoint],
    min_clearance: float,
    support: SupportCheck | None = None,
    key: PlanKey | None = None,
    more: Sequence[tuple[DeformingPart, Point]] = (),
    terrain: TerrainCheck | None = None,
) -> RecoveryPlan:
    """Preview one candidate and judge it (``support``: also the static-stability flag;
    ``terrain``: also the whole-body flag; ``more``: further parts previewed together).

    ``key``: the candidate's name in a tried-plan list (default: its wheels and target z).
    """
    res = preview(robot, psi, part, settings, duration=settings.T, dt=0.05, support=support,
                  more=more, terrain=terrain)  # fmt: skip
    m = res.metrics()
    flags = [k for k, v in m["flags"].items() if v]
    parts = res.parts
    joints = [
        stuck_joint(p) for p in points
        if any(q.first_joint < stuck_joint(p) < q.rear_point for q in parts)
    ]  # fmt: skip
    if not joints:
        lift = 0.0
    elif more:
        lift = _world_lift(robot, part, res.psi[0], res.psi[-1], joints)
    else:
        lift = _lift(robot, part, res.psi[0], res.psi[-1], joints)
    verdict = Verdict.OK
    if flags:
        verdict = Verdict.FLAGGED
    elif lift < min_clearance:
        verdict = Verdict.LOW_LIFT
    if key is None:
        key = plan_key(parts, settings.target_point[2])
    return RecoveryPlan(part, settings, verdict, lift, float(m["max_joint_ratio"]),
                        tuple(flags), key, tuple(more))  # fmt: skip


def _fastest_plan(
    robot: RobotParams,
    psi: np.ndarray,
    part: DeformingPart,
    ls: LocalSettings,
    points: Sequence[StuckPoint],
    s: PlannerSettings,
    support: SupportCheck | None,
    key: PlanKey,
    more: Sequence[tuple[DeformingPart, Point]] = (),
    terrain: TerrainCheck | None = None,
) -> RecoveryPlan:
    """:func:`evaluate_plan` at each of ``s.durations`` (shortest first) until one passes;
    the longest's verdict when none does (``ls.T`` alone when there are none)."""
    plan = None
    for T in s.durations or (ls.T,):
        plan = evaluate_plan(robot, psi, part, replace(ls, T=T), points, s.min_clearance,
                             support, key, more, terrain)  # fmt: skip
        if plan.passed:
            break
    assert plan is not None
    return plan


def plan_recovery(
    robot: RobotParams,
    psi: np.ndarray,
    points: Sequence[StuckPoint],
    settings: PlannerSettings | None = None,
    exclude: Iterable[PlanKey] = (),
    up: np.ndarray | None = None,
    support: SupportCheck | None = None,
    terrain: TerrainCheck | None = None,
) -> list[RecoveryPlan]:
    """Ranked single-part recovery plans for ``points`` (passing plans first, best first).

    Args:
        up: the world's up direction in the head link's frame (from the head IMU:
            ``R_head^T e_z``). Target points are then placed above the part in the
            world's sense, not along a tilted Σ_base z; None assumes the head level.
        support: the contacts and head attitude now; with ``settings.support_check``
            a plan whose preview leaves the centre of mass outside the support
            polygon is flagged (``com_outside_support``) and rejected.
        terrain: the robot's map, head pose and located obstacles; with
            ``settings.terrain_check`` a plan that would press the body outside the
            arch into them is flagged (``body_into_terrain``) and rejected.
    """
    s = settings or PlannerSettings()
    if not points:
        raise SnakeshapeError("plan_recovery needs at least one stuck point")
    l = robot.link_length
    banned = set(exclude)
    plans: list[RecoveryPlan] = []
    tried = 0
    chk = _support(s, support)
    ter = terrain if s.terrain_check else None
    # parts ending at the tail wheel come after every other candidate: they serve
    # stuck points no part with a trailing part covers or frees
    candidates = [p for span in s.spans for p in _covering_parts(robot, points, span, False)]
    if s.tail_parts:
        candidates += [
            p for span in s.spans for p in _covering_parts(robot, points, span) if p.tail
        ]
    for part in candidates:
        for h in s.heights:
            key = plan_key((part,), h)
            if key in banned or tried >= s.max_candidates:
                continue
            tried += 1
            fwd, lift = _directions(robot, part, psi, up if s.world_up else None)
            chord = (part.n_links - 2) * l  # the part after the pull shortens it by 2l

            def at(frac: float, fwd=fwd, lift=lift, chord=chord, h=h) -> tuple:
                return tuple(float(c) for c in fwd * (frac * chord) + lift * h)

            extras = (
                tuple(
                    (j, at((j - part.first_joint) / part.n_links))
                    for j in (stuck_joint(p) for p in points)
                    if part.first_joint < j < part.rear_point and j != part.middle_joint
                )
                if (len(points) > 1 or s.extra_single)
                else ()
            )
            ls = replace(s.base, target_point=at(0.5), extra_targets=extras)
            # keyed by the candidate's height, as ``exclude`` is (the target's z
            # differs from it where the lift is not along Σ_base z)
            plans.append(_fastest_plan(robot, psi, part, ls, points, s, chk, key,
                                       terrain=ter))  # fmt: skip
    # passing plans first, in candidate order: the paper's span first, the stuck point
    # centred. (Ranking by lift instead, highest or lowest arch first, crossed fewer
    # fields in the step-field study: other spans tipped the robot over.)
    plans.sort(key=lambda p: not p.passed)
    return plans


def _support(s: PlannerSettings, support: SupportCheck | None) -> SupportCheck | None:
    if support is None or not s.support_check:
        return None
    return replace(support, min_margin=s.min_support_margin)


def _splits(points: Sequence[StuckPoint], groups: int) -> list[list[list[StuckPoint]]]:
    """Every split of ``points`` (head to tail) into ``groups`` contiguous non-empty groups."""
    pts = sorted(points, key=lambda p: p.front_wheel)
    if groups == 1:
        return [[pts]]
    out = []
    for i in range(1, len(pts) - groups + 2):
        for rest in _splits(pts[i:], groups - 1):
            out.append([pts[:i], *rest])
    return out


def _part_choices(
    robot: RobotParams, groups: Sequence[Sequence[StuckPoint]], spans: Sequence[int],
    limit: int,
) -> list[tuple[DeformingPart, ...]]:  # fmt: skip
    """Disjoint parts, one covering each group, best centred first (at most ``limit``)."""
    options = [
        [p for span in sorted(set(spans) | {3}) for p in _covering_parts(robot, g, span, False)]
        for g in groups
    ]
    out: list[tuple[tuple[float, int], tuple[DeformingPart, ...]]] = []

    def walk(i: int, chosen: tuple[DeformingPart, ...]) -> None:
        if i == len(groups):
            score = sum(
                abs(0.5 * (p.front_wheel + p.rear_wheel)
                    - 0.5 * (min(q.front_wheel for q in g) + max(q.rear_wheel for q in g)))
                for p, g in zip(chosen, groups, strict=True)
            )  # fmt: skip
            out.append(((score, sum(p.rear_wheel - p.front_wheel for p in chosen)), chosen))
            return
        for p in options[i]:
            if chosen and p.front_wheel <= chosen[-1].rear_wheel:
                continue
            walk(i + 1, (*chosen, p))

    walk(0, ())
    out.sort(key=lambda x: x[0])
    return [c for _, c in out[:limit]]


def multi_part_plans(
    robot: RobotParams,
    psi: np.ndarray,
    points: Sequence[StuckPoint],
    settings: PlannerSettings | None = None,
    exclude: Iterable[PlanKey] = (),
    support: SupportCheck | None = None,
    terrain: TerrainCheck | None = None,
) -> list[RecoveryPlan]:
    """Ranked plans of several disjoint parts for two or more stuck points (passing first).

    The points are split head to tail into 2..len(points) groups; each group gets a part
    covering it (any of ``spans`` and 3; the parts disjoint, best centred first). The
    first part aims at half its shortened chord, as :func:`plan_recovery`; each part
    behind it at its group's stuck joint as placed now (kept fixed in the world), both
    ``h`` above along Σ_base z. All parts are previewed together with the support and
    whole-body checks; the lift is each stuck point's in the world (:func:`_world_lift`).
    """
    s = settings or PlannerSettings()
    if len(points) < 2:
        return []
    l = robot.link_length
    banned = set(exclude)
    chk = _support(s, support)
    ter = terrain if s.terrain_check else None
    plans: list[RecoveryPlan] = []
    tried = 0
    for n_groups in range(2, len(points) + 1):
        for groups in _splits(points, n_groups):
            for parts in _part_choices(robot, groups, s.spans, s.max_multi_candidates):
                first = parts[0]
                chord = (first.n_c - 3) * l
                # each later part's stuck joint along its Σ_base x now (not per height)
                xs = [_along(robot, q, psi, [stuck_joint(p) for p in g])
                      for q, g in zip(parts[1:], groups[1:], strict=True)]  # fmt: skip
                for h in s.heights:
                    key = plan_key(parts, h)
                    if key in banned or tried >= s.max_multi_candidates:
                        continue
                    tried += 1
                    more = [(q, (x, 0.0, float(h))) for q, x in zip(parts[1:], xs, strict=True)]
                    ls = replace(s.base, target_point=(0.5 * chord, 0.0, float(h)),
                                 extra_targets=())  # fmt: skip
                    plans.append(_fastest_plan(robot, psi, first, ls, points, s, chk, key,
                                               more, ter))  # fmt: skip
    plans.sort(key=lambda p: not p.passed)
    return plans


def _along(
    robot: RobotParams, part: DeformingPart, psi: np.ndarray, joints: Sequence[int]
) -> float:
    """Mean distance of ``joints`` from the part's joint 2a along its Σ_base x, at ``psi``."""
    pose = forward_kinematics(robot, psi)
    Rb = pose.link_rotations[part.first_joint - 1] @ F_BASE
    o = pose.points[part.first_joint]
    return float(np.mean([(Rb.T @ (pose.points[j] - o))[0] for j in joints]))


LOW_LIFT_FLOOR = 0.015  # [m] a low-lift fallback must raise the stuck point at least this


def choose_plan(
    robot: RobotParams,
    psi: np.ndarray,
    points: Sequence[StuckPoint],
    settings: PlannerSettings | None = None,
    exclude: Iterable[PlanKey] = (),
    up: np.ndarray | None = None,
    support: SupportCheck | None = None,
    terrain: TerrainCheck | None = None,
) -> RecoveryPlan | None:
    """The automatic method's plan for ``points``: the one rule of the field supervisor
    and the console's Suggest.

    :func:`plan_recovery` on all stuck points; for two or more where no single arch
    passes, :func:`multi_part_plans` (with ``settings.multi_part``); when no part
    covers them all, the strongest alone; the first plan that passes; else (next to a
    part's end a stuck point cannot rise much) the flag-free plan with the highest lift
    above :data:`LOW_LIFT_FLOOR`; None when there is none. ``exclude``: keys of plans
    already tried at this stuck state; ``psi``: the commanded shape local control
    will start from.
    """
    s = settings or PlannerSettings()
    if not points:
        return None
    single = plan_recovery(robot, psi, points, s, exclude, up, support, terrain)
    plans = list(single)
    if len(points) > 1 and s.multi_part and not any(p.passed for p in plans):
        plans += multi_part_plans(robot, psi, points, s, exclude, support, terrain)
    if not single and len(points) > 1 and not any(p.passed for p in plans):
        # no single arch covers them and no set of parts passed: the strongest alone
        plans += plan_recovery(robot, psi, points[:1], s, exclude, up, support, terrain)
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
    chord = Rb.T @ (pose.points[part.rear_point] - pose.points[part.first_joint])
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
