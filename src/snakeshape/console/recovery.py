"""The recovery desk: deforming part and shape target point, preview, suggest, execute.

What the paper's operator did by trial and error (Sect. 4.2), with help: the
operator picks the deforming part (front-end and rear-end wheel) and the shape
target point p_st in Σ_base (typed, or dragged in the scene: :func:`base_frame`
maps between Σ_base and the world); :meth:`RecoveryDesk.preview` runs the
kinematic preview (:func:`~snakeshape.autonomy.preview.preview`) from the joint
command local control would start from; :meth:`RecoveryDesk.suggest` fills in the
plan the field supervisor would choose (:func:`~snakeshape.autonomy.planner.choose_plan`)
for the stuck points; :meth:`RecoveryDesk.execute` previews once more from the
command of that moment, refuses a plan whose preview raised a flag unless the
operator confirms, and sends exactly the plan it previewed.
No browser here: the page calls these methods from its handlers.

Every check reads what the robot knows: the joint command (or the measured joint
angles of a reading), the head's pose and world-up from the period's
:class:`~snakeshape.knowledge.Belief` (the pose estimate), and the contacts of
that belief (:func:`~snakeshape.drivers.field.support_check`) for the static
stability flag, as the field supervisor does. Nothing here imports the simulator.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from snakeshape.autonomy.planner import (
    PlanKey,
    PlannerSettings,
    RecoveryPlan,
    choose_plan,
    plan_key,
    wheels_text,
)
from snakeshape.autonomy.preview import PreviewResult, SupportCheck, preview
from snakeshape.autonomy.stuck import StuckPoint, locate_stuck_points
from snakeshape.console.driver import Execute
from snakeshape.control.local_control import LocalSettings
from snakeshape.control.multi_part import check_parts, check_targets
from snakeshape.drivers.field import terrain_check
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.deforming import F_BASE, DeformingPart
from snakeshape.kinematics.robot import RobotParams, forward_kinematics
from snakeshape.knowledge.belief import Belief

GHOSTS = 4  # preview poses shown (at T/4, T/2, 3T/4, T)

Point = tuple[float, float, float]

#: preview flags that "confirm flagged plan" cannot override, and why
NOT_CONFIRMABLE = {
    "target_below_base": "a target under Σ_base drives the middle joint into the floor; "
    "raise p_st z above 0",
}


def measured_shape(robot: RobotParams, reading: Reading) -> np.ndarray:
    """The measured joint angles, clipped to the limits (a sensor may read past them)."""
    return np.clip(np.asarray(reading.joint_angles, dtype=float), -robot.joint_limits,
                   robot.joint_limits)  # fmt: skip


def head_pose(belief: Belief) -> tuple[np.ndarray, np.ndarray]:
    """The head link's estimated world position and rotation (the belief's pose)."""
    return belief.pose.position, belief.pose.rotation


def base_frame(
    robot: RobotParams, part: DeformingPart, belief: Belief
) -> tuple[np.ndarray, np.ndarray]:
    """Σ_base of ``part`` in the world as the robot believes it: origin (joint 2a) and
    rotation R_{2a} F_BASE of the believed body."""
    body = belief.body
    return body.points[part.first_joint], body.link_rotations[part.first_joint - 1] @ F_BASE


@dataclass(frozen=True)
class PagePreview:
    """A preview as the page shows it: flags, d_c, V2, ghost poses (world points)."""

    part: DeformingPart
    settings: LocalSettings
    result: PreviewResult
    flags: tuple[str, ...]
    ghosts: tuple[np.ndarray, ...]  # (2n+1, 3) body points at GHOSTS instants
    seconds: float  # wall time the preview took
    more: tuple[tuple[DeformingPart, Point], ...] = ()  # further parts, previewed together

    @property
    def ok(self) -> bool:
        return not self.flags

    def describe(self) -> str:
        m = self.result.metrics()
        parts = (self.part, *(q for q, _ in self.more))
        targets = (self.settings.target_point, *(t for _, t in self.more))
        wheels = wheels_text(parts)
        pts = "; ".join(f"({tp[0]:.3f}, {tp[1]:.3f}, {tp[2]:.3f})" for tp in targets)
        flags = ", ".join(self.flags) if self.flags else "none"
        where = m.get("terrain_intrusion_at") or ""
        if "body_into_terrain" in self.flags and where:
            flags += f" ({where} sinks {m['terrain_intrusion_m']:.3f} m)"
        return (
            f"wheels {wheels}, p_st = {pts} m\n\nflags: **{flags}**\n\n"
            f"d_c {m['d_c_initial_m']:.3f} → {m['d_c_at_T_m']:.3f} m at T; "
            f"V2 max {m['v2_max']:.3g}; joint ratio {m['max_joint_ratio']:.2f}; "
            f"middle joint rises {m['middle_height_final_m'] - m['middle_height_initial_m']:.3f} m"
            f" ({self.seconds * 1e3:.0f} ms)"
        )


class RecoveryDesk:
    """The operator's recovery plan and its checks (thread-safe).

    Args:
        robot: robot parameters.
        base: local control settings the plan starts from (gains, T, weights).
        front_wheel, rear_wheel: the initial deforming part.
        planner: settings of :func:`~snakeshape.autonomy.planner.plan_recovery`.
    """

    def __init__(
        self,
        robot: RobotParams,
        base: LocalSettings | None = None,
        front_wheel: int = 3,
        rear_wheel: int = 7,
        planner: PlannerSettings | None = None,
    ):
        self.robot = robot
        self.settings = replace(base or LocalSettings(), switch_back_after=None)
        self.part = DeformingPart(robot, front_wheel, rear_wheel)
        #: further deforming parts behind ``part``, each with its p_st (several at once)
        self.more: tuple[tuple[DeformingPart, Point], ...] = ()
        self.planner = planner or PlannerSettings(base=self.settings)
        self.last: PagePreview | None = None
        self.suggested: RecoveryPlan | None = None
        #: keys of the plans executed since the last reset: Suggest does not offer them
        #: again (the field supervisor's tried-plan list)
        self.tried: set[PlanKey] = set()
        self._lock = threading.Lock()

    def reset(self) -> None:
        """Forget the last preview, the suggestion and the tried plans (a new run)."""
        with self._lock:
            self.last = None
            self.suggested = None
            self.tried.clear()

    # ---------------------------------------------------------------- edits
    @property
    def target_point(self) -> tuple[float, float, float]:
        return self.settings.target_point

    def set_part(self, front_wheel: int, rear_wheel: int) -> None:
        """New deforming part (SnakeshapeError naming the allowed wheels if invalid)."""
        part = DeformingPart(self.robot, int(front_wheel), int(rear_wheel))
        with self._lock:
            if part != self.part:
                self.part = part
                self.settings = replace(self.settings, extra_targets=())  # they were per part

    def set_more(self, more: tuple[tuple[DeformingPart, Point], ...]) -> None:
        """Further parts behind the first, each with its p_st in its own Σ_base (checked
        with the first: disjoint, head to tail); () for one part."""
        more = tuple(more)
        with self._lock:
            if more:
                check_parts([self.part, *(p for p, _ in more)])
                check_targets([t for _, t in more], len(more))
            self.more = more

    def set_target(self, point: tuple[float, float, float] | np.ndarray) -> None:
        """New shape target point p_st in Σ_base [m] (finite; |p| ≤ 2 m)."""
        p = np.asarray(point, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)) or np.max(np.abs(p)) > 2.0:
            got = ", ".join(f"{float(v):g}" for v in np.ravel(p))
            raise SnakeshapeError(f"the target p_st must be three numbers within ±2 m, got ({got})")
        with self._lock:
            tp = (float(p[0]), float(p[1]), float(p[2]))
            self.settings = replace(self.settings, target_point=tp)

    def set_target_world(self, world: np.ndarray, belief: Belief) -> tuple[float, float, float]:
        """Set p_st from a world point (the dragged handle); returns p_st in Σ_base."""
        o, Rb = base_frame(self.robot, self.part, belief)
        p = Rb.T @ (np.asarray(world, dtype=float) - o)
        p = np.round(p, 3)
        self.set_target(p)
        return self.target_point

    def target_world(self, belief: Belief) -> np.ndarray:
        """The shape target point in the world (as the robot believes it), for the handle."""
        o, Rb = base_frame(self.robot, self.part, belief)
        return o + Rb @ np.asarray(self.target_point)

    def _check(self, support: SupportCheck | None) -> SupportCheck | None:
        """The static stability check of the planner's settings (None: off or unknown)."""
        if support is None or not self.planner.support_check:
            return None
        return replace(support, min_margin=self.planner.min_support_margin)

    # -------------------------------------------------------------- checks
    def preview(
        self,
        reading: Reading,
        belief: Belief,
        support: SupportCheck | None = None,
        commanded: np.ndarray | None = None,
        points: tuple[StuckPoint, ...] = (),
    ) -> PagePreview:
        """Kinematic preview of the current plan (all its parts together) from
        ``commanded`` (the controller's joint command, where local control starts;
        None: the measured shape), ghost poses in the world from the head's estimated
        pose (the leading part is held in local control); with ``support`` (the
        contacts now) the static stability flag too; the whole-body flag against the
        belief's map and the located stuck ``points`` (the field supervisor's rule,
        :func:`~snakeshape.drivers.field.terrain_check`)."""
        with self._lock:
            part, settings, more = self.part, self.settings, self.more
        t0 = time.perf_counter()
        psi = self._shape(reading, commanded)
        terrain = (
            terrain_check(self.robot, belief, points, psi) if self.planner.terrain_check else None
        )
        res = preview(self.robot, psi, part, settings, settings.T, 0.05,
                      support=self._check(support), more=more, terrain=terrain)  # fmt: skip
        pos, R = head_pose(belief)
        n = len(res.psi) - 1
        idx = [int(round(n * (i + 1) / GHOSTS)) for i in range(GHOSTS)]
        ghosts = tuple(forward_kinematics(self.robot, res.psi[i], pos, R).points for i in idx)
        flags = tuple(k for k, v in res.flags.items() if v)
        summary = PagePreview(part, settings, res, flags, ghosts, time.perf_counter() - t0, more)
        with self._lock:
            self.last = summary
        return summary

    def _shape(self, reading: Reading, commanded: np.ndarray | None) -> np.ndarray:
        if commanded is None:
            return measured_shape(self.robot, reading)
        q = np.asarray(commanded, dtype=float)
        return np.clip(q, -self.robot.joint_limits, self.robot.joint_limits)

    def stuck_points(self, report_points: tuple[StuckPoint, ...], reading: Reading,
                     belly_force: float, belief: Belief | None = None,
                     ) -> tuple[StuckPoint, ...]:  # fmt: skip
        """The detector's stuck points, or the loaded links of this period: measured
        (belly sensors) or estimated from the servos' torques (the belief's loads);
        none when neither is known (the location is unknown)."""
        if report_points:
            return report_points
        forces = reading.belly_forces if belief is None else belief.belly_forces(reading)
        if forces is None:
            return ()
        return locate_stuck_points(forces, belly_force)

    def suggest(
        self,
        points: tuple[StuckPoint, ...],
        reading: Reading,
        belief: Belief,
        support: SupportCheck | None = None,
        commanded: np.ndarray | None = None,
    ) -> RecoveryPlan:
        """The planner's plan for ``points``; it becomes the current plan.

        The field supervisor's rule (:func:`~snakeshape.autonomy.planner.choose_plan`):
        the same candidates, checks (``support``: the contacts now, for the static
        stability flag), tried-plan list and low-lift fallback, from the same shape (the
        joint command ``commanded``), world-up from the pose estimate.

        Raises:
            SnakeshapeError: no location, or no plan passes the preview.
        """
        if not points:
            if belief.belly_forces(reading) is None:
                raise SnakeshapeError(
                    "suggest: the stuck point's location is unknown (no belly sensors "
                    "and no load estimate); choose the wheels by hand"
                )
            raise SnakeshapeError("suggest: no stuck point detected (no link carries load)")
        psi = self._shape(reading, commanded)
        up = belief.pose.up  # world up in the head frame, as the robot believes it
        with self._lock:
            tried = set(self.tried)
        terrain = terrain_check(self.robot, belief, points, psi)
        best = choose_plan(self.robot, psi, points, self.planner, tried, up, support, terrain)
        if best is None:
            where = ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in points)
            raise SnakeshapeError(
                f"suggest: no plan for the stuck point at wheels {where} passes the preview"
                + (f" ({len(tried)} tried already)" if tried else "")
                + "; choose the wheels and the target by hand and preview them"
            )
        with self._lock:
            self.part = best.part
            self.more = best.more
            self.settings = replace(best.settings, switch_back_after=None)
            self.suggested = best
        return best

    def execute(
        self,
        reading: Reading,
        belief: Belief,
        confirmed: bool = False,
        support: SupportCheck | None = None,
        commanded: np.ndarray | None = None,
        points: tuple[StuckPoint, ...] = (),
    ) -> tuple[Execute, PagePreview]:
        """Preview the plan from this reading, belief and joint command; the command to
        execute exactly what was previewed, or refuse.

        Raises:
            SnakeshapeError: the preview raised a flag and ``confirmed`` is False, or a
                flag no confirmation overrides (:data:`NOT_CONFIRMABLE`).
        """
        summary = self.preview(reading, belief, support, commanded, points)
        fixed = [f for f in summary.flags if f in NOT_CONFIRMABLE]
        if fixed:
            why = "; ".join(f"{f} cannot be confirmed: {NOT_CONFIRMABLE[f]}" for f in fixed)
            raise SnakeshapeError("execute refused: " + why)
        if summary.flags and not confirmed:
            raise SnakeshapeError(
                "execute refused: the preview raised "
                + ", ".join(summary.flags)
                + "; tick 'confirm flagged plan' to execute anyway"
            )
        note = "(confirmed despite " + ", ".join(summary.flags) + ")" if summary.flags else ""
        p, tp = summary.part, summary.settings.target_point
        with self._lock:
            sug = self.suggested
            if (sug is not None and sug.part == p and sug.settings.target_point == tp
                    and sug.more == summary.more):  # fmt: skip
                self.tried.add(sug.key)  # the suggestion, as the planner names it
            else:  # a plan of the operator's own
                key = plan_key((p, *(q for q, _ in summary.more)), tp[2])
                self.tried.add(key)
        return Execute(summary.part, summary.settings, note, summary.more), summary
