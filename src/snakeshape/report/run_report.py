"""Figures of a physical run (the paper's Fig. 9 panels from the twin, progress, joints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snakeshape.experiments.runner import RunResult
from snakeshape.experiments.scenario import Scenario
from snakeshape.report.figures import (
    body_before_after_figure,
    error_figure,
    joint_limits_figure,
    progress_figure,
    v2_dc_figure,
)


def write_report(result: RunResult, scenario: Scenario, out: Path) -> list[Path]:
    """Write the run's figures to ``out``; returns the files written."""
    log = result.log
    if log.n == 0:
        return []
    t = log.column("t")
    period = scenario.period
    files: list[Path] = []
    p = out / "progress.png"
    spans = [(s.name, s.mode, s.start_step * period, s.end_step * period) for s in result.spans]
    events = [(e.t, e.what) for e in result.metrics.events]
    progress_figure(p, t, log.column("head_distance_m"), log.column("commanded_m"), spans,
                    None, force=log.column("belly_force_N"), events=events)  # fmt: skip
    files.append(p)
    nj = scenario.robot.n_joints
    psi = log.block("psi1", nj)
    local = np.flatnonzero(log.modes == 1.0)
    joints = range(2, nj, 2)
    if local.size:
        brk = np.flatnonzero(np.diff(local) > 1)
        ep = local[: brk[0] + 1] if brk.size else local
        tl = t[ep] - t[ep[0]]
        p = out / "fig9b_error.png"
        error_figure(p, tl, log.block("e1", 6)[ep], "control-point error $e_w$ (physics twin)")
        files.append(p)
        p = out / "fig9c_v2_dc.png"
        v2_dc_figure(p, tl, log.column("V2")[ep], log.column("d_c_m")[ep])
        files.append(p)
        joints = _part_joints(scenario)
    p = out / "joint_angles.png"
    joint_limits_figure(p, scenario.robot, t, psi, joints)
    files.append(p)
    p = out / "body_3d.png"
    body_before_after_figure(p, log.body_points(0), log.body_points(log.n - 1))
    files.append(p)
    return files


def _part_joints(sc: Scenario) -> range:
    for ph in sc.phases:
        if ph.mode == "local":
            return range(2 * ph.front_wheel, 2 * ph.rear_wheel + 1)
    return range(2, sc.robot.n_joints, 2)
