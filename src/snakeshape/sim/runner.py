"""The closed loop: controller ↔ robot interface, with logging, metrics and a report.

:func:`run_scenario` drives a :class:`~snakeshape.sim.twin.MujocoRobot` through a
scenario's phases. The controller only sees the :class:`RobotInterface` (measured
joint angles in, commands out). The time-series log is written as it goes
(``log.csv``, flushed every second of simulated time), so a failed or
interrupted run keeps what it logged, and ``metrics.json`` records the error.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.errors import SimulationError
from snakeshape.experiments.scenario import Scenario
from snakeshape.io import write_json
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.sim.twin import MujocoRobot


@dataclass
class RunLog:
    """Per-period time series (lists; converted with :meth:`arrays`)."""

    rows: dict[str, list] = field(default_factory=dict)

    def add(self, **values: Any) -> None:
        for k, v in values.items():
            self.rows.setdefault(k, []).append(v)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.rows.items()}


class _CsvLog:
    def __init__(self, path: Path, robot):
        nj, n = robot.n_joints, robot.n_wheels
        self.cols = (
            ["t", "phase", "mode", "com_x", "com_y", "com_z", "head_distance_m",
             "com_distance_m", "commanded_m", "tail_x",
             "obstacle_force_N", "belly_force_N", "d_c_m", "V2"]
            + [f"e{i}" for i in range(1, 7)]
            + [f"psi{j}" for j in range(1, nj + 1)]
            + [f"psi_cmd{j}" for j in range(1, nj + 1)]
            + [f"wheel_cmd{j}{s}" for j in range(1, n + 1) for s in "lr"]
            + [f"wheel_speed{j}{s}" for j in range(1, n + 1) for s in "lr"]
            + [f"wheel_torque{j}{s}" for j in range(1, n + 1) for s in "lr"]
            + [f"belly{k}" for k in range(1, 2 * n + 1)]
        )  # fmt: skip
        self.f = path.open("w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(self.cols)
        self.count = 0

    def write(self, row: list) -> None:
        self.w.writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
        self.count += 1
        if self.count % 20 == 0:
            self.f.flush()

    def close(self) -> None:
        self.f.flush()
        self.f.close()


def start_run(sc: Scenario, out: Path | None, video: bool):
    """The twin, the video recorder (or why there is none), the CSV log and the log."""
    twin = MujocoRobot(sc.robot, sc.sim, sc.terrain, sc.head_position, sc.head_yaw,
                       sc.initial_joint_angles, sc.period)  # fmt: skip
    recorder = None
    video_error = None
    if video and out is not None:
        from snakeshape.sim.video import VideoRecorder

        try:
            recorder = VideoRecorder(twin.model)
        except SimulationError as exc:
            video_error = str(exc)
    csvlog = _CsvLog(out / "log.csv", sc.robot) if out is not None else None
    return twin, recorder, video_error, csvlog, RunLog()


def finish_video(recorder, out: Path | None, snapshot: int | None, video_error: str | None):
    """Write ``run.mp4`` and ``snapshot.png``; returns (video path or None, error or None)."""
    if recorder is None or out is None:
        return None, video_error
    try:
        path = recorder.write(out / "run.mp4")
        recorder.write_frame(out / "snapshot.png", snapshot)
        return path, video_error
    except SimulationError as exc:
        return None, str(exc)
    finally:
        recorder.close()


@dataclass
class RunResult:
    metrics: dict[str, Any]
    log: dict[str, np.ndarray]
    phase_spans: list[tuple[str, str, float, float]]
    video: Path | None = None
    events: list[tuple[float, str]] = field(default_factory=list)


def run_scenario(
    scenario: Scenario,
    out: Path | None = None,
    video: bool = True,
    progress: bool = False,
    recovery: bool = True,
) -> RunResult:
    """Run ``scenario`` in the twin; write ``log.csv``, ``metrics.json`` (and video) to ``out``."""
    sc = scenario if recovery else scenario.without_recovery()
    robot = sc.robot
    twin, recorder, video_error, csvlog, log = start_run(sc, out, video)
    wall0 = time.perf_counter()
    spans: list[tuple[str, str, float, float]] = []
    total_steps = sum(int(round(p.duration / sc.period)) for p in sc.phases)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, desc=sc.name, unit="step", leave=False)
    error: str | None = None
    snapshot: int | None = None
    ctl = SnakeController.from_joint_angles(robot, sc.initial_joint_angles, sc.period)
    try:
        twin.settle(sc.settle)
        travel = Progress(twin)
        reading = twin.read()
        for pi, ph in enumerate(sc.phases):
            t_start = twin.data.time
            if ph.mode == "local":
                assert ph.local is not None
                ctl.start_local(DeformingPart(robot, ph.front_wheel, ph.rear_wheel), ph.local)
            for _ in range(int(round(ph.duration / sc.period))):
                cmd = ctl.step(reading.joint_angles, ph.v_c, ph.kappa_y, ph.kappa_p)
                twin.send(cmd.joint_targets, cmd.wheel_speeds)
                twin.advance()
                reading = twin.read()
                _record(log, csvlog, twin, reading, cmd, pi, travel, ph.v_c)
                if recorder is not None:
                    recorder.capture(twin.data, twin.com())
                if bar is not None:
                    bar.update(1)
            if ph.mode == "local":
                ctl.resume_shape_shift()
                if recorder is not None and snapshot is None and recorder.frames:
                    snapshot = len(recorder.frames) - 1
            spans.append((ph.name, ph.mode, t_start, twin.data.time))
    except (SimulationError, KeyboardInterrupt) as exc:
        error = f"{type(exc).__name__}: {exc}"
        if isinstance(exc, KeyboardInterrupt):
            error = "interrupted"
        raise
    finally:
        if bar is not None:
            bar.close()
        if csvlog is not None:
            csvlog.close()
        arrays = log.arrays()
        metrics = compute_metrics(sc, twin, arrays, spans, recovery)
        metrics["wall_seconds"] = time.perf_counter() - wall0
        metrics["sim_seconds"] = float(twin.data.time)
        metrics["real_time_factor"] = metrics["sim_seconds"] / max(metrics["wall_seconds"], 1e-9)
        metrics["error"] = error
        video_path, video_error = finish_video(recorder, out, snapshot, video_error)
        metrics["video"] = str(video_path.name) if video_path else None
        metrics["video_error"] = video_error
        if out is not None:
            write_json(out / "metrics.json", metrics)
    return RunResult(metrics, arrays, spans, video_path)


class Progress:
    """Travel along the body heading (head and centre of mass) and commanded travel.

    Started after settling; :meth:`update` once per period with the new pose.
    """

    def __init__(self, twin: MujocoRobot):
        self.head = twin.joint_points()[0]
        self.com = twin.com()
        self.head_m = 0.0
        self.com_m = 0.0
        self.commanded_m = 0.0

    def update(self, points: np.ndarray, com: np.ndarray, v_c: float, period: float) -> None:
        heading = points[0, :2] - points[-1, :2]
        heading = heading / max(float(np.linalg.norm(heading)), 1e-9)
        self.head_m += float((points[0, :2] - self.head[:2]) @ heading)
        self.com_m += float((com[:2] - self.com[:2]) @ heading)
        self.head, self.com = points[0], com
        self.commanded_m += v_c * period


def _record(log: RunLog, csvlog: _CsvLog | None, twin: MujocoRobot, reading, cmd, phase: int,
            travel: Progress, v_c: float) -> np.ndarray:  # fmt: skip
    """Log one period (after the physics step); returns the body points."""
    com = twin.com()
    pts = twin.joint_points()
    travel.update(pts, com, v_c if cmd.mode == Mode.SHAPE_SHIFT else 0.0, twin.period)
    tail_x = float(pts[-1, 0])
    obstacle = twin.obstacle_force()
    belly = float(np.sum(reading.belly_forces))  # measured after the period
    info = cmd.local
    e = info.error if info is not None else np.full(6, np.nan)
    d_c = info.d_c if info is not None else math.nan
    V2 = info.V2 if info is not None else math.nan
    t = float(twin.data.time)
    dist, com_dist, commanded = travel.head_m, travel.com_m, travel.commanded_m
    log.add(t=t, phase=phase, mode=cmd.mode.value, com=com, tail_x=tail_x, distance=dist,
            com_distance=com_dist, commanded=commanded,
            obstacle_force=obstacle, belly_force=belly, error=e, d_c=d_c, V2=V2,
            psi=reading.joint_angles, points=pts, psi_cmd=cmd.joint_targets,
            wheel_cmd=cmd.wheel_speeds.ravel(), belly_forces=reading.belly_forces)  # fmt: skip
    if csvlog is not None:
        csvlog.write(
            [t, phase, cmd.mode.value, *com.tolist(), dist, com_dist, commanded, tail_x,
             obstacle, belly, d_c, V2, *e.tolist(), *reading.joint_angles.tolist(),
             *cmd.joint_targets.tolist(), *cmd.wheel_speeds.ravel().tolist(),
             *reading.wheel_speeds.ravel().tolist(), *reading.wheel_torques.ravel().tolist(),
             *reading.belly_forces.tolist()]
        )  # fmt: skip
    return pts


def compute_metrics(
    sc: Scenario, twin: MujocoRobot, log: dict[str, np.ndarray], spans, recovery: bool
) -> dict[str, Any]:
    robot = sc.robot
    m: dict[str, Any] = {"scenario": sc.name, "recovery": recovery, "phases": []}
    if "t" not in log or log["t"].size == 0:
        m["recovered"] = False
        return m
    t = log["t"]
    dist = log["distance"]
    cdist = log["com_distance"]
    phase_idx = log["phase"]
    phases: list[dict[str, Any]] = []
    for i, ph in enumerate(sc.phases):
        sel = np.flatnonzero(phase_idx == i)
        if sel.size == 0:
            continue
        prog = float(dist[sel[-1]] - (dist[sel[0] - 1] if sel[0] > 0 else 0.0))
        cprog = float(cdist[sel[-1]] - (cdist[sel[0] - 1] if sel[0] > 0 else 0.0))
        commanded = ph.v_c * ph.duration if ph.mode == "shape_shift" else 0.0
        phases.append({
            "name": ph.name, "mode": ph.mode, "start_s": float(t[sel[0]]),
            "duration_s": ph.duration, "progress_m": prog, "com_progress_m": cprog,
            "commanded_m": commanded,
            "progress_ratio": prog / commanded if commanded else None,
            "stuck": bool(commanded and prog < sc.success.stuck_ratio * commanded),
        })  # fmt: skip
    m["phases"] = phases
    lim = robot.joint_limits
    m["max_joint_ratio"] = float(np.max(np.abs(log["psi_cmd"]) / lim))
    m["max_joint_ratio_measured"] = float(np.max(np.abs(log["psi"]) / lim))
    is_local = log["mode"] == Mode.LOCAL.value
    local_idx = np.flatnonzero(is_local)
    period = sc.period
    if local_idx.size:
        e = log["error"][local_idx]
        ep = np.linalg.norm(e[:, :3], axis=1)
        late = local_idx[int(round(1.0 / period)) :]
        m["max_position_error_m"] = float(np.max(ep))
        m["max_position_error_after_1s_m"] = (
            float(np.max(np.linalg.norm(log["error"][late][:, :3], axis=1))) if late.size else None
        )
        m["max_orientation_error_rad"] = float(np.max(np.linalg.norm(e[:, 3:], axis=1)))
        m["d_c_initial_m"] = float(log["d_c"][local_idx[0]])
        m["d_c_final_m"] = float(log["d_c"][local_idx[-1]])
        m["v2_max"] = float(np.nanmax(log["V2"][local_idx]))
        first = local_idx[0]
        before = slice(max(0, first - int(round(1.0 / period))), first)
        after = slice(max(first, local_idx[-1] - int(round(1.0 / period))), local_idx[-1] + 1)
    else:
        for k in ("max_position_error_m", "max_orientation_error_rad", "d_c_initial_m",
                  "d_c_final_m", "v2_max", "max_position_error_after_1s_m"):  # fmt: skip
            m[k] = None
        # no recovery: compare the end of the first phase with the end of the run
        s0 = np.flatnonzero(phase_idx == 0)
        k1 = int(round(1.0 / period))
        before = slice(max(0, s0[-1] - k1), s0[-1] + 1) if s0.size else slice(0, 1)
        after = slice(max(0, t.size - k1), t.size)
    m["belly_contact_force_before_N"] = float(np.mean(log["belly_force"][before]))
    m["belly_contact_force_after_N"] = float(np.mean(log["belly_force"][after]))
    m["obstacle_force_before_N"] = float(np.mean(log["obstacle_force"][before]))
    m["obstacle_force_after_N"] = float(np.mean(log["obstacle_force"][after]))
    m["robot_weight_N"] = twin.weight
    last = phases[-1] if phases else None
    tail_x = float(log["tail_x"][-1])
    m["tail_x_final_m"] = tail_x
    cleared = sc.success.clear_x is None or tail_x > sc.success.clear_x
    m["tail_cleared_obstacle"] = bool(cleared)
    m["recovered"] = bool(
        last is not None
        and last["commanded_m"] > 0
        and last["progress_m"] >= sc.success.resume_ratio * last["commanded_m"]
        and cleared
    )
    m["roll_max_deg"] = float(np.degrees(np.max(np.abs(twin.roll_angles()))))
    return m
