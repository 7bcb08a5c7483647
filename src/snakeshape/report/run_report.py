"""Figures of a physical run: progress, the paper's Fig. 9 panels, joints, body shapes.

All figures share one time axis (time since the loop started, settling excluded),
with the phases shaded, each switch to local control marked and the events numbered
(:func:`run_timeline`). :func:`write_report` writes them; the run's page is
:func:`snakeshape.report.html.write_run_page`.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from snakeshape.experiments.runner import RunResult
from snakeshape.experiments.scenario import Scenario
from snakeshape.observers.log import MemoryLog
from snakeshape.report.figures import (
    METHOD_COLORS,
    Timeline,
    body_figure,
    check_formats,
    error_figure,
    event_markers,
    joint_limits_figure,
    progress_figure,
    v2_dc_figure,
)
from snakeshape.results import RunMetrics
from snakeshape.sim.terrain import Terrain

#: The run figures, in page order: file stem -> caption.
RUN_FIGURES: dict[str, str] = {
    "progress": "Progress along the driven path, head and tail x against the obstacle, "
    "contact forces",
    "fig9b_error": "Fig. 9(b): control-point error e_w during local body shape control",
    "fig9c_v2_dc": "Fig. 9(c): singularity measure V2 and target distance d_c",
    "joint_angles": "Joint angles against their limits, yaw and pitch joints apart",
    "body_shapes": "Body before, at the highest arch and after, with the terrain",
}


def run_title(m: RunMetrics) -> str:
    """``scenario · seed · method`` (what a reader needs to reproduce the figure)."""
    parts = [m.scenario]
    parts.append(f"seed {m.seed}" if m.seed is not None else "no random seed")
    if m.method:
        parts.append(f"method {m.method}")
    return " · ".join(parts)


def run_timeline(result: RunResult, period: float) -> Timeline:
    """Phase spans as times (step × period) and the numbered events of the run."""
    spans = tuple((s.name, s.mode, s.start_step * period, s.end_step * period)
                  for s in result.spans)  # fmt: skip
    events = [(e.t, e.kind.value, e.detail) for e in result.metrics.events]
    return Timeline(spans, event_markers(events))


def arch_heights(log: MemoryLog, terrain: Terrain, rows: Iterable[int]) -> dict[int, float]:
    """Per row, the largest height of a body point above the terrain under it [m]."""
    out = {}
    for r in rows:
        p = log.body_points(r)
        out[r] = float(max(z - terrain.height_at(x, y) for x, y, z in p))
    return out


def highest_arch_row(log: MemoryLog, terrain: Terrain, samples: int = 300) -> int:
    """The logged row where the body rises highest above the terrain under it."""
    rows = range(0, log.n, max(1, log.n // samples))
    h = arch_heights(log, terrain, rows)
    return max(h, key=lambda r: h[r])


def write_report(
    result: RunResult, scenario: Scenario, out: Path, formats: Iterable[str] = ("png",)
) -> list[Path]:
    """Write the run's figures to ``out`` in ``formats``; returns the files written."""
    formats = check_formats(formats)
    log = result.log
    if log.n == 0:
        return []
    m = result.metrics
    t = log.column("t")
    period = scenario.period
    tl = run_timeline(result, period)
    title = run_title(m)
    color = METHOD_COLORS.get(m.method or "", "#D55E00")
    files: list[Path] = []
    files += progress_figure(
        out / "progress.png", t, log.column("head_distance_m"), log.column("commanded_m"), tl,
        title=f"{title}: progress", head_x=log.column("head_x"), tail_x=log.column("tail_x"),
        terrain=scenario.terrain, goal_x=_goal_x(m, scenario),
        belly_force=log.column("belly_force_N"), obstacle_force=log.column("obstacle_force_N"),
        color=color, formats=formats,
    )  # fmt: skip
    nj = scenario.robot.n_joints
    if np.any(log.modes == 1.0):
        files += error_figure(out / "fig9b_error.png", t, log.block("e1", 6),
                              f"{title}: control-point error $e_w$ (physics twin)",
                              timeline=tl, formats=formats)  # fmt: skip
        files += v2_dc_figure(out / "fig9c_v2_dc.png", t, log.column("V2"),
                              log.column("d_c_m"), f"{title}: $V_2$ and $d_c$",
                              timeline=tl, formats=formats)  # fmt: skip
    files += joint_limits_figure(out / "joint_angles.png", scenario.robot, t,
                                 log.block("psi1", nj), None, title=f"{title}: joint angles",
                                 timeline=tl, formats=formats)  # fmt: skip
    arch = highest_arch_row(log, scenario.terrain)
    last = log.n - 1
    shapes = [(f"before (t = {t[0]:.2f} s)", log.body_points(0))]
    if arch not in (0, last):
        shapes.append((f"highest arch (t = {t[arch]:.2f} s)", log.body_points(arch)))
    shapes.append((f"after (t = {t[last]:.2f} s)", log.body_points(last)))
    files += body_figure(out / "body_shapes.png", shapes, scenario.terrain,
                         title=f"{title}: body shapes", formats=formats)  # fmt: skip
    return files


def _goal_x(m: RunMetrics, sc: Scenario) -> float | None:
    if m.goal_x_m is not None:
        return m.goal_x_m
    return sc.success.clear_x
