"""A console session: the twin in its own thread, driven through the one loop.

:class:`ConsoleSession` runs :func:`~snakeshape.loop.run_loop` on the scenario's
twin with a :class:`~snakeshape.console.driver.ConsoleDriver` and the normal
observers: :class:`~snakeshape.observers.log.RunLog` (``log.csv``, the same columns
as ``snakeshape run``) and a :class:`SceneFeed` that keeps only the latest frame
for the page (it never blocks and never waits: a slow or closed page drops frames).
When a run ends (quit, reset, the session's time limit, an error) its
``metrics.json`` is written (and the run's figures); a reset moves the finished
run into ``OUT/run-N/`` and starts a fresh twin, so ``OUT`` always holds the
latest run and ``snakeshape console --replay OUT`` replays it.

This is where a console run is assembled, so this is the one place that holds the
twin: it builds it (:func:`~snakeshape.experiments.runner.make_twin`), chooses the
knowledge source (:func:`~snakeshape.experiments.runner.make_knowledge`: ``onboard``,
``oracle`` or ``blind``) and the mission (:func:`mission`), and hands the driver only
the knowledge source and the mission. The twin's true head pose reaches the page
through the :class:`SceneFeed`, for display only (the ghost robot, the pose error
labelled ground truth); metrics judge the run from ground truth afterwards.
"""

from __future__ import annotations

import math
import queue
import shutil
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from snakeshape.console.driver import ConsoleCommand, ConsoleDriver, ConsoleStatus, Quit, Reset
from snakeshape.control.controller import Command, SnakeController
from snakeshape.drivers.settings import AutonomySettings, check_knowledge
from snakeshape.errors import SnakeshapeError, require_positive
from snakeshape.experiments.scenario import Scenario
from snakeshape.interface import GroundTruth, Reading, RobotInterface
from snakeshape.io import write_json
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.knowledge.belief import Belief
from snakeshape.loop import Driver, HeadCommand, run_loop
from snakeshape.observers.log import RunLog
from snakeshape.results import Cause, EventKind, Outcome, RunMetrics, describe_error

MAP_EVERY_S = 0.5  # wall seconds between snapshots of the sensed map (the page redraws ≤ 2 Hz)


class MapView(NamedTuple):
    """A snapshot of a gridded height map for the page (copies), cell ``[i, j]`` covering
    ``[x0 + i·cell, x0 + (i+1)·cell) × [y0 + j·cell, y0 + (j+1)·cell)``.

    Attributes:
        x0, y0, cell: the grid [m].
        heights: (nx, ny) [m], NaN where unknown.
        variance: (nx, ny) [m²] (NaN where unknown or not kept).
        observed: (nx, ny) bool: known cells.
        serial: increases with each snapshot (the page redraws only a new one).
    """

    x0: float
    y0: float
    cell: float
    heights: np.ndarray
    variance: np.ndarray
    observed: np.ndarray
    serial: int


class Frame(NamedTuple):
    """What the scene shows of one period."""

    k: int
    t: float
    reading: Reading
    mode: str
    part: DeformingPart | None  # the deforming part under local control
    d_c: float
    V2: float
    label: str
    belief: Belief | None = None  # what the robot knew (the body is drawn from it)
    truth: tuple[np.ndarray, np.ndarray] | None = None  # true head pose of that belief
    ground: MapView | None = None  # the newest snapshot of the robot's map (gridded maps)


def map_view(ground: Any, serial: int) -> MapView | None:
    """A snapshot of ``ground`` if it is a gridded map (``grid()``, e.g. the
    :class:`~snakeshape.mapping.elevation.ElevationMap`); None otherwise."""
    grid = getattr(ground, "grid", None)
    if grid is None:
        return None
    g = grid()
    h = np.asarray(g.heights, dtype=float)
    var = getattr(g, "variance", None)
    var = np.full(h.shape, np.nan) if var is None else np.asarray(var, dtype=float)
    obs = getattr(g, "observed", None)
    obs = np.isfinite(h) if obs is None else np.asarray(obs, dtype=bool) & np.isfinite(h)
    return MapView(float(g.x0), float(g.y0), float(g.cell), h, var, obs, serial)


