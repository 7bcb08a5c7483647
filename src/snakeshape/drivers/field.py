"""The field supervisor: drive across a step field, detect stuck states, recover.

Beyond the paper (its Sect. 5): the :class:`~snakeshape.drivers.operator.MapOperator`
drives the head under shape shift control; a
:class:`~snakeshape.autonomy.stuck.StuckDetector` watches the robot's own signals;
when it reports a stuck state the supervisor picks a recovery by one of three
methods, runs local body shape control, then resumes shape shift on the Eq. 17
curve:

* ``shape-shift``: no recovery (the operator keeps driving);
* ``paper``: the paper's fixed setting placed at the strongest stuck point
  (:func:`~snakeshape.autonomy.planner.paper_plan`), on every stuck event;
* ``auto``: :func:`~snakeshape.autonomy.planner.plan_recovery` on all stuck points
  at once, checked by the kinematic preview; a plan that did not free the robot is
  not tried again at the same place; where no candidate lifts the stuck point by
  ``min_clearance`` (next to a part's end) the flag-free candidate with the best
  lift is taken.

The supervisor knows only what its :class:`~snakeshape.knowledge.KnowledgeSource`
tells it: once per period a :class:`~snakeshape.knowledge.Belief` (the pose
estimate, the body placed by forward kinematics at it, the height map), and the
reading itself. Every decision of the period reads that one belief. It estimates
which wheels and link undersides touch the ground (links: belly force above
``belly_contact_force``, none on a robot without belly sensors; wheels: the lowest
point of each wheel disc of the believed body within ``wheel_contact_tolerance`` of
the height map, or over ground the map does not know), the
static stability margin over them (:mod:`snakeshape.autonomy.stability`) and the
body-wide roll, and keeps the last seconds in a
:class:`~snakeshape.autonomy.tipover.TipoverHistory`. When the body-wide roll
stays beyond ``rule.max_roll`` for ``tip_hold`` seconds the robot has tipped over
(the head alone may roll past it on a prism's edge while the body stands): the
tip-over is classified from that history (the evidence goes to the metrics), and,
with ``self_righting``, the state :attr:`State.RIGHTING` runs
:class:`~snakeshape.autonomy.righting.RightingMotion` (lateral rolling, Eq. 2),
which checks that the body is upright; then shape shift resumes from the righted
shape (Eq. 17). A run that righted itself and crossed counts as crossed.

The supervisor is an explicit state machine (:class:`State`), one
:meth:`FieldSupervisor.decide` per period. Its goal is a mission, the x (in the
frame the run started in) that the believed tail must pass, with the body heading on
(:func:`tail_past`); whether the run really crossed is judged afterwards from ground
truth, in evaluation.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from snakeshape.autonomy.planner import PlanKey, RecoveryPlan, choose_plan, paper_plan
from snakeshape.autonomy.preview import SupportCheck, TerrainCheck
from snakeshape.autonomy.righting import RightingMotion
from snakeshape.autonomy.stability import (
    Stability,
    belly_ground_points,
    body_roll,
)
from snakeshape.autonomy.stuck import StuckDetector, StuckPoint, StuckReport
from snakeshape.autonomy.tipover import TipoverHistory
from snakeshape.autonomy.travel import HeadTravel
from snakeshape.control.controller import Mode, SnakeController
from snakeshape.drivers.operator import MapOperator
from snakeshape.drivers.settings import METHODS, AutonomySettings, check_method
from snakeshape.interface import Reading
from snakeshape.kinematics.robot import (
    BodyPose,
    RobotParams,
    forward_kinematics,
    wheel_ground_points,
)
from snakeshape.kinematics.so3 import quat_from_matrix
from snakeshape.knowledge.belief import Belief, KnowledgeSource
from snakeshape.loop import HOLD, HeadCommand
from snakeshape.mapping.heightmap import HeightMap
from snakeshape.results import Cause, Event, EventKind, Outcome

__all__ = [
    "METHODS",
    "AutonomySettings",
    "Episode",
    "FieldSupervisor",
    "State",
    "check_method",
    "classify_failure",
    "estimate_contacts",
    "link_contacts",
    "support_check",
    "tail_past",
]


class State(enum.StrEnum):
    """The supervisor's state."""

    DRIVE = "drive"  # shape shift, operator steering, detector watching
    RECOVER = "recover"  # local body shape control of the planned part
    RIGHTING = "righting"  # self-righting after a tip-over
    DONE = "done"  # the run has an outcome


