"""The whole-body preview (Fig. 12(b)), the singularity flag and multi-part planning."""

from __future__ import annotations

import numpy as np
import pytest

from snakeshape.autonomy.planner import (
    PlannerSettings,
    Verdict,
    choose_plan,
    multi_part_plans,
)
from snakeshape.autonomy.preview import TerrainCheck, preview, terrain_intrusion
from snakeshape.autonomy.stuck import StuckPoint
from snakeshape.control.controller import SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams, forward_kinematics, wheel_ground_points
from snakeshape.sim.terrain import Box, Terrain

ROBOT = RobotParams()
L = ROBOT.link_length
STRAIGHT = np.zeros(ROBOT.n_joints)
HEAD = (0.8145, 0.0, 0.0)


def _on_floor(head=HEAD) -> tuple[float, float, float]:
    """The head position that puts a straight robot's wheels on the floor (z = 0)."""
    w = wheel_ground_points(ROBOT, forward_kinematics(ROBOT, STRAIGHT, head))
    return (head[0], head[1], head[2] - float(w[1, 0, 2]))


def _check(boxes=(), obstacles=()) -> TerrainCheck:
    return TerrainCheck(Terrain(tuple(boxes)), _on_floor(), np.eye(3), tuple(obstacles))


def test_a_step_ahead_of_a_trailing_wheel_is_flagged():
    # Fig. 12(b): the paper's setting (wheels 3-7) slides the trailing part forward by
    # 2l = 181 mm; a 60 mm step 80 mm ahead of wheel 8 lies in its way
    part = DeformingPart(ROBOT, 3, 7)
    x8 = HEAD[0] - 16 * L
    step = Box(x8 + 0.08 + 0.05, 0.0, 0.10, 0.30, 0.06)
    res = preview(ROBOT, STRAIGHT, part, LocalSettings(), terrain=_check([step]))
    s = res.summary()
    assert "body_into_terrain" in s.flags
    assert s.terrain_intrusion_at == "wheel 8" and s.terrain_intrusion_m > 0.05
    # the same field without the step, or with it far behind the tail: no flag
    for boxes in ((), (Box(x8 - 0.6, 0.0, 0.10, 0.30, 0.06),)):
        ok = preview(ROBOT, STRAIGHT, part, LocalSettings(), terrain=_check(boxes)).summary()
        assert "body_into_terrain" not in ok.flags and "body_into_terrain" in ok.checked
        assert ok.terrain_intrusion_m < 0.005


def test_an_obstacle_under_the_arch_is_not_flagged():
    # the deforming part's own links rise off it: they are not checked
    part = DeformingPart(ROBOT, 3, 7)
    box = Box(HEAD[0] - 9 * L, 0.0, 0.06, 0.30, 0.04)
    s = preview(ROBOT, STRAIGHT, part, LocalSettings(), terrain=_check([box])).summary()
    assert "body_into_terrain" not in s.flags


def test_without_a_check_the_flag_is_absent():
    s = preview(ROBOT, STRAIGHT, DeformingPart(ROBOT, 3, 7), LocalSettings()).summary()
    assert "body_into_terrain" not in s.checked and s.terrain_intrusion_m is None


@pytest.mark.parametrize(("joint", "flagged"), [(11, False), (13, True)])
def test_a_rear_part_sliding_its_end_wheel_over_a_known_obstacle_is_flagged(joint, flagged):
    # two parts: part 5-8 slides 2l with part 1-4's contraction and its rear end 2l more;
    # an obstacle under joint 13 lies in wheel 8's path, one under joint 11 does not
    head = _on_floor((0.0, 0.0, 0.0))
    top = head[2] + 0.05 - 0.035 + 0.012  # a box 12 mm above the straight body's underside
    obs = ((-5 * L, 0.0, top, np.pi), (-joint * L, 0.0, top, np.pi))
    chk = TerrainCheck(None, head, np.eye(3), obs)
    p1, p2 = DeformingPart(ROBOT, 1, 4), DeformingPart(ROBOT, 5, 8)
    res = preview(ROBOT, STRAIGHT, p1, LocalSettings(target_point=(2 * L, 0, 0.15)),
                  more=[(p2, ((joint - 10) * L, 0.0, 0.15))], terrain=chk)  # fmt: skip
    assert ("body_into_terrain" in res.summary().flags) is flagged
    assert res.parts == (p1, p2) and len(res.targets) == 2