class SceneFeed:
    """Observer keeping the latest frame (O(1) per period, no waiting; the sensed map is
    copied at most every :data:`MAP_EVERY_S` wall seconds, on the loop's thread).

    A robot with :class:`~snakeshape.interface.GroundTruth` (the twin) adds its true
    head pose to each frame, for display only; it is the pose at the reading the
    driver's belief came from (the previous period's), so the two are comparable.
    """

    def __init__(self, map_every: float = MAP_EVERY_S) -> None:
        self.frame: Frame | None = None
        self.ready = threading.Event()
        self.map_every = float(map_every)
        self._ctl: SnakeController | None = None
        self._truth: GroundTruth | None = None
        self._prev_truth: tuple[np.ndarray, np.ndarray] | None = None
        self._period = 0.05
        self._map: MapView | None = None
        self._map_wall = -math.inf
        self._serial = 0

    def _true_pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self._truth is None:
            return None
        p, R = self._truth.true_head_pose()
        return np.array(p, dtype=float), np.array(R, dtype=float)

    def _ground(self, belief: Belief | None) -> MapView | None:
        now = time.monotonic()
        if belief is not None and now - self._map_wall >= self.map_every:
            self._map_wall = now
            self._serial += 1
            self._map = map_view(belief.ground, self._serial)
        return self._map

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        self._ctl = controller
        self._period = robot.period
        self._truth = robot if isinstance(robot, GroundTruth) else None
        self._map, self._map_wall = None, -math.inf
        truth = self._prev_truth = self._true_pose()
        self.frame = Frame(0, 0.0, reading, controller.mode.value, None, math.nan, math.nan, "",
                           None, truth)  # fmt: skip
        self.ready.set()

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        info = cmd.local
        part = self._ctl.part if self._ctl is not None else None
        d_c, V2 = (float(info.d_c), float(info.V2)) if info is not None else (math.nan, math.nan)
        b = getattr(driver, "belief", None)
        truth, self._prev_truth = self._prev_truth, self._true_pose()
        self.frame = Frame(k, k * self._period, reading, cmd.mode.value, part, d_c, V2,
                           driver.label, b, truth, self._ground(b))  # fmt: skip
        self.ready.set()

    def close(self, error: str | None) -> None:
        self.ready.set()


def autonomy_settings(sc: Scenario, knowledge: str | None = None) -> AutonomySettings:
    """The scenario's ``[autonomy]`` settings, or the defaults (method ``auto``); with
    ``knowledge`` that mode instead of theirs."""
    a = sc.autonomy
    a = a if isinstance(a, AutonomySettings) else AutonomySettings()
    return a if knowledge is None else replace(a, knowledge=check_knowledge(knowledge))


def knowledge_mode(sc: Scenario, knowledge: str | None = None) -> str:
    """The console's knowledge mode: ``knowledge``, else the scenario's ``[autonomy]
    knowledge``, else ``onboard``."""
    if knowledge is not None:
        return check_knowledge(knowledge)
    return check_knowledge(sc.autonomy.knowledge) if sc.autonomy is not None else "onboard"


def mission(sc: Scenario) -> float:
    """The x the tail must pass [m]: a field's mission
    (:func:`~snakeshape.experiments.runner.mission_goal_x`), else the scenario's
    ``success.clear_x``, else the far edge of its boxes plus the clear margin."""
    from snakeshape.experiments.runner import mission_goal_x

    if sc.autonomy is None and sc.success.clear_x is not None:
        return float(sc.success.clear_x)
    return mission_goal_x(sc, autonomy_settings(sc))


def console_metrics(
    sc: Scenario, driver: ConsoleDriver, log: RunLog, twin: Any, *, wall_seconds: float,
    error: str | None, rate_limited: int, error_cause: Cause | None = None,
    extra: dict[str, Any] | None = None,
) -> RunMetrics:  # fmt: skip
    """``metrics.json`` of a console run (kind ``console``): the same fields as a run's.

    Outcome, judged at the end by the field's rule
    (:func:`~snakeshape.experiments.metrics.judge_outcome`) from ground truth: ``failed``
    (tipped over) when the true body ended on its side or back (roll beyond the stuck
    rule's ``max_roll``), ``succeeded`` (``crossed`` on a field) when the true tail got
    past the mission's ``goal_x`` (:func:`mission`), ``failed`` otherwise, ``error``
    after an error. Without ground truth (hardware) the belief's roll and tail estimate
    stand in. ``extra.knowledge``: the knowledge source's summary.
    """
    from snakeshape.experiments.metrics import (
        common_metrics,
        judge_outcome,
        local_metrics,
        phase_metrics,
        true_body_roll,
    )

    common = common_metrics(sc, log, twin)
    goal = driver.goal_x
    tail = common.get("tail_x_final_m")
    cleared = None if goal is None or tail is None else bool(tail > goal)
    roll = true_body_roll(twin)
    if roll is None and driver.belief is not None:
        roll = driver.belief.pose.roll
    ended_tipped = roll is not None and abs(roll) > driver.autonomy.rule.max_roll
    believed = any(e.kind == EventKind.CROSSED for e in driver.events)
    outcome, cause = judge_outcome(
        field=sc.autonomy is not None, goal_x=goal, tail_x=tail, ended_tipped=ended_tipped,
        believed_crossed=believed, error=error, error_cause=error_cause,
    )  # fmt: skip
    seed = sc.terrain_params.get("seed") if sc.terrain_params else None
    extra = {
        "knowledge": driver.knowledge.summary(),
        "console": {
            "knowledge": driver.knowledge.mode,
            "ended_tipped": ended_tipped,
            "ended": driver.end_reason or ("error" if error else "time limit"),
            "speed": driver.speed,
            "recoveries_executed": driver.recoveries,
            "actions": [{"t": t, "what": w} for t, w in driver.notes],
            "errors": list(driver.errors),
        },
        **(extra or {}),
    }
    return RunMetrics(
        scenario=sc.name, kind="console", outcome=outcome, success=outcome in (
            Outcome.SUCCEEDED, Outcome.CROSSED), failure_cause=cause, method=None,
        seed=int(seed) if seed is not None else None,
        sim_seconds=float(getattr(twin, "time", log.n * sc.period)), wall_seconds=wall_seconds,
        phases=phase_metrics(sc, log, log.label_spans(), sc.success.stuck_ratio),
        events=tuple(driver.events), local=local_metrics(log, sc.period), goal_x_m=goal,
        tail_cleared_obstacle=cleared, rate_limited_periods=rate_limited, error=error,
        extra=extra, **common,
    )  # fmt: skip