@dataclass(frozen=True)
class Episode:
    """A stuck event: the detector's report and the plan executed (None: none)."""

    report: StuckReport
    plan: RecoveryPlan | None
    t: float


def tail_past(body: BodyPose, x: float) -> bool:
    """The believed body has crossed ``x``: its tail point is past it and the body heads
    forward (its head point ahead of its tail point). Righting can turn a body round;
    its tail is then ahead of its head, and it has not crossed when its tail has."""
    tail, head = float(body.points[-1, 0]), float(body.points[0, 0])
    return tail > x and head > tail


def link_contacts(robot: RobotParams, belly_forces: np.ndarray | None,
                  belly_force: float) -> np.ndarray:  # fmt: skip
    """Which links' undersides touch (2n,): belly force above ``belly_force``.

    Without belly sensors (``belly_forces`` None) no link counts as touching: the
    support is the wheels' alone, the smaller polygon, so a stability margin over it
    errs on the safe side.
    """
    if belly_forces is None:
        return np.zeros(robot.n_links, dtype=bool)
    return np.asarray(belly_forces, dtype=float) > belly_force


def estimate_contacts(
    robot: RobotParams,
    ground: HeightMap,
    pose: BodyPose,
    belly_forces: np.ndarray | None,
    tolerance: float,
    belly_force: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Contact masks from what the robot knows: ``(wheel (n+1, 2), link (2n,))``.

    A wheel touches when the lowest point of its disc (the believed body) is less
    than ``tolerance`` above the height map under it (below it: pressed against a
    prism's side), or where the map does not know the ground (the body drove there);
    a link as :func:`link_contacts` says (none without belly sensors).
    """
    low = wheel_ground_points(robot, pose)
    h = np.asarray(ground.heights(low[..., 0], low[..., 1]), dtype=float)
    with np.errstate(invalid="ignore"):
        wheel = ((low[..., 2] - h) < tolerance) | np.isnan(h)
    return wheel, link_contacts(robot, belly_forces, belly_force)


def support_check(
    robot: RobotParams, belief: Belief, reading: Reading, settings: AutonomySettings
) -> SupportCheck:
    """The contacts and head attitude of this belief, for the planner's and the preview's
    support check (the field supervisor's and the console's, one rule).

    Wheels and links as :func:`estimate_contacts` says (``wheel_contact_tolerance``,
    ``belly_contact_force``; belly forces measured or, without belly sensors,
    estimated from the servos: :meth:`~snakeshape.knowledge.Belief.belly_forces`); the
    end wheels reach the ground within ``planner.end_wheel_reach``; the head's
    attitude from the pose estimate.
    """
    low = wheel_ground_points(robot, belief.body)
    h = np.asarray(belief.ground.heights(low[..., 0], low[..., 1]), dtype=float)
    with np.errstate(invalid="ignore"):
        above = low[..., 2] - h
        unknown = np.isnan(h)
        wheel = (above < settings.wheel_contact_tolerance) | unknown
        reach = (above < settings.planner.end_wheel_reach) | unknown
    link = link_contacts(robot, belief.belly_forces(reading), settings.belly_contact_force)
    return SupportCheck(wheel, link, quat_from_matrix(belief.pose.rotation), reach)


def terrain_check(
    robot: RobotParams, belief: Belief, points: Sequence[StuckPoint], psi: np.ndarray
) -> TerrainCheck:
    """The map, head pose and located obstacles of this belief, for the preview's
    whole-body check (the field supervisor's and the console's, one rule).

    A located stuck point between wheels f and f+1 is an obstacle under joint 2f+1,
    its top the lower underside of the two links meeting there. Both are placed with
    ``psi``, the commanded shape the preview starts from, at the estimated head pose:
    the measured shape sags between its supports, and obstacles placed by it would
    sit centimetres off the previewed body. The map may not hold such an obstacle (the
    robot met it under its belly, never in view of its range sensor).
    """
    pos, rot = belief.pose.position, belief.pose.rotation
    body = forward_kinematics(robot, np.clip(psi, -robot.joint_limits, robot.joint_limits),
                              pos, rot)  # fmt: skip
    under = belly_ground_points(robot, body)  # (2n, 2, 3): front, rear per link
    obs = []
    for p in points:
        j = 2 * p.front_wheel + 1
        if not 1 <= j <= robot.n_joints:
            continue
        x, y = body.points[j][:2]
        top = min(float(under[j - 1, 1, 2]), float(under[j, 0, 2]))  # links j and j+1
        ax = body.link_rotations[j - 1][:, 0]  # link j's x: the body's heading there
        obs.append((float(x), float(y), top, math.atan2(float(ax[1]), float(ax[0]))))
    return TerrainCheck(belief.ground, pos, rot, tuple(obs))


def classify_failure(rep: StuckReport, prev: Episode | None, default: Cause) -> Cause:
    """Why a stuck state was not recovered (paper Fig. 12 and more)."""
    if rep.multiple:
        return Cause.TWO_STUCK_POINTS
    behind = (
        prev is not None and prev.plan is not None and rep.points
        and all(p.front_wheel >= prev.plan.parts[-1].rear_wheel for p in rep.points)
    )  # fmt: skip
    if behind:
        return Cause.NEW_STUCK_TRAILING
    return default


EXACT_GOAL_MARGIN = 0.01
"""[m] past the goal a robot that knows its pose exactly drives before it stops: a body
stopped exactly on the line settles back (0.35 mm on belly-random seed 4 with the
oracle), and the run is judged on the tail's final true position."""


class FieldSupervisor:
    """Drives a field run: a :class:`~snakeshape.loop.Driver` for :func:`~snakeshape.loop.run_loop`.

    Args:
        robot: robot parameters.
        knowledge: what the robot knows each period (onboard, oracle or blind).
        settings: the ``[autonomy]`` settings (method, limits, rule, planner, operator).
        period: control period [s].
        goal_x: the mission: the x the believed tail must pass [m] (start frame).
        axis_y: the mission's axis (the operator's lanes lie around it) [m].
    """

    def __init__(
        self,
        robot: RobotParams,
        knowledge: KnowledgeSource,
        settings: AutonomySettings,
        period: float,
        goal_x: float,
        axis_y: float = 0.0,
    ):
        check_method(settings.method)
        self.robot = robot
        self.settings = settings
        self.period = float(period)
        self.knowledge = knowledge
        self.operator = MapOperator(robot, settings.operator, period, axis_y)
        self.detector = StuckDetector(settings.rule, period)
        self.goal_x = float(goal_x)
        self.belief: Belief | None = None
        self._k = 0
        self._calib_steps = int(round(settings.calibration_time / period))
        self.max_steps = int(round(settings.time_limit / period)) + self._calib_steps
        self._local_steps = max(1, int(round(settings.local_duration / period)))
        n_settle = max(2, int(round(settings.settle_window / period)) + 1)
        # d_c per part over the settle window: a ring of rows, columns up to the links
        self._settle = np.zeros((n_settle, max(1, robot.n_links)))
        self._settle_hi = np.zeros(self._settle.shape[1])
        self._settle_lo = np.zeros(self._settle.shape[1])
        self._settle_n = 0  # rows written since the local phase began
        self._settle_from = 0  # the period from which local control may end settled
        self._blank_resume = int(round(settings.blank_after_resume / period))
        self._blank_window = int(round(settings.rule.window / period))
        self.travel = HeadTravel()
        self.state = State.DRIVE
        self.outcome: Outcome | None = None
        self.cause: Cause | None = None
        self.events: list[Event] = []
        self.episodes: list[Episode] = []
        self.tried: set[PlanKey] = set()
        self._blank_until = 0
        self._local_end = 0
        self._v = 0.0
        self._cmd: HeadCommand = HOLD
        self.history = TipoverHistory(robot, period)
        self.stability: Stability | None = None  # of the last period
        self.tipovers: list[dict[str, Any]] = []  # classification + outcome of each tip-over
        self.righting: RightingMotion | None = None
        self._k_tipped = 0  # consecutive periods beyond the roll threshold
        self._tip_steps = max(1, int(round(settings.tip_hold / period)))
        self.margin_min = math.inf
        self.roll_max = 0.0

    # ----------------------------------------------------------------- driver
    @property
    def label(self) -> str:
        if self.state == State.RECOVER:
            return f"recover {self.recoveries}"
        if self.state == State.DRIVE and self._k < self._calib_steps:
            return "calibrate"
        if self.state == State.RIGHTING:
            return f"righting {len(self.tipovers)}"
        return self.state.value

    @property
    def recoveries(self) -> int:
        return sum(1 for e in self.episodes if e.plan is not None)

    def start(self, reading: Reading, controller: SnakeController) -> None:
        self.belief = self.knowledge.start(reading)
        self.travel.start(self.belief.pose.position)

    @property
    def rightings(self) -> int:
        """Tip-overs the robot righted itself from."""
        return sum(1 for x in self.tipovers if x.get("righted"))

    def extra_metrics(self) -> dict[str, object]:
        """Driver-specific entries merged into ``metrics.json`` (JSON-able values).

        ``tipovers``: the number of tip-overs; ``righted``: True when the run tipped
        over and righted itself from every tip-over; ``righting_time_s``: total time
        of the successful righting motions (None without one); ``tipover_events``: per
        tip-over the classification (:class:`~snakeshape.autonomy.tipover.TipoverClassification`)
        and whether and how fast it was righted; ``ended_tipped``; the smallest
        static stability margin seen while driving [m] and the largest body roll [deg].
        """
        times = [x["righting_time_s"] for x in self.tipovers if x.get("righted")]
        ended = self.outcome == Outcome.FAILED and self.cause == Cause.TIPPED_OVER
        return {
            "tipovers": len(self.tipovers),
            "righted": bool(self.tipovers) and all(x.get("righted") for x in self.tipovers),
            "rightings": len(times),
            "righting_time_s": float(sum(times)) if times else None,
            "ended_tipped": bool(ended),
            "tipover_events": [dict(x) for x in self.tipovers],
            "margin_min_m": None if not math.isfinite(self.margin_min) else self.margin_min,
            "body_roll_max_deg": math.degrees(self.roll_max),
            "contact_estimate": "wheels: believed body + height map; links: "
            + (
                "belly force"
                if self.robot.belly_sensors
                else "estimated loads from the servos' torques (no belly sensors)"
            ),
            "knowledge": self.knowledge.summary(),
        }

    def decide(
        self, k: int, t: float, reading: Reading, controller: SnakeController
    ) -> HeadCommand | None:
        """One period: judge the last reading, maybe switch mode, command the head."""
        if self.state == State.DONE:
            return None
        self.belief = b = self.knowledge.update(k, reading)
        self._k = k
        if k < self._calib_steps:  # standing still: the estimator learns the gyro's bias
            self.travel.start(b.pose.position)
            return self._hold(HOLD)
        self.travel.update(b.pose.position, b.pose.rotation, self._v * self.period)
        self._v = 0.0
        roll, pose = self._observe(t, reading, b)
        # the tail as the robot believes it (FK of the joint angles at the estimated head
        # pose), past the goal by the allowance for its own drift, the body heading on
        if self.state != State.RIGHTING and tail_past(pose, self._goal_with_allowance(b)):
            self.events.append(Event(t, EventKind.CROSSED))
            self._finish(Outcome.CROSSED, None)
            return None
        if k >= self.max_steps:
            if self.state == State.RIGHTING:
                self._end_righting(t, False)
                self._finish(Outcome.FAILED, Cause.TIPPED_OVER)
            else:
                self._finish(Outcome.FAILED, self._time_limit_cause())
            return None
        if self.state == State.RIGHTING:
            return self._righting_step(k, t, reading, controller, b)
        tipped = abs(roll) > self.settings.rule.max_roll  # the body, not the head alone
        self._k_tipped = self._k_tipped + 1 if tipped else 0
        if self._k_tipped >= self._tip_steps:
            return self._on_tipped(k, t, reading, controller, b)
        if self.state == State.RECOVER:
            if k < self._local_end and not self._local_settled(k, controller):
                return HOLD
            controller.resume_shape_shift()
            if self.settings.hold_position_in_local:
                self._release_position()
            self.detector.reset()
            self.operator.forget()
            self.events.append(Event(t, EventKind.RESUME))
            self.state = State.DRIVE
            self._blank_until = k + self._blank_resume
        if k >= self._blank_until:
            rep = self.detector.update(
                self.travel.commanded, self.travel.distance, reading, b.pose.roll, b.loads
            )
            if rep is not None and not rep.tipped_over:  # tip-overs: the sustained rule above
                self._on_stuck(k, t, rep, b, reading, controller)
                if self.state != State.DRIVE:
                    return self._hold(None if self.state == State.DONE else HOLD)
        head = self.operator.command(b.pose, b.ground, self.stability, b.scan_age)
        self._v = head.v_c
        return self._hold(head)

    def _undo_spin(self, t: float, rep: StuckReport, b: Belief) -> Belief:
        """The report says the body did not move over its evidence: tell a knowledge
        source that can (the onboard one) to take back the travel odometry counted then."""
        undo = getattr(self.knowledge, "undo_travel", None)
        if undo is None or not self.settings.undo_travel_when_stuck:
            return b
        d = np.asarray(undo(t - rep.evidence), dtype=float)
        if not np.any(d):
            return b
        self.belief = b = b.shifted(d)
        self.travel.update(b.pose.position, b.pose.rotation, 0.0)
        return b

    def _local_settled(self, k: int, ctl: SnakeController) -> bool:
        """An automatic method's local phase is over: past T, each part's d_c has
        changed by less than the settle tolerance over the settle window."""
        s = self.settings
        info = ctl.last_local
        if not s.end_local_when_settled or s.method == "paper" or info is None:
            return False
        parts = info.d_c_parts or (info.d_c,)
        buf, m = self._settle, len(parts)
        buf[self._settle_n % buf.shape[0], :m] = parts
        self._settle_n += 1
        if k < self._settle_from or self._settle_n < buf.shape[0]:
            return False
        hi, lo = self._settle_hi[:m], self._settle_lo[:m]
        np.max(buf[:, :m], axis=0, out=hi)
        np.min(buf[:, :m], axis=0, out=lo)
        np.subtract(hi, lo, out=hi)
        return float(np.max(hi)) < s.settle_tolerance

    def _goal_with_allowance(self, b: Belief) -> float:
        """The goal plus the allowance for drift; for an exact pose (zero σ: the oracle)
        only :data:`EXACT_GOAL_MARGIN`."""
        s = self.settings
        if not np.any(b.pose.position_sigma):
            return self.goal_x + EXACT_GOAL_MARGIN
        return self.goal_x + s.goal_allowance * max(self.travel.distance, 0.0) + (
            2.0 * float(b.pose.position_sigma[0])
        )  # fmt: skip

    # ----------------------------------------------------- stability, righting
    def _hold(self, head: HeadCommand | None) -> HeadCommand | None:
        self._cmd = HOLD if head is None else head
        return head

    def _mode(self) -> str:
        if self.state == State.RIGHTING:
            return "righting"
        if self.state == State.RECOVER:
            return "local"
        return "resume" if self.episodes and self.events and (
            self.events[-1].kind == EventKind.RESUME
        ) else "shape_shift"  # fmt: skip

    def _observe(self, t: float, reading: Reading, b: Belief) -> tuple[float, BodyPose]:
        """Contacts, stability margin and body roll of this belief (into the history);
        returns the body roll and the believed body."""
        s = self.settings
        pose = b.body
        wheel, link = estimate_contacts(
            self.robot, b.ground, pose, b.belly_forces(reading),
            s.wheel_contact_tolerance, s.belly_contact_force,
        )  # fmt: skip
        c = self._cmd
        rec = self.history.record(
            t, reading, wheel, link, pose, (c.v_c, c.kappa_y, c.kappa_p), self._mode(),
            self.operator.axis_y,
        )  # fmt: skip
        self.stability = self.history.last_stability
        roll = body_roll(pose)
        self.roll_max = max(self.roll_max, abs(roll))
        if self.state == State.DRIVE and math.isfinite(rec.margin):
            self.margin_min = min(self.margin_min, rec.margin)
        return roll, pose

    def _on_tipped(
        self, k: int, t: float, reading: Reading, ctl: SnakeController, b: Belief
    ) -> HeadCommand | None:
        """Classify the tip-over; right the robot (or end the run)."""
        s = self.settings
        cls = self.history.classify().to_dict()
        cls["t"] = t
        cls["method_state"] = self.state.value
        self.tipovers.append(cls)
        self.events.append(Event(t, EventKind.TIPPED, cls["mechanism"].lower()))
        self._k_tipped = 0
        if not s.self_righting or len(self.tipovers) > s.max_rightings:
            cls["righted"] = False
            self._finish(Outcome.FAILED, Cause.TIPPED_OVER)
            return None
        if ctl.mode is Mode.LOCAL:
            ctl.resume_shape_shift()
        self.righting = RightingMotion(self.robot, ctl.psi_cmd, s.righting, self.period)
        self._hold_position("righting")
        self.state = State.RIGHTING
        self.events.append(Event(t, EventKind.RIGHTING))
        return self._righting_step(k, t, reading, ctl, b)

    def _righting_step(
        self, k: int, t: float, reading: Reading, ctl: SnakeController, b: Belief
    ) -> HeadCommand | None:
        """One period of the righting motion: its joint targets through a held curve."""
        assert self.righting is not None
        q, _, done = self.righting.step(reading, b.pose.rotation)
        if done:
            ok = self.righting.righted
            self._end_righting(t, ok)
            if not ok:
                self._finish(Outcome.FAILED, Cause.TIPPED_OVER)
                return None
            ctl.resume_shape_shift()
            self.detector.reset()
            self.operator.forget()
            self.state = State.DRIVE
            self._blank_until = k + self._blank_resume
            self.events.append(Event(t, EventKind.RIGHTED))
            return self._hold(HOLD)
        # v_c = 0 on a curve rebuilt (Eq. 17) from the motion's joint targets: the
        # controller sends exactly q, wheels still
        ctl.rebuild_curve(q)
        return self._hold(HOLD)

    def _hold_position(self, motion: str) -> None:
        """Tell a knowledge source that can (the onboard one) to hold its position while
        ``motion`` ("righting" or "local") runs."""
        suspend = getattr(self.knowledge, "suspend_odometry", None)
        if suspend is not None:
            suspend(True, motion)

    def _release_position(self) -> None:
        """End a hold begun by :meth:`_hold_position`: odometry counts travel again."""
        suspend = getattr(self.knowledge, "suspend_odometry", None)
        if suspend is not None:
            suspend(False)

    def _end_righting(self, t: float, righted: bool) -> None:
        self._release_position()
        mot = self.righting
        rec = self.tipovers[-1]
        rec["righted"] = bool(righted)
        rec["righting_time_s"] = mot.elapsed if mot is not None else None
        rec["righting_attempts"] = mot.attempt if mot is not None else 0
        self.righting = None

    # ---------------------------------------------------------------- helpers
    def _finish(self, outcome: Outcome, cause: Cause | None) -> None:
        self.state = State.DONE
        self.outcome, self.cause = outcome, cause

    def _time_limit_cause(self) -> Cause:
        if not self.episodes:
            return Cause.TIME_LIMIT
        prev = self.episodes[-2] if len(self.episodes) > 1 else None
        return classify_failure(self.episodes[-1].report, prev, Cause.TIME_LIMIT)

    def _on_stuck(
        self,
        k: int,
        t: float,
        rep: StuckReport,
        b: Belief,
        reading: Reading,
        ctl: SnakeController,
    ) -> None:
        """Handle a detector report: end the run, start a recovery, or keep driving."""
        s = self.settings  # tip-overs never reach here: decide() judges them first
        where = (
            ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in rep.points)
            or "location unknown"  # no belly sensors: stuck, not located
        )
        self.events.append(Event(t, EventKind.STUCK, where))
        b = self._undo_spin(t, rep, b)
        prev = self.episodes[-1] if self.episodes else None
        plan = None
        if s.method != "shape-shift":
            if self.recoveries >= s.max_recoveries:
                self.episodes.append(Episode(rep, None, t))
                self._finish(
                    Outcome.FAILED, classify_failure(rep, prev, Cause.RECOVERIES_EXHAUSTED)
                )
                return
            if prev is not None and prev.plan is not None and s.method != "paper":
                self.tried.add(prev.plan.key)  # it did not free the robot here
            sup = support_check(self.robot, b, reading, s)
            ter = terrain_check(self.robot, b, rep.points, ctl.psi_cmd)
            plan = self.choose_plan(ctl.psi_cmd, rep, b.pose.up, sup, ter)
            if plan is None:
                self.events.append(Event(t, EventKind.NO_PLAN))
        self.episodes.append(Episode(rep, plan, t))
        self.detector.reset()
        if plan is None:  # keep pushing; look again after one window
            self._blank_until = k + self._blank_window
            return
        plan.start(ctl)
        if s.hold_position_in_local:  # the head is held: odometry would invent travel
            self._hold_position("local")
        self._local_end = k + self._local_steps
        self._settle_n = 0
        assert ctl.local is not None
        self._settle_from = k + int(round(ctl.local.settings.T / self.period))
        self.state = State.RECOVER
        self.events.append(Event(t, EventKind.RECOVER, plan.wheels))

    def choose_plan(
        self,
        psi: np.ndarray,
        report: StuckReport,
        up: np.ndarray,
        support: SupportCheck | None = None,
        terrain: TerrainCheck | None = None,
    ) -> RecoveryPlan | None:
        """The method's plan for ``report`` (None when no plan exists)."""
        robot, s = self.robot, self.settings
        if not report.points:
            return None
        if s.method == "paper":
            return paper_plan(robot, report.points[0], s.planner.base)
        planner = s.planner
        if s.method == "auto-single":  # the same planner with one deforming part only
            planner = replace(planner, multi_part=False)
        return choose_plan(robot, psi, report.points, planner, self.tried, up, support, terrain)
