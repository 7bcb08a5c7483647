"""Autonomous crossing of a random step field with stuck detection and recovery.

Beyond the paper (its Sect. 5): the :class:`~snakeshape.drivers.operator.TerrainOperator`
drives the head under shape shift control; a
:class:`~snakeshape.autonomy.stuck.StuckDetector` watches the robot's signals; when it
reports a stuck state the supervisor picks a recovery by one of three methods and
runs local body shape control, then resumes shape shift on the Eq. 17 curve:

* ``shape-shift``: no recovery (the operator keeps driving);
* ``paper``: the paper's fixed setting placed at the strongest stuck point
  (:func:`~snakeshape.autonomy.planner.paper_plan`), repeated on every stuck event;
* ``auto``: :func:`~snakeshape.autonomy.planner.plan_recovery` on all stuck points at once
  (one arch over two points when one part can cover both, else the strongest point
  first and the next on the next event), checked by the kinematic preview; a plan
  that did not free the robot is not tried again at the same place. If no
  candidate lifts the stuck point by the planner's ``min_clearance`` (a point next
  to a part's end cannot rise much) the flag-free candidate with the best lift is
  taken.

When no plan exists (a stuck point under the head or the tail link, which no
deforming part can contain, or every candidate fails its preview) the operator
keeps driving and the detector looks again after one window.

A run ends when the tail passes the far edge of the field (crossed), at the time
limit, when the robot tips over, or after ``max_recoveries``. A failed run is
classified by cause (the paper's Fig. 12 cases and the others seen here).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.autonomy.planner import PlannerSettings, RecoveryPlan, paper_plan, plan_recovery
from snakeshape.autonomy.stuck import StuckDetector, StuckReport, StuckRule
from snakeshape.config.specs import check_keys, local_settings_from_table
from snakeshape.control.controller import Mode, SnakeController
from snakeshape.drivers.operator import OperatorSettings, TerrainOperator
from snakeshape.drivers.settings import METHODS, AutonomySettings, check_method  # noqa: F401
from snakeshape.errors import SimulationError, SnakeshapeError
from snakeshape.experiments.scenario import GENERATORS, Scenario
from snakeshape.io import write_json
from snakeshape.sim.runner import Progress, RunResult, _record, finish_video, start_run


@dataclass
class _Episode:
    report: StuckReport
    plan: RecoveryPlan | None
    start: float


def _choose(
    method: str,
    sc: Scenario,
    psi: np.ndarray,
    report: StuckReport,
    settings: AutonomySettings,
    tried: set,
    up: np.ndarray,
) -> RecoveryPlan | None:
    robot = sc.robot
    if not report.points:
        return None
    if method == "paper":
        return paper_plan(robot, report.points[0], settings.planner.base)
    pl = settings.planner
    plans = plan_recovery(robot, psi, report.points, pl, exclude=tried, up=up)
    if not plans and len(report.points) > 1:  # no single arch covers both: strongest first
        plans = plan_recovery(robot, psi, report.points[:1], pl, exclude=tried, up=up)
    passing = [p for p in plans if p.passed]
    if passing:
        return passing[0]
    # next to a part's end a stuck point cannot rise much: take the best lift among the
    # candidates whose only fault is a lift below the threshold
    low = [p for p in plans if p.reason.startswith("lift") and p.clearance > 0.015]
    return max(low, key=lambda p: p.clearance) if low else None


def run_field(
    scenario: Scenario,
    settings: AutonomySettings,
    out: Path | None = None,
    video: bool = False,
    progress: bool = False,
) -> RunResult:
    """Cross ``scenario``'s terrain under ``settings``; returns metrics, log and events."""
    sc = scenario
    robot = sc.robot
    twin, recorder, video_error, csvlog, log = start_run(sc, out, video)
    op = TerrainOperator(robot, sc.terrain, settings.operator)
    det = StuckDetector(settings.rule, sc.period)
    ctl = SnakeController.from_joint_angles(robot, sc.initial_joint_angles, sc.period)
    far_edge = max((b.x + b.length / 2 for b in sc.terrain.boxes), default=0.0)
    goal_x = far_edge + settings.clear_margin
    events: list[tuple[float, str]] = []
    episodes: list[_Episode] = []
    spans: list[tuple[str, str, float, float]] = []
    tried: set = set()
    wall0 = time.perf_counter()
    steps = int(round(settings.time_limit / sc.period))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"{sc.name} [{settings.method}]", unit="step", leave=False)
    mode_start, mode_name = 0.0, ("drive", "shape_shift")
    blank_until = 0.0
    outcome: str = "time limit"
    cause: str | None = "time limit"
    error = None
    local_end = 0.0
    try:
        twin.settle(sc.settle)
        travel = Progress(twin)
        head = travel.head
        reading = twin.read()
        mode_start = twin.data.time
        for _ in range(steps):
            t = twin.data.time
            if ctl.mode == Mode.LOCAL and t >= local_end - 1e-9:
                ctl.resume_shape_shift()
                det.reset()
                blank_until = t + settings.blank_after_resume
                spans.append((mode_name[0], mode_name[1], mode_start, t))
                mode_start, mode_name = t, ("drive", "shape_shift")
            v = 0.0
            if ctl.mode == Mode.SHAPE_SHIFT:
                v, ky, kp = op.command(head, twin.head_rotation())
                cmd = ctl.step(reading.joint_angles, v, ky, kp)
            else:
                cmd = ctl.step(reading.joint_angles)
            twin.send(cmd.joint_targets, cmd.wheel_speeds)
            twin.advance()
            reading = twin.read()
            head = _record(log, csvlog, twin, reading, cmd, len(episodes), travel, v)[0]
            if recorder is not None:
                recorder.capture(twin.data, twin.com())
            if bar is not None:
                bar.update(1)
            t = twin.data.time
            if log.rows["tail_x"][-1] > goal_x:
                outcome, cause = "crossed", None
                break
            if ctl.mode != Mode.SHAPE_SHIFT or t < blank_until:
                continue
            rep = det.update(travel.commanded_m, travel.head_m, reading)
            if rep is None:
                continue
            if rep.tipped_over:
                outcome, cause = "failed", "tipped over"
                events.append((t, "tipped over"))
                break
            where = ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in rep.points) or "?"
            events.append((t, f"stuck {where}"))
            prev = episodes[-1] if episodes else None
            plan = None
            if settings.method != "shape-shift":
                if sum(e.plan is not None for e in episodes) >= settings.max_recoveries:
                    outcome, cause = "failed", _cause(rep, prev, "recoveries exhausted")
                    episodes.append(_Episode(rep, None, t))
                    break
                if prev is not None and prev.plan is not None and settings.method == "auto":
                    tried.add(prev.plan.key)  # it did not free the robot here
                up = twin.head_rotation()[2]  # world up in the head frame: the head IMU
                plan = _choose(settings.method, sc, ctl.psi_cmd, rep, settings, tried, up)
                if plan is None:  # nothing passes: keep driving and look again later
                    events.append((t, "no feasible plan"))
            episodes.append(_Episode(rep, plan, t))
            det.reset()
            if plan is None:  # shape shift only: keep pushing
                blank_until = t + settings.rule.window
                continue
            ctl.start_local(plan.part, replace(plan.settings, switch_back_after=None))
            local_end = t + settings.local_duration
            events.append((t, f"recover {plan.part.front_wheel}-{plan.part.rear_wheel}"))
            spans.append((mode_name[0], mode_name[1], mode_start, t))
            mode_start, mode_name = t, (f"recover {len(episodes)}", "local")
        else:
            if episodes:
                cause = _cause(episodes[-1].report, episodes[-2] if len(episodes) > 1 else None,
                               "stuck at the time limit")  # fmt: skip
            outcome = "failed"
    except SimulationError as exc:
        outcome, cause, error = "failed", "simulation error", str(exc)
        raise
    finally:
        spans.append((mode_name[0], mode_name[1], mode_start, float(twin.data.time)))
        if bar is not None:
            bar.close()
        if csvlog is not None:
            csvlog.close()
        arrays = log.arrays()
        metrics = _metrics(sc, settings, arrays, episodes, outcome, cause, goal_x, twin)
        metrics.update(wall_seconds=time.perf_counter() - wall0, sim_seconds=float(twin.data.time),
                       error=error, events=[{"t": te, "what": w} for te, w in events])  # fmt: skip
        video_path, video_error = finish_video(recorder, out, None, video_error)
        metrics["video"] = video_path.name if video_path else None
        metrics["video_error"] = video_error
        if out is not None:
            write_json(out / "metrics.json", metrics)
    return RunResult(metrics, arrays, spans, video_path, events)


