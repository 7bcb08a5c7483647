"""The field supervisor: drive across a step field, detect stuck states, recover.

Beyond the paper (its Sect. 5): the :class:`~snakeshape.drivers.operator.TerrainOperator`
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

The supervisor is an explicit state machine (:class:`State`), one
:meth:`FieldSupervisor.decide` per period, and uses only the robot's readings:
joint angles, belly forces, motor torques, the head IMU and the head's position
estimate. Whether the tail has passed the field is estimated from the head pose
and the joint angles (forward kinematics), as a real robot would.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np

from snakeshape.autonomy.planner import RecoveryPlan, Verdict, paper_plan, plan_recovery
from snakeshape.autonomy.stuck import StuckDetector, StuckReport
from snakeshape.autonomy.travel import HeadTravel
from snakeshape.control.controller import SnakeController
from snakeshape.drivers.operator import TerrainOperator
from snakeshape.drivers.settings import METHODS, AutonomySettings, check_method
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.robot import RobotParams, forward_kinematics
from snakeshape.kinematics.so3 import matrix_from_quat
from snakeshape.loop import HOLD, HeadCommand
from snakeshape.results import Cause, Event, EventKind, Outcome
from snakeshape.sim.terrain import Terrain

__all__ = [
    "METHODS",
    "AutonomySettings",
    "Episode",
    "FieldSupervisor",
    "State",
    "check_method",
    "classify_failure",
    "field_goal_x",
]


class State(enum.StrEnum):
    """The supervisor's state."""

    DRIVE = "drive"  # shape shift, operator steering, detector watching
    RECOVER = "recover"  # local body shape control of the planned part
    DONE = "done"  # the run has an outcome


@dataclass(frozen=True)
class Episode:
    """A stuck event: the detector's report and the plan executed (None: none)."""

    report: StuckReport
    plan: RecoveryPlan | None
    t: float


def field_goal_x(terrain: Terrain, margin: float) -> float:
    """The x the tail must pass: the far edge of the terrain's boxes plus ``margin``."""
    return max((b.x + b.length / 2 for b in terrain.boxes), default=0.0) + margin


def classify_failure(rep: StuckReport, prev: Episode | None, default: Cause) -> Cause:
    """Why a stuck state was not recovered (paper Fig. 12 and more)."""
    if rep.multiple:
        return Cause.TWO_STUCK_POINTS
    behind = (
        prev is not None and prev.plan is not None and rep.points
        and all(p.front_wheel >= prev.plan.part.rear_wheel for p in rep.points)
    )  # fmt: skip
    if behind:
        return Cause.NEW_STUCK_TRAILING
    return default


def tail_estimate(robot: RobotParams, reading: Reading) -> np.ndarray:
    """World position of the tail point from the head pose and the joint angles."""
    if reading.head_position is None:
        raise SnakeshapeError("the field supervisor needs the head's position estimate")
    psi = np.clip(reading.joint_angles, -robot.joint_limits, robot.joint_limits)
    pose = forward_kinematics(robot, psi, reading.head_position, matrix_from_quat(reading.imu_quat))
    return pose.points[-1]


