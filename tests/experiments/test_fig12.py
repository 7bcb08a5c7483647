"""The paper's Fig. 12(b), scripted: a trailing part stuck during recovery."""

from __future__ import annotations

import numpy as np
import pytest

from snakeshape.autonomy.preview import TerrainCheck, preview
from snakeshape.control.local_control import LocalSettings
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.kinematics.deforming import DeformingPart


def _recover_motion(name: str) -> tuple[float, float]:
    """How far the tail and the head moved (x) during the recover phase."""
    res = run_scenario(load_scenario(name), video=False)
    log = res.log
    phase = np.asarray(log.column("phase"))
    rec = np.flatnonzero(phase == log.labels.index("recover"))
    tail, head = np.asarray(log.column("tail_x")), np.asarray(log.column("head_x"))
    return float(tail[rec[-1]] - tail[rec[0]]), float(head[rec[-1]] - head[rec[0]])


@pytest.mark.parametrize("name", ["stuck-initial", "trailing-stuck"])
def test_a_step_ahead_of_the_trailing_part_blocks_it_and_drags_the_head_back(name):
    tail, head = _recover_motion(name)
    if name == "stuck-initial":  # the trailing part slides up by about 2l = 0.181 m
        assert tail > 0.15 and abs(head) < 0.05
    else:  # blocked by the step: the arch pulls the leading part back instead
        assert tail < 0.10 and head < -0.05


def test_a_preview_that_knows_the_step_flags_the_paper_setting():
    sc = load_scenario("trailing-stuck")
    robot = sc.robot
    part = DeformingPart(robot, 3, 7)
    start = np.zeros(robot.n_joints)  # the straight robot of the scenario's start
    chk = TerrainCheck(sc.terrain, sc.head_position, np.eye(3))
    s = preview(robot, start, part, LocalSettings(target_point=(0.25, 0.0, 0.25)),
                terrain=chk).summary()  # fmt: skip
    assert "body_into_terrain" in s.flags and s.terrain_intrusion_at == "wheel 8"
    plain = TerrainCheck(load_scenario("stuck-initial").terrain, sc.head_position, np.eye(3))
    ok = preview(robot, start, part, LocalSettings(), terrain=plain).summary()
    assert "body_into_terrain" not in ok.flags
