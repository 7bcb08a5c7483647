"""The console's driver: a person's commands from the page, applied once per period.

:class:`ConsoleDriver` is a :class:`~snakeshape.loop.Driver` for
:func:`~snakeshape.loop.run_loop`. The page never calls into the loop: its handlers
put commands (:class:`SetHead`, :class:`Execute`, ...) on a thread-safe queue and
:meth:`ConsoleDriver.decide` applies them at the start of the next period, so the
loop never waits for a browser. Each period it also

* paces the loop to wall-clock time × ``speed`` (when the robot is simulated;
  hardware paces itself in ``advance``), waiting on the queue so that a command
  arriving mid-wait is applied at once;
* holds while paused (``Step`` lets ``n`` periods pass);
* asks its :class:`~snakeshape.knowledge.KnowledgeSource` for the period's
  :class:`~snakeshape.knowledge.Belief` (once: the autonomous operator is handed
  the same belief, never a second estimate) and keeps it as :attr:`ConsoleDriver.belief`;
* in **manual** mode returns the operator's head command (v_c, κ_y, κ_p and the
  roll θ of Eq. 2; the held command in local mode) and watches the robot with a
  :class:`~snakeshape.autonomy.stuck.StuckDetector` on its own signals (travel
  and roll from the pose estimate);
* in **autonomous** mode delegates to a
  :class:`~snakeshape.drivers.field.FieldSupervisor` (map operator, stuck
  detector, :func:`~snakeshape.autonomy.planner.plan_recovery`, local control,
  resume on the Eq. 17 curve) toward the mission's ``goal_x`` and falls back to
  manual, holding, when it finishes;
* estimates the contacts the recovery desk's support check needs
  (:func:`~snakeshape.drivers.field.support_check`, as the field supervisor does);
* publishes a :class:`ConsoleStatus` snapshot (replaced, never mutated) for the page.

The driver knows only the belief and the reading: it cannot name the simulator
(nothing here imports :mod:`snakeshape.sim`); the session, where the run is
assembled, holds the twin and chooses the knowledge source.
"""

from __future__ import annotations

import math
import queue
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from snakeshape.autonomy.planner import start_parts, wheels_text
from snakeshape.autonomy.preview import SupportCheck
from snakeshape.autonomy.stuck import StuckDetector, StuckReport, StuckRule
from snakeshape.autonomy.travel import HeadTravel
from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.drivers.field import FieldSupervisor, support_check
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams
from snakeshape.knowledge.belief import Belief, KnowledgeSource
from snakeshape.loop import HOLD, HeadCommand
from snakeshape.results import Event, EventKind

MAX_SPEED = 50.0  # largest real-time factor the pacing accepts


# ------------------------------------------------------------------ commands
@dataclass(frozen=True)
class SetHead:
    """New head command for shape shift (clipped to the robot's limits)."""

    head: HeadCommand


@dataclass(frozen=True)
class Pause:
    pass


@dataclass(frozen=True)
class Run:
    """Leave the pause."""


@dataclass(frozen=True)
class Step:
    """Pause (if running) and let ``n`` periods pass."""

    n: int = 1


@dataclass(frozen=True)
class SetAutonomous:
    """Switch between manual driving (False) and the autonomous operator (True)."""

    on: bool


@dataclass(frozen=True)
class Execute:
    """Start local body shape control of ``part`` with ``settings`` (manual mode);
    ``more``: further parts behind it, each with its p_st in its own Σ_base, at once."""

    part: DeformingPart
    settings: LocalSettings
    note: str = ""
    more: tuple[tuple[DeformingPart, tuple[float, float, float]], ...] = ()


@dataclass(frozen=True)
class Resume:
    """Rebuild the curve from the commanded shape (Eq. 17) and resume shape shift."""


@dataclass(frozen=True)
class SetSpeed:
    """Pace the loop at ``speed`` × real time."""

    speed: float


@dataclass(frozen=True)
class EStop:
    """Emergency stop: head speed 0, the autonomous operator and local control off, the
    joints held at the commanded shape; latched (driving commands are refused) until
    :class:`Release`. ``source`` names what pressed it (the button, the Escape key)."""

    source: str = "page"


