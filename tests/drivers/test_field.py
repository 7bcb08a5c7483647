import json

import numpy as np
import pytest

from snakeshape.autonomy.planner import RecoveryPlan, Verdict
from snakeshape.autonomy.stuck import StuckPoint, StuckReport
from snakeshape.cli import main
from snakeshape.drivers.field import AutonomySettings, Episode, classify_failure
from snakeshape.drivers.operator import TerrainOperator
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.experiments.seeding import field_scenario
from snakeshape.kinematics.robot import preset_robot
from snakeshape.results import Cause, EventKind, Outcome
from snakeshape.sim.terrain import Box, Terrain, single_step

ROBOT = preset_robot("t2-snake-3.1")


def test_field_scenario_reseeds():
    base = load_scenario("step-field")
    a, b = field_scenario(base, 3), field_scenario(base, 3)
    assert a.terrain == b.terrain and a.terrain != field_scenario(base, 4).terrain
    assert a.name == "step-field@3"


def test_operator_ramps_before_a_step_and_picks_a_flat_lane():
    op = TerrainOperator(ROBOT, single_step(x=0.5, height=0.09))
    assert op.path_height(0.0) == pytest.approx(0.06, abs=1e-9)
    assert op.path_height(0.6) == pytest.approx(0.15, abs=1e-9)
    assert 0.06 < op.path_height(0.45) < 0.15  # rises before the edge, at ≤ the slope
    # a pillar field with a left/right height difference everywhere except one lane
    boxes = [Box(0.5, y, 0.09, 0.09, 0.18) for y in (-0.09, 0.0)]  # nothing at y = +0.09
    op = TerrainOperator(ROBOT, Terrain(tuple(boxes), "test"))
    assert op.lane < 0.0  # over the two equal columns, away from the 180 mm drop


def test_shape_shift_crosses_an_easy_field():
    sc = field_scenario(load_scenario("step-field"), 0)
    m = run_scenario(sc, video=False, method="shape-shift").metrics
    assert m.outcome == Outcome.CROSSED and m.failure_cause is None
    assert m.tail_x_final_m is not None and m.goal_x_m is not None
    assert m.tail_x_final_m > m.goal_x_m


def test_auto_recovers_where_shape_shift_alone_fails():
    """Seed 4: shape shift alone gets stuck between wheels 1 and 2 and tips over; the
    planner's arch frees the robot and it crosses."""
    sc = field_scenario(load_scenario("step-field"), 4)
    alone = run_scenario(sc, video=False, method="shape-shift").metrics
    assert alone.outcome != Outcome.CROSSED and alone.stuck_events >= 1
    m = run_scenario(sc, video=False, method="auto").metrics
    assert m.stuck_events >= 1 and m.recoveries >= 1
    p0 = m.episodes[0].points[0]
    assert (p0.front_wheel, p0.rear_wheel) == (1, 2) and m.episodes[0].plan is not None
    assert m.outcome == Outcome.CROSSED
    assert any(e.kind == EventKind.RECOVER for e in m.events)
    assert m.max_joint_ratio <= 1.0


def test_failure_causes():
    two = StuckReport(0.0, (StuckPoint(2, 3, (5,), 9.0), StuckPoint(6, 7, (13,), 9.0)), 0, 0, False)
    assert classify_failure(two, None, Cause.TIME_LIMIT) == Cause.TWO_STUCK_POINTS
    from snakeshape.control.local_control import LocalSettings
    from snakeshape.kinematics.deforming import DeformingPart

    plan = RecoveryPlan(
        DeformingPart(ROBOT, 2, 6), LocalSettings(), Verdict.OK, 0.1, 0.5, (), (2, 6, 0.25)
    )
    prev = Episode(StuckReport(0.0, (StuckPoint(3, 4, (7,), 9.0),), 0, 0, False), plan, 0.0)
    new = StuckReport(9.0, (StuckPoint(7, 8, (15,), 9.0),), 0, 0, False)
    assert classify_failure(new, prev, Cause.TIME_LIMIT) == Cause.NEW_STUCK_TRAILING
    same = StuckReport(9.0, (StuckPoint(3, 4, (7,), 9.0),), 0, 0, False)
    assert classify_failure(same, prev, Cause.TIME_LIMIT) == Cause.TIME_LIMIT


def test_bad_autonomy():
    with pytest.raises(SnakeshapeError, match="unknown method"):
        AutonomySettings(method="magic")


def test_run_step_field_cli(tmp_path, capsys):
    assert main(["run", "step-field", "--seed", "0", "--method", "shape-shift", "--no-video",
                 "--quiet", "--out", str(tmp_path)]) == 0  # fmt: skip
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["method"] == "shape-shift" and "crossed" in m
    assert (tmp_path / "progress.png").exists() and (tmp_path / "log.csv").exists()
    assert main(["run", "flat", "--seed", "1", "--out", str(tmp_path / "x")]) == 2
    assert "field scenarios" in capsys.readouterr().err
    np.testing.assert_equal(m["goal_x_m"] > 1.0, True)


def test_belly_random_starts_on_its_boxes_and_recovers():
    """Seed 4: one 79 mm box under joint 11; shape shift alone stays stuck until the
    time limit; both recovery methods lift wheels 4-8 and move on."""
    sc = field_scenario(load_scenario("belly-random"), 4)
    top = max(b.height for b in sc.terrain.boxes)
    assert sc.head_position[2] == pytest.approx(top + 0.035 + 0.002)
    alone = run_scenario(sc, video=False, method="shape-shift").metrics
    assert alone.outcome == Outcome.FAILED and alone.failure_cause == Cause.TIME_LIMIT
    p0 = alone.episodes[0].points[0]
    assert (p0.front_wheel, p0.rear_wheel) == (5, 6)
    for method in ("paper", "auto"):
        m = run_scenario(sc, video=False, method=method).metrics
        assert m.outcome == Outcome.CROSSED and m.recoveries == 1, method
