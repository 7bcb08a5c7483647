import json
from dataclasses import replace

import numpy as np
import pytest

from snakeshape.autonomy.planner import RecoveryPlan, Verdict
from snakeshape.autonomy.stuck import StuckPoint, StuckReport
from snakeshape.cli import main
from snakeshape.drivers.field import AutonomySettings, Episode, classify_failure
from snakeshape.drivers.operator import MapOperator
from snakeshape.errors import SnakeshapeError
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.experiments.seeding import field_scenario
from snakeshape.kinematics.robot import preset_robot
from snakeshape.mapping.heightmap import FlatGround
from snakeshape.results import Cause, EventKind, Outcome
from snakeshape.sim.terrain import Box, Terrain, single_step

ROBOT = preset_robot("t2-snake-3.1")


def test_field_scenario_reseeds():
    base = load_scenario("step-field")
    a, b = field_scenario(base, 3), field_scenario(base, 3)
    assert a.terrain == b.terrain and a.terrain != field_scenario(base, 4).terrain
    assert a.name == "step-field@3"


def _pose(x=0.0, z=0.06, R=None):
    return PoseEstimate(0.0, np.array([x, 0.0, z]), np.eye(3) if R is None else R, np.zeros(3), 0.0)


class _Seen:
    """A height map that knows the terrain only for x < ``seen`` (what the head has seen)."""

    def __init__(self, terrain, seen):
        self.terrain, self.seen = terrain, seen

    def heights(self, x, y):
        h = self.terrain.heights(x, y)
        return np.where(np.asarray(x) < self.seen, h, np.nan)

    def known(self, x, y):
        return np.asarray(x) < self.seen


def test_operator_ramps_before_a_step_and_picks_a_flat_lane():
    op = MapOperator(ROBOT)
    op.replan(0.0, single_step(x=0.5, height=0.09))  # the oracle's map: all known
    assert op.path_height(0.0) == pytest.approx(0.06, abs=1e-9)
    assert op.path_height(0.6) == pytest.approx(0.15, abs=1e-9)
    assert 0.06 < op.path_height(0.45) < 0.15  # rises before the edge, at ≤ the slope
    # a pillar field with a left/right height difference everywhere except one lane
    boxes = [Box(0.5, y, 0.09, 0.09, 0.18) for y in (-0.09, 0.0)]  # nothing at y = +0.09
    op = MapOperator(ROBOT)
    op.replan(0.0, Terrain(tuple(boxes), "test"))
    assert op.lane <= 0.0  # over the two equal columns, away from the 180 mm drop
    lw = ROBOT.wheel_offset  # the chosen lane's wheels see the same heights
    assert np.nansum((op._band(op.lane + lw, 0.03) - op._band(op.lane - lw, 0.03)) ** 2) == 0.0
    assert np.nanmax(op._band(op.lane, 0.0)) == 0.18


def test_operator_slows_before_unknown_ground_and_stops_without_scans():
    """Unknown ground ahead is never flat: the head slows as it nears it, creeps while
    scans arrive and stops when none has arrived for ``scan_timeout``."""
    op = MapOperator(ROBOT)
    seen = _Seen(single_step(x=0.5, height=0.09), 0.2)
    far = op.command(_pose(0.0), seen)  # unknown from x = 0.2: 0.2 m ahead
    s = op.settings
    assert far.v_c == pytest.approx(s.speed * (0.2 - s.stop_distance)
                                    / (s.slow_distance - s.stop_distance), rel=0.05)  # fmt: skip
    near = MapOperator(ROBOT)
    assert near.command(_pose(0.19), seen).v_c == pytest.approx(s.speed * s.unknown_speed_fraction)
    stale = MapOperator(ROBOT)
    assert stale.command(_pose(0.19), seen, scan_age=s.scan_timeout + 0.1).v_c == 0.0
    known = MapOperator(ROBOT).command(_pose(0.0), FlatGround())
    assert known.v_c == s.speed
    # past the known ground the path holds the last known height (not a guess of 0)
    up = MapOperator(ROBOT)
    up.replan(0.0, _Seen(single_step(x=0.1, height=0.09), 0.3))
    assert up.path_height(1.0) == pytest.approx(0.15, abs=1e-9)


def test_shape_shift_crosses_an_easy_field():
    sc = field_scenario(load_scenario("step-field"), 0)
    m = run_scenario(sc, video=False, method="shape-shift", knowledge="oracle").metrics
    assert m.outcome == Outcome.CROSSED and m.failure_cause is None
    assert m.extra["knowledge"]["mode"] == "oracle"
    assert m.tail_x_final_m is not None and m.goal_x_m is not None
    assert m.tail_x_final_m > m.goal_x_m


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