def test_intrusion_counts_from_the_start_depth():
    # a wheel already below the map's surface at the start (an estimate's bias) that
    # stays there is not an intrusion
    part = DeformingPart(ROBOT, 3, 7)
    low = TerrainCheck(Terrain((Box(0.0, 0.0, 6.0, 1.0, 0.02),)), _on_floor(), np.eye(3))
    res = preview(ROBOT, STRAIGHT, part, LocalSettings())
    depth, _ = terrain_intrusion(ROBOT, (part,), res.psi, low, 0.05)
    assert depth < 0.005


def test_singularity_is_flagged_only_when_the_damping_costs_the_tracking():
    # a 7-joint part's planar arch: sigma_min ~ 1e-4 yet tracked to millimetres
    arch = preview(
        ROBOT, STRAIGHT, DeformingPart(ROBOT, 3, 6), LocalSettings(target_point=(2 * L, 0, 0.15))
    )
    assert float(np.min(arch.sigma_min[20:])) < 0.02
    assert "singularity" not in arch.summary().flags
    # heavy damping over a wide band: the task is no longer tracked
    heavy = LocalSettings(sigma_eps=3.0, damping_max=2.0)
    res = preview(ROBOT, STRAIGHT, DeformingPart(ROBOT, 3, 7), heavy)
    assert float(np.max(np.linalg.norm(res.error[20:, :3], axis=1))) > 0.01
    assert "singularity" in res.summary().flags


# ------------------------------------------------------------------ planning
FAR = (StuckPoint(2, 3, (5, 6), 30.0), StuckPoint(5, 6, (11, 12), 30.0))


def _belly_check(points) -> TerrainCheck:
    head = _on_floor((0.0, 0.0, 0.0))
    pose = forward_kinematics(ROBOT, STRAIGHT, head)
    obs = tuple(
        (float(pose.points[2 * p.front_wheel + 1][0]), 0.0, head[2] + 0.05 - 0.035 + 0.012, np.pi)
        for p in points
    )
    return TerrainCheck(None, head, np.eye(3), obs)


def test_multi_part_plans_for_two_far_stuck_points():
    plans = multi_part_plans(ROBOT, STRAIGHT, FAR, PlannerSettings(), terrain=_belly_check(FAR))
    best = plans[0]
    assert best.passed and best.wheels == "1-4+5-8" and len(best.targets) == 2
    assert best.clearance >= PlannerSettings().min_clearance
    assert best.key == (1, 4, 0.25, 5.0, 8.0)
    # the rear target sits over its stuck joint (joint 11: one link behind joint 10)
    assert best.more[0][1][0] == pytest.approx(L, abs=1e-9)
    # excluding it moves on to the other height
    again = multi_part_plans(ROBOT, STRAIGHT, FAR, PlannerSettings(), exclude=[best.key])
    assert all(p.key != best.key for p in again)
    # one stuck point: no multi-part plans
    assert multi_part_plans(ROBOT, STRAIGHT, FAR[:1]) == []


def test_choose_plan_adds_parts_when_no_single_arch_passes():
    only3 = PlannerSettings(spans=(3,))  # no 7-joint part covers joints 5 and 11
    plan = choose_plan(ROBOT, STRAIGHT, FAR, only3, terrain=_belly_check(FAR))
    assert plan is not None and plan.wheels == "1-4+5-8" and plan.verdict == Verdict.OK
    ctl = SnakeController(ROBOT)
    plan.start(ctl)
    assert ctl.parts == plan.parts and ctl.local is not None
    assert ctl.local.settings.switch_back_after is None
    # without several parts: the strongest point alone, or nothing
    single = choose_plan(ROBOT, STRAIGHT, FAR, PlannerSettings(spans=(3,), multi_part=False))
    assert single is None or len(single.parts) == 1


def test_a_single_arch_that_would_push_its_rear_wheel_over_a_stuck_point_is_rejected():
    # wheels 2-6 cover joints 5 and 11, but wheel 6 (joint 12) slides over joint 11
    chk = _belly_check(FAR)
    plans = {p.wheels: p for p in multi_part_plans(ROBOT, STRAIGHT, FAR, terrain=chk)}
    assert "1-4+5-8" in plans
    from snakeshape.autonomy.planner import evaluate_plan

    ls = LocalSettings(target_point=(0.27, 0.0, 0.25))
    p = evaluate_plan(ROBOT, STRAIGHT, DeformingPart(ROBOT, 2, 6), ls, FAR, 0.06, terrain=chk)
    assert "body_into_terrain" in p.flags and not p.passed