@dataclass(frozen=True)
class Release:
    """Lift the e-stop: the robot stays still until the next head command."""


@dataclass(frozen=True)
class Reset:
    """End this run; the session starts a fresh twin."""


@dataclass(frozen=True)
class Quit:
    """End this run and the session."""


ConsoleCommand = (
    SetHead | Pause | Run | Step | SetAutonomous | Execute | Resume | SetSpeed | Reset | Quit
    | EStop | Release
)  # fmt: skip


#: the robot events the page announces as alerts, in words
ALERTED_EVENTS = {
    EventKind.STUCK: "stuck",
    EventKind.NO_PLAN: "no feasible recovery plan",
    EventKind.TIPPED: "tipped over",
    EventKind.RIGHTING: "self-righting",
    EventKind.RIGHTED: "righted",
    EventKind.CROSSED: "crossed (as the robot believes)",
}


class ConsoleStatus(NamedTuple):
    """What the page shows, as of the last period (one immutable snapshot)."""

    k: int
    t: float
    real_time_factor: float
    speed: float
    paused: bool
    autonomous: bool
    mode: str  # the controller's mode: "shape_shift" | "local"
    label: str
    detector: str  # the stuck detector's state, in words
    report: StuckReport | None  # the last stuck report (kept for Suggest)
    head: HeadCommand  # the manual head command
    reading: Reading | None
    errors: tuple[str, ...]
    ended: str | None  # why the run ended (None while it runs)
    knowledge: str = "onboard"  # the knowledge mode (KNOWLEDGE_MODES)
    belief: Belief | None = None  # what the robot knew after ``reading``
    support: SupportCheck | None = None  # contacts of that belief (the desk's support check)
    estopped: bool = False  # the e-stop is latched (EStop until Release)
    commanded: np.ndarray | None = None  # the controller's joint command (local control's start)
    alerts: tuple[tuple[int, str], ...] = ()  # the latest alerts (number, text), oldest first


def check_speed(speed: float, name: str = "the speed") -> float:
    """A real-time factor in (0, MAX_SPEED] (``name``: how the message calls it, e.g. the
    CLI's ``--speed``)."""
    try:
        v = float(speed)
    except (TypeError, ValueError):
        msg = f"{name} must be a number of times real time in (0, {MAX_SPEED:g}], got {speed!r}"
        raise SnakeshapeError(msg) from None
    if not (math.isfinite(v) and 0.0 < v <= MAX_SPEED):
        raise SnakeshapeError(
            f"{name} must be a number of times real time in (0, {MAX_SPEED:g}], got {speed!r}"
        )
    return v


def clip_head(robot: RobotParams, head: HeadCommand, max_speed: float = 0.2) -> HeadCommand:
    """``head`` with |v_c| ≤ ``max_speed``, |κ| within ψ_lim / 2l, |θ| ≤ π; refuses NaN."""
    vals = (head.v_c, head.kappa_y, head.kappa_p, head.roll)
    if not all(math.isfinite(float(v)) for v in vals):
        raise SnakeshapeError(f"head command must be finite, got {head}")
    ky, kp = robot.max_yaw_curvature, robot.max_pitch_curvature
    return HeadCommand(
        float(np.clip(head.v_c, -max_speed, max_speed)),
        float(np.clip(head.kappa_y, -ky, ky)),
        float(np.clip(head.kappa_p, -kp, kp)),
        float(np.clip(head.roll, -math.pi, math.pi)),
    )


class HeldBelief:
    """A :class:`~snakeshape.knowledge.KnowledgeSource` handing on the belief the console
    driver already has this period (the estimator runs once per period, never twice)."""

    def __init__(self, driver: ConsoleDriver):
        self._driver = driver
        self.mode = driver.knowledge.mode

    def _belief(self) -> Belief:
        b = self._driver.belief
        if b is None:
            raise SnakeshapeError("the run has not started: no belief yet")
        return b

    def start(self, reading: Reading) -> Belief:
        return self._belief()

    def update(self, k: int, reading: Reading) -> Belief:
        return self._belief()

    def summary(self) -> dict[str, object]:
        return self._driver.knowledge.summary()