class ConsoleSession:
    """The twin, its loop thread and its output folder.

    Args:
        scenario: the scenario (robot, terrain, start pose; its phases are not run).
        out: output folder (created; must be writable).
        speed: pacing, × real time.
        time_limit: longest run [s of robot time] (the memory log is sized for it).
        realtime: pace the loop (False: as fast as it goes).
        report: write the run's figures (as ``snakeshape run``) when a run ends.
        knowledge: what the robot knows: ``onboard`` (sensed map, estimated pose),
            ``oracle`` (the twin's exact terrain and pose: an upper bound) or ``blind``
            (flat ground assumed, estimated pose); default: the scenario's
            ``[autonomy] knowledge``, else ``onboard`` (``blind`` on hardware).
        hardware: drive the Dynamixel servos of this hardware description
            (:class:`~snakeshape.hardware.config.HardwareSpec`) instead of the twin;
            each run opens the bus (armed, torque on) and closes it (torque off) at
            its end. The oracle is refused: hardware has no ground truth.
        port: the serial port (overrides the hardware description's).
    """

    def __init__(
        self,
        scenario: Scenario,
        out: Path,
        speed: float = 1.0,
        time_limit: float = 1800.0,
        realtime: bool = True,
        report: bool = True,
        knowledge: str | None = None,
        hardware: Any = None,
        port: str | None = None,
    ):
        from snakeshape.console.driver import check_speed

        if hardware is not None and knowledge is None:
            knowledge = "blind"  # a real robot without a range sensor in its description
        self.knowledge = knowledge_mode(scenario, knowledge)
        if hardware is not None and self.knowledge == "oracle":
            raise SnakeshapeError("--knowledge oracle needs the twin (ground truth), not hardware")
        if hardware is not None and scenario.robot != hardware.robot:
            raise SnakeshapeError(
                f"the scenario's robot ({scenario.robot.name}) is not the hardware file's "
                f"({hardware.robot.name})"
            )
        self.hardware, self.port = hardware, port
        self.robot: RobotInterface | None = None  # the robot of the run in progress
        self.autonomy = autonomy_settings(scenario, self.knowledge)
        self.goal_x = mission(scenario)
        self.scenario = scenario
        self.out = Path(out)
        self.speed = check_speed(speed)
        limit = require_positive("--time-limit", time_limit)
        self.max_steps = max(1, int(round(limit / scenario.period)))
        self.realtime = realtime
        self.report = report
        self.commands: queue.Queue[ConsoleCommand] = queue.Queue()
        self.feed = SceneFeed()
        self.driver: ConsoleDriver | None = None
        self.runs = 0  # runs finished
        self.last_metrics: RunMetrics | None = None
        self.failure: str | None = None  # an error that ended the loop thread
        self.done = threading.Event()
        self._thread: threading.Thread | None = None
        self._stopping = False

    # --------------------------------------------------------------- control
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name="snakeshape-loop", daemon=True)
        self._thread.start()

    def send(self, cmd: ConsoleCommand) -> None:
        """Queue a command for the next period (never blocks)."""
        self.commands.put(cmd)

    @property
    def status(self) -> ConsoleStatus | None:
        d = self.driver
        return d.status if d is not None else None

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout: float = 30.0) -> RunMetrics | None:
        """End the run (metrics written) and the loop thread."""
        self._stopping = True
        self.send(Quit())
        if self._thread is not None:
            self._thread.join(timeout)
        return self.last_metrics

    def e_stop(self, source: str) -> None:
        """The e-stop from the page: the driver stops the head and holds the joints;
        a real robot also stops its wheels and holds its joints at the next bus call
        (:meth:`~snakeshape.hardware.robot.DynamixelRobot.request_e_stop`), which ends
        the run with torque on. Safe from any thread."""
        from snakeshape.console.driver import EStop

        self.send(EStop(source))
        request = getattr(self.robot, "request_e_stop", None)
        if callable(request):
            request(f"console: {source}")

    # ------------------------------------------------------------ the thread
    def _main(self) -> None:
        try:
            while True:
                reason = self._run_once()
                if reason == "quit" or self._stopping:
                    break
                if reason != "reset":  # ended by itself: wait for reset or quit
                    reason = self._wait_reset()
                    if reason == "quit":
                        break
                self._archive()
        except BaseException as exc:  # reported on the page, never re-raised
            self.failure = f"{type(exc).__name__}: {exc}"
        finally:
            self.done.set()

    def _wait_reset(self) -> str:
        while True:
            cmd = self.commands.get()
            if isinstance(cmd, Quit):
                return "quit"
            if isinstance(cmd, Reset):
                return "reset"

    def _archive(self) -> None:
        """Move the finished run's files into ``OUT/run-N/``."""
        dest = self.out / f"run-{self.runs}"
        dest.mkdir(parents=True, exist_ok=True)
        for p in list(self.out.iterdir()):
            if p.is_file():
                shutil.move(str(p), dest / p.name)

    def _open_robot(self) -> Any:
        """The run's robot: a fresh twin, or the servos opened (armed) for the scenario."""
        from snakeshape.experiments.runner import make_twin, warm_up

        if self.hardware is None:
            return make_twin(self.scenario, self.knowledge)
        from snakeshape.hardware.robot import open_for_scenario

        warm_up(self.scenario)  # compiled kernels loaded before the watchdog is armed
        return open_for_scenario(self.hardware, self.scenario, self.port)

    def _run_once(self) -> str:
        wall0 = time.perf_counter()
        robot = self._open_robot()
        try:
            return self._drive(robot, wall0)
        finally:
            self.robot = None
            close = getattr(robot, "close", None)
            if self.hardware is not None and callable(close):
                close()  # torque off (held, if the e-stop is latched)

    def _drive(self, twin: Any, wall0: float) -> str:
        from snakeshape.experiments.runner import hardware_metrics, make_knowledge

        sc = self.scenario
        self.robot = twin  # the twin stays here: the driver never sees it
        ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
        driver = ConsoleDriver(
            sc.robot, sc.period, make_knowledge(sc, twin, self.knowledge), self.goal_x,
            self.commands, self.speed, self.autonomy, realtime=self.realtime,
            axis_y=float(sc.head_position[1]), real_time_robot=self.hardware is not None,
        )  # fmt: skip
        self.driver = driver
        log = RunLog(sc.robot, self.max_steps, self.out / "log.csv")
        error: str | None = None
        cause: Cause | None = None
        try:
            run_loop(twin, ctl, driver, [log, self.feed], self.max_steps)
        except Exception as exc:
            error, cause = describe_error(exc)
            driver.error(error)
            driver.end_reason = "error"
        finally:
            self.speed = driver.speed
            extra = {**hardware_metrics(twin), "wheel_limited_periods": ctl.wheel_limited_count}
            m = console_metrics(sc, driver, log, twin, wall_seconds=time.perf_counter() - wall0,
                                error=error, rate_limited=ctl.rate_limited_count,
                                error_cause=cause, extra=extra)  # fmt: skip
            write_json(self.out / "metrics.json", m.to_json())
            self.last_metrics = m
            self.runs += 1
            if self.report:
                self._figures(m, log)
        if driver.end_reason is None:
            driver.end_reason = "time limit"
        assert driver.status is not None
        driver.status = driver.status._replace(ended=driver.end_reason)
        return driver.end_reason

    def _figures(self, m: RunMetrics, log: RunLog) -> None:
        from snakeshape.experiments.runner import RunResult
        from snakeshape.report.run_report import write_report

        try:
            write_report(RunResult(m, log, tuple(log.label_spans())), self.scenario, self.out)
        except Exception as exc:  # figures are a convenience
            if self.driver is not None:
                self.driver.error(f"figures not written: {type(exc).__name__}: {exc}")