def _cause(rep: StuckReport, prev: _Episode | None, default: str) -> str:
    """Classify a failed recovery (paper Fig. 12 and more)."""
    if rep.multiple:
        return "two stuck points"
    if prev is not None and prev.plan is not None and rep.points:
        behind = all(p.front_wheel >= prev.plan.part.rear_wheel for p in rep.points)
        if behind:
            return "new stuck point in the trailing part"
    return default


def _metrics(sc, settings, log, episodes, outcome, cause, goal_x, twin) -> dict[str, Any]:
    m: dict[str, Any] = {
        "scenario": sc.name, "method": settings.method, "outcome": outcome,
        "crossed": outcome == "crossed", "failure_cause": cause, "goal_x_m": goal_x,
        "stuck_events": len(episodes),
        "recoveries": sum(1 for e in episodes if e.plan is not None),
        "episodes": [
            {"t": e.start, "points": [[p.front_wheel, p.rear_wheel] for p in e.report.points],
             "progress_ratio": e.report.progress_ratio,
             "plan": e.plan.describe() if e.plan is not None else None}
            for e in episodes
        ],
    }  # fmt: skip
    if "t" in log and log["t"].size:
        m["time_s"] = float(log["t"][-1])
        m["head_distance_m"] = float(log["distance"][-1])
        m["tail_x_final_m"] = float(log["tail_x"][-1])
        m["max_joint_ratio"] = float(np.max(np.abs(log["psi_cmd"]) / sc.robot.joint_limits))
        m["roll_max_deg"] = float(np.degrees(np.max(np.abs(twin.roll_angles()))))
        local = log["mode"] == Mode.LOCAL.value
        m["d_c_final_m"] = float(log["d_c"][local][-1]) if local.any() else None
        m["v2_max"] = float(np.nanmax(log["V2"][local])) if local.any() else None
    m["recovered"] = m["crossed"]
    return m


