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
"""

from __future__ import annotations

import math
import queue
import shutil
import threading
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from snakeshape.console.driver import ConsoleCommand, ConsoleDriver, ConsoleStatus, Quit, Reset
from snakeshape.control.controller import Command, SnakeController
from snakeshape.drivers.field import field_goal_x
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.errors import require_positive
from snakeshape.experiments.scenario import Scenario
from snakeshape.interface import Reading, RobotInterface
from snakeshape.io import write_json
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.loop import Driver, HeadCommand, run_loop
from snakeshape.observers.log import RunLog
from snakeshape.results import Cause, Outcome, RunMetrics, describe_error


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


class SceneFeed:
    """Observer keeping the latest frame (O(1) per period, no waiting, no copies)."""

    def __init__(self) -> None:
        self.frame: Frame | None = None
        self.ready = threading.Event()
        self._ctl: SnakeController | None = None
        self._period = 0.05

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        self._ctl = controller
        self._period = robot.period
        self.frame = Frame(0, 0.0, reading, controller.mode.value, None, math.nan, math.nan, "")
        self.ready.set()

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        info = cmd.local
        part = self._ctl.part if self._ctl is not None else None
        d_c, V2 = (float(info.d_c), float(info.V2)) if info is not None else (math.nan, math.nan)
        self.frame = Frame(k, k * self._period, reading, cmd.mode.value, part, d_c, V2,
                           driver.label)  # fmt: skip
        self.ready.set()

    def close(self, error: str | None) -> None:
        self.ready.set()


def autonomy_settings(sc: Scenario) -> AutonomySettings:
    """The scenario's ``[autonomy]`` settings, or the defaults (method ``auto``)."""
    a = sc.autonomy
    return a if isinstance(a, AutonomySettings) else AutonomySettings()


def goal_x(sc: Scenario) -> float | None:
    """Where the tail must get: a field's far edge, or the scenario's ``success.clear_x``."""
    if sc.autonomy is not None:
        return field_goal_x(sc.terrain, autonomy_settings(sc).clear_margin)
    return sc.success.clear_x


def console_metrics(
    sc: Scenario, driver: ConsoleDriver, log: RunLog, twin: Any, *, wall_seconds: float,
    error: str | None, rate_limited: int, error_cause: Cause | None = None,
) -> RunMetrics:  # fmt: skip
    """``metrics.json`` of a console run (kind ``console``): the same fields as a run's.

    Outcome: ``succeeded`` when the tail got past the scenario's goal (a field's far
    edge or ``success.clear_x``), ``failed`` (tail did not pass) otherwise, ``error``
    after an error.
    """
    from snakeshape.experiments.metrics import common_metrics, local_metrics, phase_metrics

    common = common_metrics(sc, log, twin)
    goal = goal_x(sc)
    tail = common.get("tail_x_final_m")
    cleared = None if goal is None or tail is None else bool(tail > goal)
    if error is not None:
        outcome = Outcome.ERROR
        cause: Cause | None = error_cause or Cause.RUN_ERROR
    elif cleared:
        outcome, cause = (Outcome.CROSSED if sc.autonomy is not None else Outcome.SUCCEEDED), None
    else:
        outcome, cause = Outcome.FAILED, Cause.NOT_CLEARED
    seed = sc.terrain_params.get("seed") if sc.terrain_params else None
    extra = {
        "console": {
            "ended": driver.end_reason or ("error" if error else "time limit"),
            "speed": driver.speed,
            "recoveries_executed": driver.recoveries,
            "actions": [{"t": t, "what": w} for t, w in driver.notes],
            "errors": list(driver.errors),
        }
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
    """

    def __init__(
        self,
        scenario: Scenario,
        out: Path,
        speed: float = 1.0,
        time_limit: float = 1800.0,
        realtime: bool = True,
        report: bool = True,
    ):
        from snakeshape.console.driver import check_speed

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

    def _run_once(self) -> str:
        from snakeshape.experiments.runner import make_twin

        sc = self.scenario
        wall0 = time.perf_counter()
        twin = make_twin(sc)
        ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
        driver = ConsoleDriver(
            sc.robot, sc.period, self.commands, self.speed, sc.terrain, autonomy_settings(sc),
            realtime=self.realtime,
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
            m = console_metrics(sc, driver, log, twin, wall_seconds=time.perf_counter() - wall0,
                                error=error, rate_limited=ctl.rate_limited_count,
                                error_cause=cause)  # fmt: skip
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


def body_points(robot: Any, reading: Reading) -> np.ndarray:
    """World body points (head, joints, tail) from the robot's own signals (FK)."""
    from snakeshape.console.recovery import head_pose, measured_shape
    from snakeshape.kinematics.robot import forward_kinematics

    pos, R = head_pose(reading)
    return forward_kinematics(robot, measured_shape(robot, reading), pos, R).points
