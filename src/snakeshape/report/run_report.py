"""Figures of a physical run (the paper's Fig. 9 panels from the twin, progress, joints)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from snakeshape.control.controller import Mode
from snakeshape.experiments.scenario import Scenario
from snakeshape.report.figures import (
    body_before_after_figure,
    error_figure,
    joint_limits_figure,
    progress_figure,
    v2_dc_figure,
)
from snakeshape.sim.runner import RunResult


def write_report(result: RunResult, scenario: Scenario, out: Path) -> list[Path]:
    """Write the run's figures to ``out``; returns the files written."""
    log = result.log
    if "t" not in log or log["t"].size == 0:
        return []
    t = log["t"]
    files: list[Path] = []
    p = out / "progress.png"
    progress_figure(
        p, t, log["distance"], log["commanded"], result.phase_spans, log["com_distance"],
        force=log["belly_force"], events=result.events,
    )  # fmt: skip
    files.append(p)
    local = np.flatnonzero(log["mode"] == Mode.LOCAL.value)
    if local.size:
        # the first local episode only (Fig. 9 shows one recovery)
        brk = np.flatnonzero(np.diff(local) > 1)
        ep = local[: brk[0] + 1] if brk.size else local
        tl = t[ep] - t[ep[0]]
        p = out / "fig9b_error.png"
        error_figure(p, tl, log["error"][ep], "control-point error $e_w$ (physics twin)")
        files.append(p)
        p = out / "fig9c_v2_dc.png"
        v2_dc_figure(p, tl, log["V2"][ep], log["d_c"][ep])
        files.append(p)
        first_joints = _part_joints(scenario)
        p = out / "joint_angles.png"
        joint_limits_figure(p, scenario.robot, t, log["psi"], first_joints)
        files.append(p)
    else:
        p = out / "joint_angles.png"
        joint_limits_figure(p, scenario.robot, t, log["psi"], range(2, scenario.robot.n_joints, 2))
        files.append(p)
    if len(log["points"]):
        p = out / "body_3d.png"
        body_before_after_figure(p, log["points"][0], log["points"][-1])
        files.append(p)
    return files


def _part_joints(sc: Scenario) -> range:
    for ph in sc.phases:
        if ph.mode == "local":
            return range(2 * ph.front_wheel, 2 * ph.rear_wheel + 1)
    return range(2, sc.robot.n_joints, 2)