class FieldSupervisor:
    """Drives a field run: a :class:`~snakeshape.loop.Driver` for :func:`~snakeshape.loop.run_loop`.

    Args:
        robot: robot parameters.
        terrain: the known terrain map (for the operator and the goal).
        settings: the ``[autonomy]`` settings (method, limits, rule, planner, operator).
        period: control period [s].
    """

    def __init__(
        self, robot: RobotParams, terrain: Terrain, settings: AutonomySettings, period: float
    ):
        check_method(settings.method)
        self.robot = robot
        self.settings = settings
        self.period = float(period)
        self.operator = TerrainOperator(robot, terrain, settings.operator)
        self.detector = StuckDetector(settings.rule, period)
        self.goal_x = field_goal_x(terrain, settings.clear_margin)
        self.max_steps = int(round(settings.time_limit / period))
        self._local_steps = max(1, int(round(settings.local_duration / period)))
        self._blank_resume = int(round(settings.blank_after_resume / period))
        self._blank_window = int(round(settings.rule.window / period))
        self.travel = HeadTravel()
        self.state = State.DRIVE
        self.outcome: Outcome | None = None
        self.cause: Cause | None = None
        self.events: list[Event] = []
        self.episodes: list[Episode] = []
        self.tried: set[tuple[int, int, float]] = set()
        self._blank_until = 0
        self._local_end = 0
        self._v = 0.0

    # ----------------------------------------------------------------- driver
    @property
    def label(self) -> str:
        if self.state == State.RECOVER:
            return f"recover {self.recoveries}"
        return self.state.value

    @property
    def recoveries(self) -> int:
        return sum(1 for e in self.episodes if e.plan is not None)

    def start(self, reading: Reading, controller: SnakeController) -> None:
        self.travel.start(reading)

    def extra_metrics(self) -> dict[str, object]:
        """Driver-specific entries merged into ``metrics.json`` (JSON-able values)."""
        return {}

    def decide(
        self, k: int, t: float, reading: Reading, controller: SnakeController
    ) -> HeadCommand | None:
        """One period: judge the last reading, maybe switch mode, command the head."""
        if self.state == State.DONE:
            return None
        self.travel.update(reading, self._v * self.period)
        self._v = 0.0
        if tail_estimate(self.robot, reading)[0] > self.goal_x:
            self.events.append(Event(t, EventKind.CROSSED))
            self._finish(Outcome.CROSSED, None)
            return None
        if k >= self.max_steps:
            self._finish(Outcome.FAILED, self._time_limit_cause())
            return None
        if self.state == State.RECOVER:
            if k < self._local_end:
                return HOLD
            controller.resume_shape_shift()
            self.detector.reset()
            self.events.append(Event(t, EventKind.RESUME))
            self.state = State.DRIVE
            self._blank_until = k + self._blank_resume
        if k >= self._blank_until:
            rep = self.detector.update(self.travel.commanded, self.travel.distance, reading)
            if rep is not None:
                self._on_stuck(k, t, rep, reading, controller)
                if self.state != State.DRIVE:
                    return None if self.state == State.DONE else HOLD
        assert reading.head_position is not None  # checked by tail_estimate
        head = self.operator.command(reading.head_position, matrix_from_quat(reading.imu_quat))
        self._v = head.v_c
        return head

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
        self, k: int, t: float, rep: StuckReport, reading: Reading, ctl: SnakeController
    ) -> None:
        """Handle a detector report: end the run, start a recovery, or keep driving."""
        s = self.settings
        if rep.tipped_over:
            self.events.append(Event(t, EventKind.TIPPED))
            self._finish(Outcome.FAILED, Cause.TIPPED_OVER)
            return
        where = ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in rep.points) or "?"
        self.events.append(Event(t, EventKind.STUCK, where))
        prev = self.episodes[-1] if self.episodes else None
        plan = None
        if s.method != "shape-shift":
            if self.recoveries >= s.max_recoveries:
                self.episodes.append(Episode(rep, None, t))
                self._finish(
                    Outcome.FAILED, classify_failure(rep, prev, Cause.RECOVERIES_EXHAUSTED)
                )
                return
            if prev is not None and prev.plan is not None and s.method == "auto":
                self.tried.add(prev.plan.key)  # it did not free the robot here
            up = matrix_from_quat(reading.imu_quat)[2]  # world up in the head frame
            plan = self.choose_plan(ctl.psi_cmd, rep, up)
            if plan is None:
                self.events.append(Event(t, EventKind.NO_PLAN))
        self.episodes.append(Episode(rep, plan, t))
        self.detector.reset()
        if plan is None:  # keep pushing; look again after one window
            self._blank_until = k + self._blank_window
            return
        ctl.start_local(plan.part, replace(plan.settings, switch_back_after=None))
        self._local_end = k + self._local_steps
        self.state = State.RECOVER
        self.events.append(
            Event(t, EventKind.RECOVER, f"{plan.part.front_wheel}-{plan.part.rear_wheel}")
        )

    def choose_plan(
        self, psi: np.ndarray, report: StuckReport, up: np.ndarray
    ) -> RecoveryPlan | None:
        """The method's plan for ``report`` (None when no plan exists)."""
        robot, s = self.robot, self.settings
        if not report.points:
            return None
        if s.method == "paper":
            return paper_plan(robot, report.points[0], s.planner.base)
        pl = s.planner
        plans = plan_recovery(robot, psi, report.points, pl, exclude=self.tried, up=up)
        if not plans and len(report.points) > 1:  # no single arch covers both: strongest first
            plans = plan_recovery(robot, psi, report.points[:1], pl, exclude=self.tried, up=up)
        passing = [p for p in plans if p.passed]
        if passing:
            return passing[0]
        # next to a part's end a stuck point cannot rise much: the best flag-free lift
        low = [p for p in plans if p.verdict == Verdict.LOW_LIFT and p.clearance > 0.015]
        return max(low, key=lambda p: p.clearance) if low else None