def field_scenario(base: Scenario, seed: int) -> Scenario:
    """``base`` with its step field regenerated for ``seed``."""
    kind = next((k for k in GENERATORS if base.terrain.kind.startswith(k)), None)
    if kind is None:
        raise SnakeshapeError(f"scenario {base.name} has no seeded terrain to reseed")
    kw = {**base.terrain_params, "seed": int(seed)}
    terrain = GENERATORS[kind](**kw)
    sc = replace(base, terrain=terrain, name=f"{base.name.split('@')[0]}@{seed}")
    if kind == "belly-random":  # the straight robot rests on its obstacles
        top = max(b.height for b in terrain.boxes) + sc.sim.link_height / 2 + 0.002
        sc = replace(sc, head_position=(sc.head_position[0], sc.head_position[1], top))
    return sc


def autonomy_from_table(
    table: dict[str, Any] | None, method: str | None = None
) -> AutonomySettings:
    """Parse ``[autonomy]`` (with optional ``[autonomy.rule]``, ``.planner``, ``.operator``)."""
    t = dict(table or {})
    check_keys(t, {"method", "time_limit", "max_recoveries", "local_duration",
                   "blank_after_resume", "clear_margin", "rule", "planner", "operator"},
               "[autonomy]")  # fmt: skip
    try:
        rule = StuckRule(**t.pop("rule", {}))
        op = OperatorSettings(**t.pop("operator", {}))
        pl = dict(t.pop("planner", {}))
        base = local_settings_from_table(pl.pop("local", {}), "autonomy.planner.local")
        for k in ("spans", "heights"):
            if k in pl:
                pl[k] = tuple(pl[k])
        planner = PlannerSettings(base=base, **pl)
        if method is not None:
            t["method"] = method
        return AutonomySettings(rule=rule, planner=planner, operator=op, **t)
    except TypeError as exc:
        raise SnakeshapeError(f"[autonomy]: {exc}") from None
