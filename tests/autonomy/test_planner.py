from dataclasses import replace

import numpy as np
import pytest

from snakeshape.autonomy.planner import PlannerSettings, paper_plan, plan_recovery, stuck_joint
from snakeshape.autonomy.stuck import StuckPoint
from snakeshape.errors import SnakeshapeError

FAST = PlannerSettings(spans=(4, 5), heights=(0.25,), max_candidates=6)


def test_single_point_plan_covers_and_lifts_it(robot):
    pt = StuckPoint(4, 5, (9, 10), 40.0)
    plans = plan_recovery(robot, np.zeros(17), [pt], FAST)
    best = plans[0]
    assert best.passed and best.clearance >= FAST.min_clearance
    assert best.part.front_wheel <= 4 and best.part.rear_wheel >= 5
    assert best.part.first_joint < stuck_joint(pt) < best.part.last_joint
    # ranked: passing plans first; the paper's span, the stuck point centred, first
    passed = [p.passed for p in plans]
    assert passed == sorted(passed, reverse=True)
    assert (best.part.front_wheel, best.part.rear_wheel) == (3, 7)
    # excluding the best yields a different one
    again = plan_recovery(robot, np.zeros(17), [pt], FAST, exclude=[best.key])
    assert again[0].key != best.key


def test_bent_start_and_preview_rejections(robot):
    rng = np.random.default_rng(2)
    psi = rng.uniform(-0.3, 0.3, 17)
    pt = StuckPoint(3, 4, (7, 8), 20.0)
    plans = plan_recovery(robot, psi, [pt], FAST)
    assert plans and all(p.part.front_wheel <= 3 <= p.part.rear_wheel - 1 for p in plans)
    strict = plan_recovery(robot, psi, [pt], PlannerSettings(spans=(4,), heights=(0.25,),
                                                             min_clearance=1.0))  # fmt: skip
    assert strict and not any(p.passed for p in strict)
    assert "lift" in strict[0].reason


def test_two_points_in_one_arch(robot):
    pts = [StuckPoint(3, 4, (7,), 40.0), StuckPoint(5, 6, (11,), 30.0)]
    plans = plan_recovery(robot, np.zeros(17), pts, FAST)
    best = plans[0]
    assert best.passed
    joints = {j for j, _ in best.settings.extra_targets}
    assert {7, 11} - {best.part.middle_joint} <= joints
    assert best.clearance >= FAST.min_clearance  # both stuck points rise


def test_points_no_part_can_cover(robot):
    far = [StuckPoint(1, 2, (3,), 9.0), StuckPoint(7, 8, (15,), 9.0)]
    assert plan_recovery(robot, np.zeros(17), far, FAST) == []
    assert plan_recovery(robot, np.zeros(17), [StuckPoint(0, 1, (1,), 9.0)], FAST) == []
    with pytest.raises(SnakeshapeError):
        plan_recovery(robot, np.zeros(17), [], FAST)


def test_tail_parts_come_after_every_part_with_a_trailing_part(robot):
    """With ``tail_parts``, near the tail the candidates with a trailing part are
    previewed first and the parts ending at the tail wheel follow."""
    s = PlannerSettings(spans=(4, 3), heights=(0.25,), tail_parts=True)
    plans = plan_recovery(robot, np.zeros(17), [StuckPoint(6, 7, (13,), 40.0)], s)
    passing = [p.part.tail for p in plans if p.passed]  # these keep the candidates' order
    assert any(passing) and not all(passing) and passing == sorted(passing)
    # a stuck point under the last two links: only tail parts cover it, and the
    # stuck joint 17 is a deforming joint of theirs
    only = plan_recovery(robot, np.zeros(17), [StuckPoint(8, 9, (17,), 40.0)], s)
    assert only and all(p.part.tail and p.part.rear_wheel == 9 for p in only)
    # off (the default): no candidate ends at the tail wheel
    off = replace(s, tail_parts=False)
    near = plan_recovery(robot, np.zeros(17), [StuckPoint(6, 7, (13,), 40.0)], off)
    assert near and not any(p.part.tail for p in near)
    assert plan_recovery(robot, np.zeros(17), [StuckPoint(8, 9, (17,), 40.0)], off) == []


def test_paper_plan(robot):
    p = paper_plan(robot, StuckPoint(4, 5, (9, 10), 40.0))
    assert (p.part.front_wheel, p.part.rear_wheel) == (3, 7)
    assert p.settings.target_point == (0.25, 0.0, 0.25)
    p = paper_plan(robot, StuckPoint(7, 8, (15,), 40.0))
    assert (p.part.front_wheel, p.part.rear_wheel) == (4, 8)
    assert paper_plan(robot, StuckPoint(8, 9, (17,), 40.0)) is None
    assert paper_plan(robot, StuckPoint(0, 1, (1,), 40.0)) is None


def test_durations_keep_the_shortest_passing_trajectory(robot):
    """Each candidate is previewed at the listed T, shortest first; a T so short that the
    servos' speed limit scales the motion (``excessive_input``) falls back to a longer one."""
    pt = StuckPoint(4, 5, (9, 10), 40.0)
    one = PlannerSettings(spans=(4,), heights=(0.25,), max_candidates=1)
    fast = plan_recovery(robot, np.zeros(17), [pt], replace(one, durations=(10.0, 5.0)))[0]
    assert fast.passed and fast.settings.T == 5.0 and "T = 5 s" in fast.describe()
    slow = plan_recovery(robot, np.zeros(17), [pt], replace(one, durations=(0.5, 10.0)))[0]
    assert slow.passed and slow.settings.T == 10.0
    hurried = plan_recovery(robot, np.zeros(17), [pt], replace(one, durations=(0.5,)))[0]
    assert not hurried.passed and "excessive_input" in hurried.flags
    with pytest.raises(SnakeshapeError):
        PlannerSettings(durations=(5.0, float("nan")))
