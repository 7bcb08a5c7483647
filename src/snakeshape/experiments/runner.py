"""Run a scenario in the twin: one loop, a scripted or field driver, observers, metrics.

:func:`run_scenario` builds the :class:`~snakeshape.sim.twin.MujocoRobot`, the
driver (:class:`~snakeshape.drivers.scripted.ScriptedDriver` for ``[[phases]]``,
:class:`~snakeshape.drivers.field.FieldSupervisor` for ``[autonomy]``) and the
observers (memory + CSV log, video, progress bar), runs :func:`~snakeshape.loop.run_loop`
and writes ``metrics.json``. A failed or interrupted run still writes its log and
metrics (with the error) and keeps the partial video.

This is where a run is assembled, so this is where the knowledge source of a field
run is chosen (:func:`make_knowledge`): ``onboard``, ``blind`` or ``oracle``. Below
this line no driver can name the simulator; the twin's ground truth reaches only
the observers and the evaluation (:func:`judge_crossing`).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.control.controller import SnakeController
from snakeshape.drivers.field import FieldSupervisor
from snakeshape.drivers.scripted import ScriptedDriver, ScriptedPhase
from snakeshape.drivers.settings import AutonomySettings, check_knowledge, check_method
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.metrics import field_metrics, scripted_metrics
from snakeshape.experiments.scenario import Scenario
from snakeshape.interface import GroundTruth, RobotInterface
from snakeshape.io import write_json
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.knowledge.belief import KnowledgeSource
from snakeshape.knowledge.loads import WithLoads
from snakeshape.knowledge.onboard import OnboardKnowledge
from snakeshape.loop import HeadCommand, Observer, PhaseSpan, run_loop
from snakeshape.observers.log import RunLog
from snakeshape.observers.perception import PerceptionEvaluation
from snakeshape.observers.stuck_labels import StuckEvaluation
from snakeshape.results import Cause, Outcome, RunMetrics, describe_error, environment
from snakeshape.sim.oracle import OracleKnowledge
from snakeshape.sim.terrain import Terrain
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


def warm_up(sc: Scenario) -> None:
    """Run the controller (shape shift, local control, the planner's preview) off-line once,
    so compiled kernels are loaded before a real robot's watchdog is armed: a first call
    that compiles would stall the loop for longer than the servos' bus watchdog."""
    from snakeshape.control.local_control import LocalSettings

    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    q = ctl.psi_cmd.copy()
    for _ in range(3):
        q = ctl.step(q, 0.01).joint_targets
    n = sc.robot.n_wheels
    part = DeformingPart(sc.robot, max(1, n // 2 - 1), min(n, n // 2 + 3))
    ctl.start_local(part, LocalSettings())
    for _ in range(3):
        q = ctl.step(q, 0.0).joint_targets


def mcap_available() -> bool:
    """Whether the ``logs`` extra (mcap, mcap-ros2-support) is installed (``log.mcap``)."""
    import importlib.util

    return importlib.util.find_spec("mcap_ros2") is not None


def sensor_seed(sc: Scenario) -> int:
    """The seed of the twin's sensor noise: ``[sensors] seed``, else the terrain's, else 0."""
    if sc.sensors.seed is not None:
        return int(sc.sensors.seed)
    seed = sc.terrain_params.get("seed") if sc.terrain_params else None
    return int(seed) if seed is not None else 0


def make_twin(sc: Scenario, knowledge: str = "onboard") -> MujocoRobot:
    """The scenario's twin, settled on the terrain (``blind``: without the range sensor)."""
    spec = sc.sensors.resolved()
    if knowledge == "blind":
        spec = spec.without_range()
    twin = MujocoRobot(sc.robot, sc.sim, sc.terrain, sc.head_position, sc.head_yaw,
                       sc.initial_joint_angles, sc.period, head_roll=sc.head_roll,
                       sensors=spec, seed=sensor_seed(sc))  # fmt: skip
    twin.settle(sc.settle)
    return twin


def start_rotation(sc: Scenario) -> np.ndarray:
    """The head's start rotation as the robot is told it: yaw about z, then roll about x."""
    cy, sy = math.cos(sc.head_yaw), math.sin(sc.head_yaw)
    cr, sr = math.cos(sc.head_roll), math.sin(sc.head_roll)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Rx


def make_knowledge(sc: Scenario, twin: Any, mode: str) -> KnowledgeSource:
    """The knowledge source of a field run: what its driver may know (module doc).

    Every belief carries the contact loads estimated from the servos' torques
    (:class:`~snakeshape.knowledge.loads.WithLoads`), with the joint torque constant of
    the robot (hardware) or of the twin's servo spec: the stuck detector's
    high-centring test reads them on every robot; belly sensors, where the robot has
    them, locate the stuck points.
    """
    source: KnowledgeSource
    if mode == "oracle":
        source = OracleKnowledge(twin, sc.terrain)
    else:
        spec = sc.sensors.resolved().range
        source = OnboardKnowledge(
            sc.robot, sc.period, np.array(sc.head_position, dtype=float), start_rotation(sc),
            sc.estimator, None if mode == "blind" else sc.mapping,
            (spec.noise_a, spec.noise_b), spec.beam_width,
        )  # fmt: skip
    kt = getattr(twin, "joint_torque_constant", None)
    if not isinstance(kt, int | float):
        kt = sc.sensors.resolved().servo.joint_torque_constant
    return WithLoads(source, sc.robot, float(kt), sc.loads)


def field_goal_x(terrain: Terrain, margin: float) -> float:
    """The far edge of the terrain's boxes plus ``margin`` (a field's mission)."""
    return max((b.x + b.length / 2 for b in terrain.boxes), default=0.0) + margin


def mission_goal_x(sc: Scenario, settings: AutonomySettings) -> float:
    """The mission given to the robot: the x its tail must pass (``goal_x`` or the far edge)."""
    if settings.goal_x is not None:
        return float(settings.goal_x)
    return field_goal_x(sc.terrain, settings.clear_margin)


def judge_crossing(twin: Any, goal_x: float) -> bool:
    """Evaluation from ground truth: has the tail really passed ``goal_x``? (A robot
    without ground truth, e.g. hardware, is judged by its own estimate: True.)"""
    if not isinstance(twin, GroundTruth):
        return True
    return bool(twin.joint_points()[-1, 0] > goal_x)


def hardware_metrics(robot: Any) -> dict[str, Any]:
    """``{"hardware": robot.timing()}`` (loop period jitter, overruns) for a robot that has it."""
    timing = getattr(robot, "timing", None)
    return {"hardware": timing()} if callable(timing) else {}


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
    knowledge: str | None = None,
    robot: RobotInterface | None = None,
) -> RunResult:
    """Run ``scenario`` in the twin; write ``log.csv``, ``metrics.json`` (and video) to ``out``.

    Scripted scenarios run their phases (``recovery=False`` replaces local phases by
    more shape shift); field scenarios run the supervisor with ``method`` (default:
    the scenario's; ``recovery=False`` means ``shape-shift``) and ``knowledge``
    (default: the scenario's ``[autonomy] knowledge``). ``robot``: drive this robot
    (e.g. :class:`~snakeshape.hardware.robot.DynamixelRobot`) instead of the twin: no
    video, no ground truth, the oracle refused.
    """
    sc = scenario
    field = sc.autonomy is not None
    if field:
        settings = autonomy_for(sc, "shape-shift" if not recovery else method)
        if knowledge is not None:
            settings = replace(settings, knowledge=check_knowledge(knowledge))
        mode = settings.knowledge
    elif method is not None or knowledge is not None:
        what = "--method" if method is not None else "--knowledge"
        raise SnakeshapeError(f"{what} applies to field scenarios, not {sc.name}")
    else:
        sc = sc if recovery else sc.without_recovery()
        mode = "onboard"
    if robot is not None and field and mode == "oracle":
        raise SnakeshapeError("--knowledge oracle needs the twin (ground truth), not hardware")
    wall0 = time.perf_counter()
    twin: Any = make_twin(sc, mode) if robot is None else robot
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    driver: FieldSupervisor | ScriptedDriver
    if field:
        goal = mission_goal_x(sc, settings)
        driver = FieldSupervisor(sc.robot, make_knowledge(sc, twin, mode), settings, sc.period,
                                 goal, axis_y=float(sc.head_position[1]))  # fmt: skip
        max_steps = driver.max_steps + 1
    else:
        driver = ScriptedDriver(scripted_phases(sc))
        max_steps = driver.total_steps + 1
    log = RunLog(sc.robot, max_steps, out / "log.csv" if out is not None else None)
    log.start_pose = (np.array(sc.head_position, dtype=float), start_rotation(sc))
    observers: list[Observer] = [log]
    if out is not None and mcap_available():
        from snakeshape.observers.mcap_log import McapLog

        observers.append(McapLog(out / "log.mcap", sc.robot))
    evaluations: dict[str, Any] = {}  # ground truth against what the robot knew and did
    if field:
        evaluations["perception"] = PerceptionEvaluation(sc.terrain, sc.robot.wheel_offset)
        evaluations["stuck_detection"] = StuckEvaluation(sc.period)
        observers.extend(evaluations.values())
    vid = None
    if video and out is not None and robot is None:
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
                                     time.perf_counter() - wall0, error, cause,
                                     evaluations)  # fmt: skip
        except Exception as exc2:
            if error is None:
                raise
            # the run is already failing: report this, keep the original error
            print(f"snakeshape: could not write the metrics after the error: {exc2}",
                  file=sys.stderr)  # fmt: skip
    return RunResult(metrics, log, spans, vid.path if vid is not None else None)


def _finish(sc, driver, log, twin, ctl, recovery, vid, out, wall, error, cause, evaluations=None):
    """Metrics of the run (also after an error) and ``metrics.json``."""
    video_name = vid.path.name if vid is not None and vid.path else None
    video_error = vid.error if vid is not None else None
    if isinstance(driver, FieldSupervisor):
        if error is not None:
            driver.outcome, driver.cause = Outcome.ERROR, cause
        elif driver.outcome == Outcome.CROSSED and not judge_crossing(twin, driver.goal_x):
            # the robot believed it had crossed; ground truth says it had not
            driver.outcome, driver.cause = Outcome.FAILED, Cause.BELIEVED_CROSSED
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
    extra = {**metrics.extra, "log_phase_labels": list(log.labels), **hardware_metrics(twin),
             "wheel_limited_periods": ctl.wheel_limited_count,
             "environment": environment()}  # fmt: skip
    for key, ev in (evaluations or {}).items():
        summary = ev.summary()
        if summary:  # empty without ground truth (hardware)
            extra[key] = summary
    metrics = replace(metrics, extra=extra)
    if out is not None:
        write_json(out / "metrics.json", metrics.to_json())
    return metrics, spans
