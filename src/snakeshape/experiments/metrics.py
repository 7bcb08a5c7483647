"""Metrics of a finished run from its in-memory log and its driver: :class:`RunMetrics`.

Progress is the head's travel along the path it actually drove (each period's
displacement projected on the head's own heading, see
:mod:`snakeshape.autonomy.travel`), so a turn, a climb and a straight drive are
judged alike. Success criteria by scenario kind (documented in the README):

* **scripted**: the last shape-shift phase covers at least ``success.resume_ratio``
  of its commanded distance and, where ``success.clear_x`` is set, the tail passes
  that x; a phase covering less than ``success.stuck_ratio`` is marked stuck;
* **field**: the tail passes the far edge of the field (plus ``clear_margin``)
  within the time limit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from snakeshape.drivers.field import FieldSupervisor
from snakeshape.drivers.scripted import ScriptedDriver
from snakeshape.experiments.scenario import Scenario
from snakeshape.interface import GroundTruth
from snakeshape.observers.log import RunLog
from snakeshape.results import (
    Cause,
    EpisodeRecord,
    LocalMetrics,
    Outcome,
    PhaseMetrics,
    RunMetrics,
    StuckPointRecord,
)


def _delta(x: np.ndarray, a: int, b: int) -> float:
    """x[b-1] - x[a-1] (x[-1] taken as 0): the change over rows a..b-1."""
    return float(x[b - 1] - (x[a - 1] if a > 0 else 0.0))


def phase_metrics(sc: Scenario, log: RunLog, spans, stuck_ratio: float) -> tuple[PhaseMetrics, ...]:
    """One :class:`PhaseMetrics` per span of the log."""
    dist = log.column("head_distance_m")
    cmd = log.column("commanded_m")
    com = log.block("com_x", 3)
    period = sc.period
    out = []
    for sp in spans:
        a, b = sp.start_step, min(sp.end_step, log.n)
        if b <= a:
            continue
        prog = _delta(dist, a, b)
        commanded = _delta(cmd, a, b)
        c0 = com[a - 1] if a > 0 else log.start_com
        cprog = float(np.linalg.norm(com[b - 1, :2] - c0[:2]))
        cprog_v: float | None = cprog if math.isfinite(cprog) else None
        out.append(PhaseMetrics(
            sp.name, sp.mode, sp.start_step * period, b * period, prog, cprog_v, commanded,
            bool(commanded > 0 and prog < stuck_ratio * commanded),
        ))  # fmt: skip
    return tuple(out)


def local_metrics(log: RunLog, period: float) -> LocalMetrics | None:
    """The Fig. 9 quantities of local control (None without any local period).

    Errors are maxima over every local episode, the "after 1 s" one skipping the
    first second of each; d_c is that of the first episode (the one Fig. 9 shows)
    at its first and last period.
    """
    idx = np.flatnonzero(log.modes == 1.0)
    if not idx.size:
        return None
    episodes = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    e = log.block("e1", 6)
    ep = np.linalg.norm(e[:, :3], axis=1)
    skip = int(round(1.0 / period))
    late = np.concatenate([ep[ix[skip:]] for ix in episodes])
    d_c = log.column("d_c_m")
    first = episodes[0]
    return LocalMetrics(
        float(np.max(ep[idx])), float(np.max(late)) if late.size else None,
        float(np.max(np.linalg.norm(e[idx, 3:], axis=1))), float(d_c[first[0]]),
        float(d_c[first[-1]]), float(np.nanmax(log.column("V2")[idx])),
    )  # fmt: skip


def common_metrics(sc: Scenario, log: RunLog, twin: Any) -> dict[str, Any]:
    """Fields every run reports (joint ratios, travel, tail, roll, weight)."""
    lim = sc.robot.joint_limits
    nj = sc.robot.n_joints
    m: dict[str, Any] = {}
    if log.n:
        m["time_s"] = float(log.column("t")[-1])
        m["max_joint_ratio"] = float(np.max(np.abs(log.block("psi_cmd1", nj)) / lim))
        m["max_joint_ratio_measured"] = float(np.max(np.abs(log.block("psi1", nj)) / lim))
        m["head_distance_m"] = float(log.column("head_distance_m")[-1])
        m["commanded_m"] = float(log.column("commanded_m")[-1])
        tail = float(log.column("tail_x")[-1])
        m["tail_x_source"] = "ground truth"
        if not math.isfinite(tail):  # no ground truth (hardware): the robot's own estimate
            tail = float(log.column("est_tail_x")[-1])
            m["tail_x_source"] = "estimate"
        m["tail_x_final_m"] = tail if math.isfinite(tail) else None
        roll = log.column("roll_max_deg")
        m["roll_max_deg"] = float(np.nanmax(roll)) if np.isfinite(roll).any() else None
    if isinstance(twin, GroundTruth):
        m["robot_weight_N"] = float(twin.weight)
    return m


def _mean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else None


def true_body_roll(twin: Any) -> float | None:
    """The body-wide roll now from ground truth [rad] (circular mean of the link rolls),
    None without ground truth."""
    rolls = getattr(twin, "roll_angles", None)
    if not isinstance(twin, GroundTruth) or not callable(rolls):
        return None
    r = np.asarray(rolls(), dtype=float)
    return float(math.atan2(float(np.sin(r).sum()), float(np.cos(r).sum())))


def judge_outcome(
    *,
    field: bool,
    goal_x: float | None,
    tail_x: float | None,
    ended_tipped: bool,
    believed_crossed: bool,
    error: str | None = None,
    error_cause: Cause | None = None,
) -> tuple[Outcome, Cause | None]:
    """The outcome of a run from what is true at its end (the field supervisor's rule).

    An error ends as ``error``; a robot that ended on its side or back (tipped and not
    righted) failed, cause tipped over, wherever its tail is; a tail past ``goal_x``
    crossed (a field; ``succeeded`` otherwise); else failed: the pose estimate believed
    the tail had crossed when the robot said so, else the tail did not pass.
    """
    if error is not None:
        return Outcome.ERROR, error_cause or Cause.RUN_ERROR
    if ended_tipped:
        return Outcome.FAILED, Cause.TIPPED_OVER
    if goal_x is not None and tail_x is not None and tail_x > goal_x:
        return (Outcome.CROSSED if field else Outcome.SUCCEEDED), None
    return Outcome.FAILED, Cause.BELIEVED_CROSSED if believed_crossed else Cause.NOT_CLEARED


def scripted_metrics(
    sc: Scenario, driver: ScriptedDriver, log: RunLog, twin: Any, recovery: bool, *,
    wall_seconds: float, error: str | None, rate_limited: int, video: str | None,
    video_error: str | None, error_cause: Cause | None = None,
) -> RunMetrics:  # fmt: skip
    """Metrics of a scripted run (phases, recovery forces, Fig. 9 quantities)."""
    s = sc.success
    phases = phase_metrics(sc, log, driver.spans, s.stuck_ratio)
    period = sc.period
    k1 = int(round(1.0 / period))
    modes = log.modes
    local_idx = np.flatnonzero(modes == 1.0)
    belly = log.column("belly_force_N")
    obstacle = log.column("obstacle_force_N")
    if local_idx.size:
        first = local_idx[0]
        before = slice(max(0, first - k1), first)
        after = slice(max(first, local_idx[-1] - k1), local_idx[-1] + 1)
    else:  # compare the end of the first phase with the end of the run
        end0 = driver.spans[0].end_step  # a scripted driver has at least one phase
        before = slice(max(0, min(end0, log.n) - k1), min(end0, log.n))
        after = slice(max(0, log.n - k1), log.n)
    common = common_metrics(sc, log, twin)
    tail = common.get("tail_x_final_m")
    cleared = None if s.clear_x is None else bool(tail is not None and tail > s.clear_x)
    last = phases[-1] if phases else None
    moved = bool(
        last is not None and last.commanded_m > 0
        and last.progress_m >= s.resume_ratio * last.commanded_m
    )  # fmt: skip
    complete = log.n >= driver.total_steps
    success = bool(error is None and complete and moved and cleared is not False)
    if error is not None:
        outcome, cause = Outcome.ERROR, error_cause or Cause.RUN_ERROR
    elif success:
        outcome, cause = Outcome.SUCCEEDED, None
    else:
        outcome = Outcome.FAILED
        cause = Cause.NO_PROGRESS if not moved else Cause.NOT_CLEARED
    return RunMetrics(
        scenario=sc.name, kind="scripted", outcome=outcome, success=success,
        failure_cause=cause, method=None if recovery else "no-recovery", seed=None,
        sim_seconds=float(getattr(twin, "time", log.n * period)),
        wall_seconds=wall_seconds, phases=phases, local=local_metrics(log, period),
        belly_contact_force_before_N=_mean(belly[before]),
        belly_contact_force_after_N=_mean(belly[after]),
        obstacle_force_before_N=_mean(obstacle[before]),
        obstacle_force_after_N=_mean(obstacle[after]),
        tail_cleared_obstacle=cleared, rate_limited_periods=rate_limited, error=error,
        video=video, video_error=video_error, **common,
    )  # fmt: skip


def field_metrics(
    sc: Scenario, driver: FieldSupervisor, log: RunLog, twin: Any, *,
    wall_seconds: float, error: str | None, rate_limited: int, video: str | None,
    video_error: str | None,
) -> RunMetrics:  # fmt: skip
    """Metrics of a field run (outcome, cause, events, episodes)."""
    outcome = driver.outcome or Outcome.FAILED
    cause = driver.cause if outcome != Outcome.CROSSED else None
    if driver.outcome is None:
        cause = Cause.TIME_LIMIT
    episodes = tuple(
        EpisodeRecord(
            e.t, tuple(StuckPointRecord(p.front_wheel, p.rear_wheel, p.force)
                       for p in e.report.points),
            float(e.report.progress_ratio), e.plan.describe() if e.plan is not None else None,
        )
        for e in driver.episodes
    )  # fmt: skip
    seed = sc.terrain_params.get("seed") if sc.terrain_params else None
    return RunMetrics(
        scenario=sc.name, kind="field", outcome=outcome, success=outcome == Outcome.CROSSED,
        failure_cause=cause, method=driver.settings.method,
        seed=int(seed) if seed is not None else None,
        sim_seconds=float(getattr(twin, "time", log.n * sc.period)),
        wall_seconds=wall_seconds, phases=phase_metrics(sc, log, log.label_spans(), 0.0),
        events=tuple(driver.events), episodes=episodes, local=local_metrics(log, sc.period),
        goal_x_m=driver.goal_x, rate_limited_periods=rate_limited, error=error, video=video,
        video_error=video_error, extra=dict(driver.extra_metrics()),
        **common_metrics(sc, log, twin),
    )  # fmt: skip
