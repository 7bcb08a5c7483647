import json

import numpy as np
import pytest

from snakeshape.autonomy.planner import RecoveryPlan
from snakeshape.autonomy.stuck import StuckPoint, StuckReport
from snakeshape.cli import main
from snakeshape.drivers.field import (
    AutonomySettings,
    _cause,
    _Episode,
    autonomy_from_table,
    field_scenario,
    run_field,
)
from snakeshape.drivers.operator import TerrainOperator
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.scenario import load_scenario
from snakeshape.kinematics.robot import preset_robot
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
    m = run_field(sc, AutonomySettings(method="shape-shift")).metrics
    assert m["crossed"] and m["failure_cause"] is None
    assert m["tail_x_final_m"] > m["goal_x_m"]


def test_auto_recovers_where_shape_shift_alone_fails():
    """Seed 4: shape shift alone gets stuck between wheels 1 and 2 and tips over; the
    planner's arch frees the robot and it crosses."""
    sc = field_scenario(load_scenario("step-field"), 4)
    alone = run_field(sc, autonomy_from_table(sc.autonomy, "shape-shift")).metrics
    assert not alone["crossed"] and alone["stuck_events"] >= 1
    r = run_field(sc, autonomy_from_table(sc.autonomy, "auto"))
    m = r.metrics
    assert m["stuck_events"] >= 1 and m["recoveries"] >= 1
    assert m["episodes"][0]["points"][0] == [1, 2] and m["episodes"][0]["plan"] is not None
    assert m["crossed"]
    assert any(w.startswith("recover") for _, w in r.events)
    assert m["max_joint_ratio"] <= 1.0


def test_failure_causes():
    two = StuckReport(0.0, (StuckPoint(2, 3, (5,), 9.0), StuckPoint(6, 7, (13,), 9.0)), 0, 0, False)
    assert _cause(two, None, "x") == "two stuck points"
    from snakeshape.control.local_control import LocalSettings
    from snakeshape.kinematics.deforming import DeformingPart

    plan = RecoveryPlan(
        DeformingPart(ROBOT, 2, 6), LocalSettings(), True, 0.1, 0.5, "ok", (2, 6, 0.25)
    )
    prev = _Episode(StuckReport(0.0, (StuckPoint(3, 4, (7,), 9.0),), 0, 0, False), plan, 0.0)
    new = StuckReport(9.0, (StuckPoint(7, 8, (15,), 9.0),), 0, 0, False)
    assert _cause(new, prev, "x") == "new stuck point in the trailing part"
    same = StuckReport(9.0, (StuckPoint(3, 4, (7,), 9.0),), 0, 0, False)
    assert _cause(same, prev, "x") == "x"


def test_bad_autonomy():
    with pytest.raises(SnakeshapeError, match="unknown method"):
        AutonomySettings(method="magic")
    with pytest.raises(SnakeshapeError, match="autonomy"):
        autonomy_from_table({"speed": 1.0})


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
    alone = run_field(sc, autonomy_from_table(sc.autonomy, "shape-shift")).metrics
    assert not alone["crossed"] and alone["failure_cause"] == "stuck at the time limit"
    assert alone["episodes"][0]["points"][0] == [5, 6]
    for method in ("paper", "auto"):
        m = run_field(sc, autonomy_from_table(sc.autonomy, method)).metrics
        assert m["crossed"] and m["recoveries"] == 1, method