def test_run_field_cli(tmp_path, capsys):
    from tests.experiments.conftest import TINY

    assert main(["run", TINY, "--seed", "3", "--method", "shape-shift", "--no-video",
                 "--quiet", "--out", str(tmp_path)]) == 0  # fmt: skip
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["method"] == "shape-shift" and "crossed" in m and m["seed"] == 3
    assert (tmp_path / "progress.png").exists() and (tmp_path / "log.csv").exists()
    assert main(["run", "flat", "--seed", "1", "--out", str(tmp_path / "x")]) == 2
    assert "field scenarios" in capsys.readouterr().err
    assert m["goal_x_m"] > 0.3  # past the field, which starts at x0 = 0.3


def test_belly_random_starts_on_its_boxes_and_recovers():
    """Seed 4: one 79 mm box under joint 11; at 0.05 m/s (the crawl this case was
    chosen at: at 0.12's default 0.08 m/s shape shift alone pushes over the box)
    shape shift alone stays stuck until the time limit; both recovery methods lift
    wheels 4-8 and move on."""
    sc = field_scenario(load_scenario("belly-random"), 4)
    assert sc.autonomy is not None
    op = replace(sc.autonomy.operator, speed=0.05)
    sc = replace(sc, autonomy=replace(sc.autonomy, operator=op))
    top = max(b.height for b in sc.terrain.boxes)
    assert sc.head_position[2] == pytest.approx(top + 0.035 + 0.002)
    alone = run_scenario(sc, video=False, method="shape-shift", knowledge="oracle").metrics
    assert alone.outcome == Outcome.FAILED and alone.failure_cause == Cause.TIME_LIMIT
    p0 = alone.episodes[0].points[0]
    assert (p0.front_wheel, p0.rear_wheel) == (5, 6)
    for method in ("paper", "auto"):
        m = run_scenario(sc, video=False, method=method, knowledge="oracle").metrics
        assert m.outcome == Outcome.CROSSED and m.recoveries == 1, method
        # the local phase: the paper's fixed 15 s; automatic ends once settled, past T
        start = next(e.t for e in m.events if e.kind == EventKind.RECOVER)
        end = next(e.t for e in m.events if e.kind == EventKind.RESUME and e.t > start)
        if method == "paper":
            assert end - start == pytest.approx(15.0)
        else:
            assert 10.0 <= end - start < 15.0


def test_without_belly_sensors_the_servos_locate_the_stuck_point(tmp_path):
    """Seed 4 of belly-random on the paper's robot (no belly sensors): the reading has
    no belly forces; the stuck state is detected and located from the servos' torques
    (wheels 5-6, as the touch sensors say), recovered, and the field crossed; the
    log's belly columns hold the twin's label, not a reading."""
    from dataclasses import replace

    from snakeshape.drivers.field import estimate_contacts, link_contacts

    base = field_scenario(load_scenario("belly-random"), 4)
    sc = replace(base, robot=replace(base.robot, belly_sensors=False))
    res = run_scenario(sc, tmp_path, video=False, method="auto", knowledge="oracle")
    m = res.metrics
    assert m.outcome == Outcome.CROSSED and m.recoveries >= 1, m.failure_cause
    p0 = m.episodes[0].points[0]
    assert (p0.front_wheel, p0.rear_wheel) == (5, 6)
    assert m.extra["contact_estimate"].endswith("(no belly sensors)")
    det = m.extra["stuck_detection"]  # the labels from the twin's touch sensors
    assert det["episodes"] >= 1 and det["detected"] >= 1 and det["true_alarms"] >= 1
    assert min(det["delays_s"]) <= 1.0 and min(det["location_errors_links"]) <= 1
    assert np.nanmax(res.log.column("belly_force_N")) > 4.0  # the box, as ground truth
    assert np.isfinite(res.log.column("joint_current2")).all()
    assert not link_contacts(ROBOT, None, 0.5).any()
    wheel, link = estimate_contacts(ROBOT, FlatGround(), _body(), None, 0.01, 0.5)
    assert link.shape == (ROBOT.n_links,) and not link.any() and wheel.any()


def _body():
    from snakeshape.kinematics.robot import forward_kinematics

    return forward_kinematics(ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, ROBOT.wheel_radius))


# ------------------------------------------------------------ tip-over and righting
def _run_field(sc, method=None, mode="onboard"):
    """The scenario's field run with the twin started at its ``[start] head_roll``."""
    from snakeshape.control.controller import SnakeController
    from snakeshape.drivers.field import FieldSupervisor
    from snakeshape.experiments.runner import (
        autonomy_for,
        make_knowledge,
        make_twin,
        mission_goal_x,
    )
    from snakeshape.loop import run_loop

    twin = make_twin(sc, mode)
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    a = autonomy_for(sc, method)
    sup = FieldSupervisor(sc.robot, make_knowledge(sc, twin, mode), a, sc.period,
                          mission_goal_x(sc, a))  # fmt: skip
    run_loop(twin, ctl, sup, (), sup.max_steps + 1)
    return sup, twin


