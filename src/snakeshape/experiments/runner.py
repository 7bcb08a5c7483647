"""Run a scenario in the twin: one loop, a scripted or field driver, observers, metrics.

:func:`run_scenario` builds the :class:`~snakeshape.sim.twin.MujocoRobot`, the
driver (:class:`~snakeshape.drivers.scripted.ScriptedDriver` for ``[[phases]]``,
:class:`~snakeshape.drivers.field.FieldSupervisor` for ``[autonomy]``) and the
observers (memory + CSV log, video, progress bar), runs :func:`~snakeshape.loop.run_loop`
and writes ``metrics.json``. A failed or interrupted run still writes its log and
metrics (with the error) and keeps the partial video.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from snakeshape.control.controller import SnakeController
from snakeshape.drivers.field import FieldSupervisor
from snakeshape.drivers.scripted import ScriptedDriver, ScriptedPhase
from snakeshape.drivers.settings import AutonomySettings, check_method
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.metrics import field_metrics, scripted_metrics
from snakeshape.experiments.scenario import Scenario
from snakeshape.io import write_json
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.loop import HeadCommand, Observer, PhaseSpan, run_loop
from snakeshape.observers.log import RunLog
from snakeshape.results import Cause, Outcome, RunMetrics, describe_error
from snakeshape.sim.twin import MujocoRobot


@dataclass(frozen=True)
class RunResult:
    """A finished run: its metrics, the in-memory log, the phase spans, the video."""

    metrics: RunMetrics
    log: RunLog
    spans: tuple[PhaseSpan, ...]
    video: Path | None = None


def scripted_phases(sc: Scenario) -> list[ScriptedPhase]:
    """The scenario's ``[[phases]]`` as driver phases (durations as step counts)."""
    out = []
    for p in sc.phases:
        steps = int(round(p.duration / sc.period))
        head = HeadCommand(p.v_c, p.kappa_y, p.kappa_p)
        part = DeformingPart(sc.robot, p.front_wheel, p.rear_wheel) if p.mode == "local" else None
        out.append(ScriptedPhase(p.name, p.mode, steps, head, part, p.local))
    return out


def make_twin(sc: Scenario) -> MujocoRobot:
    """The scenario's twin, settled on the terrain."""
    twin = MujocoRobot(sc.robot, sc.sim, sc.terrain, sc.head_position, sc.head_yaw,
                       sc.initial_joint_angles, sc.period, head_roll=sc.head_roll)  # fmt: skip
    twin.settle(sc.settle)
    return twin


def autonomy_for(sc: Scenario, method: str | None) -> AutonomySettings:
    """The scenario's ``[autonomy]`` settings, with the method overridden if given."""
    if sc.autonomy is None:
        raise SnakeshapeError(f"scenario {sc.name} has no [autonomy] table")
    a = sc.autonomy
    return replace(a, method=check_method(method)) if method is not None else a


def run_scenario(
    scenario: Scenario,
    out: Path | None = None,
    video: bool = True,
    progress: bool = False,
    recovery: bool = True,
    method: str | None = None,
    extra_observers: tuple[Observer, ...] = (),
) -> RunResult:
    """Run ``scenario`` in the twin; write ``log.csv``, ``metrics.json`` (and video) to ``out``.

    Scripted scenarios run their phases (``recovery=False`` replaces local phases by
    more shape shift); field scenarios run the supervisor with ``method`` (default:
    the scenario's; ``recovery=False`` means ``shape-shift``).
    """
    sc = scenario
    field = sc.autonomy is not None
    if field:
        settings = autonomy_for(sc, "shape-shift" if not recovery else method)
    elif method is not None:
        raise SnakeshapeError(f"--method applies to field scenarios, not {sc.name}")
    else:
        sc = sc if recovery else sc.without_recovery()
    wall0 = time.perf_counter()
    twin = make_twin(sc)
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    driver: FieldSupervisor | ScriptedDriver
    if field:
        driver = FieldSupervisor(sc.robot, sc.terrain, settings, sc.period)
        max_steps = driver.max_steps + 1
    else:
        driver = ScriptedDriver(scripted_phases(sc))
        max_steps = driver.total_steps + 1
    log = RunLog(sc.robot, max_steps, out / "log.csv" if out is not None else None)
    observers: list[Observer] = [log]
    vid = None
    if video and out is not None:
        from snakeshape.observers.video import VideoObserver

        vid = VideoObserver(out)
        observers.append(vid)
    if progress:
        from snakeshape.observers.progress import ProgressBar

        observers.append(ProgressBar(max_steps - 1, sc.name))
    observers.extend(extra_observers)
    error: str | None = None
    cause: Cause | None = None
    try:
        run_loop(twin, ctl, driver, observers, max_steps)
    except BaseException as exc:
        error, cause = describe_error(exc)
        raise
    finally:
        try:
            metrics, spans = _finish(sc, driver, log, twin, ctl, recovery, vid, out,
                                     time.perf_counter() - wall0, error, cause)  # fmt: skip
        except Exception as exc2:
            if error is None:
                raise
            # the run is already failing: report this, keep the original error
            print(f"snakeshape: could not write the metrics after the error: {exc2}",
                  file=sys.stderr)  # fmt: skip
    return RunResult(metrics, log, spans, vid.path if vid is not None else None)


def _finish(sc, driver, log, twin, ctl, recovery, vid, out, wall, error, cause):
    """Metrics of the run (also after an error) and ``metrics.json``."""
    video_name = vid.path.name if vid is not None and vid.path else None
    video_error = vid.error if vid is not None else None
    if isinstance(driver, FieldSupervisor):
        if error is not None:
            driver.outcome, driver.cause = Outcome.ERROR, cause
        metrics = field_metrics(
            sc, driver, log, twin, wall_seconds=wall, error=error,
            rate_limited=ctl.rate_limited_count, video=video_name, video_error=video_error,
        )  # fmt: skip
        spans = tuple(log.label_spans())
    else:
        metrics = scripted_metrics(
            sc, driver, log, twin, recovery, wall_seconds=wall, error=error, error_cause=cause,
            rate_limited=ctl.rate_limited_count, video=video_name, video_error=video_error,
        )  # fmt: skip
        spans = tuple(driver.spans)
    # the log's "phase" column indexes these labels
    metrics = replace(metrics, extra={**metrics.extra, "log_phase_labels": list(log.labels)})
    if out is not None:
        write_json(out / "metrics.json", metrics.to_json())
    return metrics, spans