class ConsoleDriver:
    """A :class:`~snakeshape.loop.Driver` steered by commands from the page.

    Args:
        robot: robot parameters.
        period: control period [s].
        knowledge: what the robot knows each period (onboard, oracle or blind); asked
            once per period, in :meth:`start` and :meth:`decide`.
        goal_x: the mission of the autonomous operator: the x the believed tail must
            pass [m] (start frame); None: manual driving only.
        commands: the queue the page writes to (shared across runs of a session).
        speed: pacing, × real time.
        autonomy: the autonomous operator's settings (default: ``AutonomySettings()``).
        rule: the stuck rule watched in manual mode.
        realtime: pace the loop (False: as fast as it runs, e.g. on hardware or in tests).
        real_time_robot: the robot keeps its own period (hardware): Pause, Step and
            the speed are refused (a real robot cannot wait for the page).
        clock: monotonic wall clock [s] (injectable for tests).
        axis_y: the mission's axis (the autonomous operator's lanes lie around it) [m].
    """

    def __init__(
        self,
        robot: RobotParams,
        period: float,
        knowledge: KnowledgeSource,
        goal_x: float | None = None,
        commands: queue.Queue[ConsoleCommand] | None = None,
        speed: float = 1.0,
        autonomy: AutonomySettings | None = None,
        rule: StuckRule | None = None,
        realtime: bool = True,
        clock: Callable[[], float] = time.monotonic,
        axis_y: float = 0.0,
        real_time_robot: bool = False,
    ):
        if not isinstance(knowledge, KnowledgeSource):
            raise SnakeshapeError(
                f"the console driver needs a KnowledgeSource, got {type(knowledge).__name__}"
            )
        self.robot = robot
        self.period = float(period)
        self.knowledge = knowledge
        self.goal_x = None if goal_x is None else float(goal_x)
        self.axis_y = float(axis_y)
        self.belief: Belief | None = None
        self.support: SupportCheck | None = None
        self.commands: queue.Queue[ConsoleCommand] = commands or queue.Queue()
        self.speed = check_speed(speed)
        self.autonomy = autonomy or AutonomySettings()
        self.rule = rule or self.autonomy.rule
        self.realtime = realtime and not real_time_robot
        self.real_time_robot = real_time_robot
        self.clock = clock
        self.detector = StuckDetector(self.rule, self.period)
        self._window = max(2, int(round(self.rule.window / self.period)))
        self.travel = HeadTravel()
        self.head = HOLD
        self.paused = False
        self.estopped = False
        self.supervisor: FieldSupervisor | None = None
        self.events: list[Event] = []
        self.notes: list[tuple[float, str]] = []  # operator actions, for metrics.json
        self.errors: deque[str] = deque(maxlen=6)
        #: every change of mode or operator, refused command and robot event, in words:
        #: (number, text); the page shows each as an alert (numbers only grow)
        self.alerts: deque[tuple[int, str]] = deque(maxlen=32)
        self._alerts = 0
        self._events_alerted = 0
        self.recoveries = 0
        self.end_reason: str | None = None
        self.report: StuckReport | None = None
        self.status: ConsoleStatus | None = None
        self._stuck_now = False
        self._samples = 0
        self._steps_left = 0
        self._v = 0.0
        self._k = 0
        self._t = 0.0
        self._k_auto = 0
        self._sup_events = 0
        self._reading: Reading | None = None
        self._ctl: SnakeController | None = None
        self._sync_k = 0
        self._sync_wall = 0.0
        self._rate: deque[tuple[int, float]] = deque(maxlen=41)
        self._detector_text = "waiting"

    # ----------------------------------------------------------------- driver
    @property
    def label(self) -> str:
        if self.supervisor is not None:
            return f"auto {self.supervisor.label}"
        if self._ctl is not None and self._ctl.mode == Mode.LOCAL:
            return f"recover {self.recoveries}"
        return "manual"

    @property
    def autonomous(self) -> bool:
        return self.supervisor is not None

    def start(self, reading: Reading, controller: SnakeController) -> None:
        self._reading, self._ctl = reading, controller
        b = self._know(self.knowledge.start(reading), reading)
        self.travel.start(b.pose.position)
        self._resync(0)
        self._publish(0, 0.0, reading, controller, None)

    def decide(
        self, k: int, t: float, reading: Reading, controller: SnakeController
    ) -> HeadCommand | None:
        """Apply the page's commands, wait for the period's wall time, command the head."""
        self._k, self._t, self._reading, self._ctl = k, t, reading, controller
        b = self._know(self.knowledge.update(k, reading), reading)
        self.travel.update(b.pose.position, b.pose.rotation, self._v * self.period)
        self._v = 0.0
        self._drain()
        if self.paused and self.end_reason is None:
            self._hold_paused(k, t, reading, controller)
        if self.end_reason is not None:
            self._publish(k, t, reading, controller, None)
            return None
        if self._steps_left > 0:
            self._steps_left -= 1
        self._pace(k)
        if self.end_reason is not None:
            self._publish(k, t, reading, controller, None)
            return None
        head = self._autonomous(k, t, reading, controller) if self.supervisor else None
        if head is None:
            head = self._manual(t, reading, controller)
        if self.estopped:
            head = HOLD
        self._v = head.v_c if controller.mode == Mode.SHAPE_SHIFT else 0.0
        self._publish(k, t, reading, controller, head)
        return head

    # ----------------------------------------------------------- per period
    def _know(self, belief: Belief, reading: Reading) -> Belief:
        """Keep this period's belief and the contacts it implies (read by every decision)."""
        self.belief = belief
        self.support = support_check(self.robot, belief, reading, self.autonomy)
        return belief

    def _manual(self, t: float, reading: Reading, ctl: SnakeController) -> HeadCommand:
        if ctl.mode == Mode.LOCAL:
            self._detector_text = "off (local control)"
            return HOLD
        assert self.belief is not None
        rep = self.detector.update(
            self.travel.commanded,
            self.travel.distance,
            reading,
            self.belief.pose.roll,
            self.belief.loads,
        )
        self._samples += 1
        if rep is not None:
            self.report = rep
            if not self._stuck_now:
                where = (
                    ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in rep.points)
                    or "location unknown"  # no belly sensors: stuck, not located
                )
                kind = EventKind.TIPPED if rep.tipped_over else EventKind.STUCK
                self.events.append(Event(t, kind, "" if rep.tipped_over else where))
                if rep.tipped_over and self.head != HOLD:  # on its side: stop the head
                    self.head = HOLD
                    self._note(t, "tipped over: head stopped (v = 0)")
            self._stuck_now = True
            self._detector_text = describe_report(rep)
        else:
            self._stuck_now = False
            if self._samples < self._window:
                self._detector_text = "watching (window filling)"
            elif abs(self.head.v_c) < 1e-9:
                self._detector_text = "idle (no head speed)"
            else:
                self._detector_text = "moving"
        return self.head

    def _autonomous(
        self, k: int, t: float, reading: Reading, ctl: SnakeController
    ) -> HeadCommand | None:
        sup = self.supervisor
        assert sup is not None
        head = sup.decide(k - self._k_auto, t, reading, ctl)
        self._sync_supervisor_events()
        if head is None:
            outcome = sup.outcome.value if sup.outcome is not None else "ended"
            cause = f" ({sup.cause.value})" if sup.cause is not None else ""
            self._note(t, f"autonomous operator finished: {outcome}{cause}; manual, holding")
            self.supervisor = None
            self.head = HOLD
            self.detector.reset()
            self._samples = 0
            return None
        self._detector_text = f"autonomous: {sup.label}"
        if sup.episodes:
            self.report = sup.episodes[-1].report
        return head

    def _sync_supervisor_events(self) -> None:
        sup = self.supervisor
        if sup is None:
            return
        new = sup.events[self._sup_events :]
        self.events.extend(new)
        self._sup_events += len(new)

    # -------------------------------------------------------------- commands
    def _drain(self) -> None:
        while True:
            try:
                cmd = self.commands.get_nowait()
            except queue.Empty:
                return
            self.apply(cmd)

    def apply(self, cmd: ConsoleCommand) -> None:
        """Apply one command now (on the loop's thread); bad commands become errors."""
        try:
            self._apply(cmd)
        except SnakeshapeError as exc:
            self.error(str(exc))

    def error(self, message: str) -> None:
        self.errors.append(f"t = {self._t:.2f} s: {message}")
        self._alert(message)

    def _note(self, t: float, what: str) -> None:
        self.notes.append((t, what))
        self._alert(what)

    def _alert(self, text: str) -> None:
        self._alerts += 1
        self.alerts.append((self._alerts, f"t = {self._t:.2f} s: {text}"))

    def _alert_events(self) -> None:
        """An alert for each new robot event (stuck, tip-over, righting, crossing)."""
        for e in self.events[self._events_alerted :]:
            what = ALERTED_EVENTS.get(e.kind)
            if what is not None:
                self._alert(what + (f" ({e.detail})" if e.detail else ""))
        self._events_alerted = len(self.events)

    def _e_stop(self, source: str) -> None:
        """Head to HOLD, operator and local control off: the shape shift at v = 0 keeps
        every joint target where it is (the commanded shape)."""
        ctl, t = self._ctl, self._t
        if self.supervisor is not None:
            self._sync_supervisor_events()
            self.supervisor = None
        if ctl is not None and ctl.mode == Mode.LOCAL:
            ctl.resume_shape_shift()  # freezes the body at the commanded shape
        self.head = HOLD
        self._v = 0.0
        self.detector.reset()
        self._samples = 0
        if not self.estopped:
            self._note(t, f"E-STOP ({source}): head stopped (v = 0), joints held")
            self.error(f"E-STOP ({source}): head stopped, joints held; Release to drive again")
        self.estopped = True

    _REFUSED_WHILE_ESTOPPED = (SetHead, Execute, Resume)
    _REFUSED_IN_REAL_TIME = (Pause, Step, SetSpeed)

    def _apply(self, cmd: ConsoleCommand) -> None:
        ctl, t = self._ctl, self._t
        if self.real_time_robot and isinstance(cmd, self._REFUSED_IN_REAL_TIME):
            raise SnakeshapeError(
                "a real robot runs in real time: Pause, Step and the speed are for the "
                "twin; stop the head or press E-STOP instead"
            )
        if isinstance(cmd, EStop):
            self._e_stop(cmd.source)
            return
        if isinstance(cmd, Release):
            if self.estopped:
                self.estopped = False
                self._note(t, "e-stop released (holding until the next head command)")
            return
        if self.estopped and (
            isinstance(cmd, self._REFUSED_WHILE_ESTOPPED)
            or (isinstance(cmd, SetAutonomous) and cmd.on)
        ):
            raise SnakeshapeError("E-STOP is on: press Release before driving")
        if isinstance(cmd, SetHead):
            self.head = clip_head(self.robot, cmd.head)
        elif isinstance(cmd, Pause):
            self.paused = True
        elif isinstance(cmd, Run):
            self.paused = False
            self._steps_left = 0
        elif isinstance(cmd, Step):
            if cmd.n < 1:
                raise SnakeshapeError(f"step count must be ≥ 1, got {cmd.n}")
            self.paused = True
            self._steps_left += int(cmd.n)
        elif isinstance(cmd, SetSpeed):
            self.speed = check_speed(cmd.speed)
            self._resync(self._k)
        elif isinstance(cmd, SetAutonomous):
            self._set_autonomous(cmd.on)
        elif isinstance(cmd, Execute):
            if ctl is None:
                raise SnakeshapeError("the run has not started")
            if self.supervisor is not None:
                raise SnakeshapeError("the autonomous operator drives: switch to manual first")
            start_parts(ctl, cmd.part, cmd.settings, cmd.more)
            self.recoveries += 1
            targets = (cmd.settings.target_point, *(tp for _, tp in cmd.more))
            wheels = wheels_text((cmd.part, *(q for q, _ in cmd.more)))
            self.events.append(Event(t, EventKind.RECOVER, wheels))
            pts = "; ".join(f"({tp[0]:.3f}, {tp[1]:.3f}, {tp[2]:.3f})" for tp in targets)
            what = f"execute wheels {wheels}, p_st = {pts} {cmd.note}"
            self._note(t, what.strip())
            self.detector.reset()
            self._samples = 0
        elif isinstance(cmd, Resume):
            if ctl is None or ctl.mode != Mode.LOCAL:
                raise SnakeshapeError("resume: the robot is already under shape shift control")
            if self.supervisor is not None:
                raise SnakeshapeError("the autonomous operator drives: switch to manual first")
            ctl.resume_shape_shift()
            self.events.append(Event(t, EventKind.RESUME))
            self._note(t, "resume shape shift (Eq. 17)")
            self.detector.reset()
            self._samples = 0
            self._stuck_now = False
        elif isinstance(cmd, Reset):
            self.end_reason = "reset"
        elif isinstance(cmd, Quit):
            self.end_reason = "quit"
        else:  # pragma: no cover - the union is closed
            raise SnakeshapeError(f"unknown console command {cmd!r}")

    def _set_autonomous(self, on: bool) -> None:
        ctl, t = self._ctl, self._t
        if on == self.autonomous:
            return
        if not on:
            self._sync_supervisor_events()
            self.supervisor = None
            self.head = HOLD
            self.detector.reset()
            self._samples = 0
            self._note(t, "manual driving (holding)")
            return
        if self.goal_x is None:
            raise SnakeshapeError("the autonomous operator needs a mission (goal_x)")
        if ctl is None or self._reading is None or self.belief is None:
            raise SnakeshapeError("the run has not started")
        if ctl.mode == Mode.LOCAL:
            ctl.resume_shape_shift()
            self.events.append(Event(t, EventKind.RESUME))
        sup = FieldSupervisor(self.robot, HeldBelief(self), self.autonomy, self.period,
                              self.goal_x, axis_y=self.axis_y)  # fmt: skip
        sup.start(self._reading, ctl)
        self.supervisor = sup
        self._sup_events = 0
        self._k_auto = self._k
        self._note(t, f"autonomous operator on (method {self.autonomy.method})")

    # ------------------------------------------------------------ waiting
    def _resync(self, k: int) -> None:
        self._sync_k, self._sync_wall = k, self.clock()

    def _wait(self, seconds: float) -> None:
        """Wait up to ``seconds`` for a command; apply it."""
        try:
            cmd = self.commands.get(timeout=max(0.0, seconds))
        except queue.Empty:
            return
        self.apply(cmd)

    def _hold_paused(self, k: int, t: float, reading: Reading, ctl: SnakeController) -> None:
        while self.paused and self._steps_left == 0 and self.end_reason is None:
            self._publish(k, t, reading, ctl, None)
            self._wait(0.1)
        self._resync(k)

    def _pace(self, k: int) -> None:
        """Wait until period ``k`` is due at ``speed`` × real time (commands wake it)."""
        if not self.realtime:
            return
        while self.end_reason is None:
            due = self._sync_wall + (k - self._sync_k) * self.period / self.speed
            now = self.clock()
            if now >= due:
                if now - due > 0.5:  # far behind (a slow machine): do not rush to catch up
                    self._resync(k)
                return
            self._wait(due - now)
            if self.paused and self._steps_left == 0:
                return  # paused mid-wait: the next period holds

    # ------------------------------------------------------------ snapshot
    def _publish(
        self, k: int, t: float, reading: Reading, ctl: SnakeController, head: HeadCommand | None
    ) -> None:
        self._alert_events()
        now = self.clock()
        if not self.paused:
            self._rate.append((k, now))
        rtf = 0.0
        if len(self._rate) > 1 and not self.paused:
            (k0, w0), (k1, w1) = self._rate[0], self._rate[-1]
            rtf = (k1 - k0) * self.period / max(w1 - w0, 1e-9)
        self.status = ConsoleStatus(
            k, t, rtf, self.speed, self.paused, self.autonomous, ctl.mode.value, self.label,
            self._detector_text, self.report, self.head, reading, tuple(self.errors),
            self.end_reason, self.knowledge.mode, self.belief, self.support, self.estopped,
            ctl.psi_cmd.copy(), tuple(self.alerts),
        )  # fmt: skip


def describe_report(rep: StuckReport) -> str:
    """A stuck report in words: where, how strong, or tipped over."""
    if rep.tipped_over:
        return "tipped over"
    if not rep.points:
        return f"stuck (wheel motors saturated, {rep.saturation_fraction:.0%})"
    where = "; ".join(
        f"wheels {p.front_wheel}-{p.rear_wheel} ({p.force:.0f} N)" for p in rep.points
    )
    return f"stuck at {where}, progress {rep.progress_ratio:.0%}"