@pytest.mark.parametrize("name, t_max", [("tipped-side", 8.0), ("tipped-back", 12.0)])
def test_supervisor_rights_the_twin_and_drives_on(name, t_max):
    """Started on its side / back: tipped over after ``tip_hold`` (body-wide roll), the
    RIGHTING state rolls it upright (every link), then shape shift drives it past the goal."""
    sc = load_scenario(name)
    sup, twin = _run_field(sc, mode="oracle")  # the state machine, on the exact pose
    assert sup.outcome == Outcome.CROSSED
    kinds = [e.kind for e in sup.events]
    assert kinds == [EventKind.TIPPED, EventKind.RIGHTING, EventKind.RIGHTED, EventKind.CROSSED]
    t_tip = sup.settings.calibration_time + sup.settings.tip_hold - sc.period
    assert sup.events[0].t == pytest.approx(t_tip, abs=1e-9)
    x = sup.extra_metrics()
    assert x["righted"] is True and x["tipovers"] == 1 and x["ended_tipped"] is False
    assert 5.0 < x["righting_time_s"] < t_max
    ev = x["tipover_events"][0]
    assert ev["mechanism"] == "NOT_UPRIGHT_IN_HISTORY" and ev["righted"]
    assert abs(ev["roll_detect_deg"]) > 60.0
    json.dumps(x)
    R = twin.data.xmat[twin.link_body_ids].reshape(-1, 3, 3)
    assert np.all(R[:, 2, 2] > 0.9)  # every link upright at the end


def test_without_self_righting_a_tip_over_ends_the_run():
    from dataclasses import replace

    sc = load_scenario("tipped-side")
    sc = replace(sc, autonomy=replace(sc.autonomy, self_righting=False))
    sup, _ = _run_field(sc)
    assert sup.outcome == Outcome.FAILED and sup.cause == Cause.TIPPED_OVER
    x = sup.extra_metrics()
    assert x["tipovers"] == 1 and x["righted"] is False and x["ended_tipped"] is True
    assert x["righting_time_s"] is None


@pytest.mark.parametrize("name", ["tipped-side", "tipped-back"])
def test_run_tipped_cli_ends_upright(tmp_path, name):
    assert main(["run", name, "--no-video", "--quiet", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["righted"] is True and m["righting_time_s"] > 0 and m["crossed"]


def test_contact_estimate_from_the_map():
    """Flat straight body on the floor: every wheel touches; 5 cm up: none; a 2 cm box
    under wheel pair 3 is seen only by the wheels that sit on it."""
    from snakeshape.autonomy.stability import body_pose
    from snakeshape.drivers.field import estimate_contacts
    from snakeshape.sim.terrain import flat

    q = np.zeros(ROBOT.n_joints)
    z0 = ROBOT.wheel_radius
    on = body_pose(ROBOT, q, None, (0.0, 0.0, z0))
    forces = np.zeros(ROBOT.n_links)
    wheel, link = estimate_contacts(ROBOT, flat(), on, forces, 0.012, 0.5)
    assert estimate_contacts(ROBOT, FlatGround(), on, forces, 0.012, 0.5)[0].all()
    # over ground the map does not know, a wheel counts as touching (the body drove there)
    unknown = _Seen(flat(), -10.0)
    up5 = body_pose(ROBOT, q, None, (0.0, 0.0, z0 + 0.05))
    assert estimate_contacts(ROBOT, unknown, up5, forces, 0.012, 0.5)[0].all()
    assert wheel.all() and not link.any()
    up = body_pose(ROBOT, q, None, (0.0, 0.0, z0 + 0.05))
    assert not estimate_contacts(ROBOT, flat(), up, forces, 0.012, 0.5)[0].any()
    x3 = -6 * ROBOT.link_length  # wheel pair 3 sits at joint 6
    box = Terrain((Box(x3, 0.0, 0.04, 0.3, 0.02),), "test")
    raised = body_pose(ROBOT, q, None, (0.0, 0.0, z0 + 0.02))
    wheel, _ = estimate_contacts(ROBOT, box, raised, forces + 1.0, 0.012, 0.5)
    assert wheel[3].all() and wheel.sum() == 2
    assert estimate_contacts(ROBOT, box, raised, forces + 1.0, 0.012, 0.5)[1].all()


def test_operator_weave_speed_and_roll_compensation():
    """The weave adds A sin(2πx/λ) to the lane; the speed falls with the force angle down
    to its floor; the roll compensation turns the head command by θ = -g φ_head."""
    import math

    from snakeshape.autonomy.stability import static_stability
    from snakeshape.drivers.operator import OperatorSettings

    s = OperatorSettings(weave_amplitude=0.05, weave_wavelength=0.6, slow_force_angle=0.4,
                         min_speed_fraction=0.5, roll_compensation=0.5)  # fmt: skip
    op = MapOperator(ROBOT, s)
    assert op.lane == 0.0
    assert op.lane_y(0.15) == pytest.approx(0.05) and op.lane_y(0.45) == pytest.approx(-0.05)
    q = np.zeros(ROBOT.n_joints)
    n = ROBOT.n_wheels
    flat = static_stability(ROBOT, q, np.ones((n + 1, 2), bool), np.zeros(2 * n, bool))
    fa = flat.force_angle  # atan(l_w / r_w) = 47°: above 0.4 rad, full speed
    assert fa > 0.4 and op.speed(flat) == s.speed
    low = flat._replace(force_angle=0.3)
    assert op.speed(low) == pytest.approx(s.speed * 0.75)
    assert op.speed(flat._replace(force_angle=math.nan)) == pytest.approx(0.5 * s.speed)
    assert op.speed(None) == s.speed
    phi = 0.3
    R = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    cmd = op.command(_pose(R=R), FlatGround(), flat)
    assert cmd.roll == pytest.approx(-0.5 * phi) and cmd.v_c == s.speed
    off = OperatorSettings(roll_compensation=0.0)
    plain = MapOperator(ROBOT, off).command(_pose(R=R), FlatGround())
    assert plain.roll == 0.0 and plain.v_c == off.speed
    assert OperatorSettings().roll_compensation == 0.5  # the field default


def test_belly_double_recovers_from_two_stuck_points_at_once():
    """Fig. 12(a): boxes under joints 5 and 11. Shape shift alone stays stuck; the
    automatic planner frees both stuck points and the field is crossed. With 7-joint
    parts only (no single arch covers both), it runs two parts at once, 1-4 and 5-8."""
    from dataclasses import replace

    sc = load_scenario("belly-double")
    assert sorted(round(b.x / ROBOT.link_length) for b in sc.terrain.boxes) == [-11, -5]
    alone = run_scenario(sc, video=False, method="shape-shift").metrics
    assert alone.outcome == Outcome.FAILED
    assert {(p.front_wheel, p.rear_wheel) for p in alone.episodes[0].points} == {(2, 3), (5, 6)}
    res = run_scenario(sc, video=False, method="auto")
    m = res.metrics
    assert m.outcome == Outcome.CROSSED and m.recoveries >= 1, m.failure_cause
    # the head is held in local control: the pose estimate's position is held too
    local = np.asarray(res.log.modes) == 1  # MODE_NAME: 1 is local
    est_x = np.asarray(res.log.column("est_x"))[local]
    assert local.any() and float(np.ptp(est_x)) < 1e-9
    assert sc.autonomy is not None
    only3 = replace(sc.autonomy, planner=replace(sc.autonomy.planner, spans=(3,)))
    multi = run_scenario(replace(sc, autonomy=only3), video=False, method="auto").metrics
    recovers = [e.detail for e in multi.events if e.kind == EventKind.RECOVER]
    assert recovers and recovers[0] == "1-4+5-8"
    assert multi.outcome == Outcome.CROSSED, multi.failure_cause


def test_two_stuck_points_no_single_part_covers_are_freed_at_once():
    """belly-double-long: a 12-wheel robot on boxes under joints 7 and 17, farther apart
    than any part of the planner's spans covers; the automatic planner runs two parts at
    once and the field is crossed."""
    sc = load_scenario("belly-double-long")
    assert sc.robot.n_wheels == 12
    m = run_scenario(sc, video=False, method="auto").metrics
    recovers = [e.detail for e in m.events if e.kind == EventKind.RECOVER]
    assert recovers and "+" in recovers[0], recovers
    assert m.outcome == Outcome.CROSSED, m.failure_cause


def test_a_body_turned_round_has_not_crossed_when_its_tail_has():
    """A righting motion can leave the head behind the tail (seen in the twin: the body
    swung round by 2 rad); such a body has not crossed, whatever its tail's x."""
    from snakeshape.drivers.field import tail_past
    from snakeshape.kinematics.robot import forward_kinematics
    from snakeshape.kinematics.so3 import exp_so3

    q = np.zeros(ROBOT.n_joints)
    ahead = forward_kinematics(ROBOT, q, np.zeros(3), np.eye(3))
    tail = float(ahead.points[-1, 0])
    assert tail == pytest.approx(-18 * ROBOT.link_length)
    assert tail_past(ahead, tail - 0.01) and not tail_past(ahead, tail + 0.01)
    round_ = forward_kinematics(ROBOT, q, np.zeros(3), exp_so3(np.array([0.0, 0.0, 2.0])))
    assert round_.points[-1, 0] > 0.5  # the tail is ahead of the head
    assert not tail_past(round_, 0.0)
