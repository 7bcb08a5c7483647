"""The console's driver, recovery desk and session without a browser."""

import ast
import inspect
import math
import queue
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from snakeshape.console.driver import (
    ConsoleDriver,
    Execute,
    Pause,
    Quit,
    Resume,
    Run,
    SetAutonomous,
    SetHead,
    SetSpeed,
    Step,
    check_speed,
    clip_head,
)
from snakeshape.console.recovery import RecoveryDesk, base_frame
from snakeshape.control.controller import Mode, SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.experiments.scenario import load_scenario
from snakeshape.interface import Reading
from snakeshape.knowledge.belief import Belief, place_body
from snakeshape.loop import HeadCommand, run_loop
from snakeshape.mapping.heightmap import FlatGround

CONSOLE = Path(__file__).resolve().parents[2] / "src" / "snakeshape" / "console"


@pytest.fixture(scope="module")
def sc():
    """Exp. 4.1 on a robot with belly sensors (the desk locates the stuck point by them)."""
    base = load_scenario("stuck-initial")
    return replace(base, robot=replace(base.robot, belly_sensors=True))


class Counting:
    """A knowledge source that counts how often it is asked (wraps another)."""

    def __init__(self, inner):
        self.inner = inner
        self.mode = inner.mode
        self.starts = 0
        self.updates: list[int] = []

    def start(self, reading):
        self.starts += 1
        return self.inner.start(reading)

    def update(self, k, reading):
        self.updates.append(k)
        return self.inner.update(k, reading)

    def summary(self):
        return self.inner.summary()


class FixedPose:
    """Blind-like knowledge without any simulator: a fixed start pose on flat ground."""

    mode = "blind"

    def __init__(self, robot):
        self.robot = robot

    def _belief(self, reading):
        pose = PoseEstimate(reading.time, np.array([0.0, 0.0, 0.06]), np.eye(3), np.zeros(3), 0.0)
        return Belief(pose, place_body(self.robot, reading, pose), FlatGround(), self.mode)

    def start(self, reading):
        return self._belief(reading)

    def update(self, k, reading):
        return self._belief(reading)

    def summary(self):
        return {"mode": self.mode}


def _reading(robot, t=0.0):
    n, nj = robot.n_wheels, robot.n_joints
    z = np.zeros((n, 2))
    return Reading(time=t, joint_angles=np.zeros(nj), joint_speeds=np.zeros(nj),
                   wheel_speeds=z, wheel_torques=z, wheel_torque_limit=1.0,
                   belly_forces=np.zeros(2 * n), imu_acc=np.array([0.0, 0.0, 9.81]),
                   imu_gyro=np.zeros(3), joint_currents=np.zeros(nj),
                   wheel_currents=z)  # fmt: skip


def _twin(sc, mode="onboard"):
    pytest.importorskip("mujoco")
    from snakeshape.experiments.runner import make_knowledge, make_twin

    twin = make_twin(sc, mode)
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    return twin, ctl, make_knowledge(sc, twin, mode)


def _goal(sc):
    from snakeshape.console.session import mission

    return mission(sc)


# ------------------------------------------------------------- the boundary
def test_driver_needs_no_terrain_and_reads_one_belief_per_period(sc):
    """No Terrain, no twin: a knowledge source alone drives the console, and it is asked
    once per period, in manual and in autonomous mode (the supervisor gets that belief)."""
    params = inspect.signature(ConsoleDriver).parameters
    assert "terrain" not in params and "knowledge" in params and "goal_x" in params
    from snakeshape.mapping.heightmap import FlatGround as NotASource

    with pytest.raises(SnakeshapeError, match="KnowledgeSource"):
        ConsoleDriver(sc.robot, sc.period, NotASource())
    know = Counting(FixedPose(sc.robot))
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, know, 5.0, q, realtime=False)
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    d.start(_reading(sc.robot), ctl)
    assert know.starts == 1 and d.belief is not None and d.status.knowledge == "blind"
    assert d.status.belief is d.belief and d.status.support is not None
    q.put(SetHead(HeadCommand(0.05)))
    for k in range(1, 6):
        assert d.decide(k, k * sc.period, _reading(sc.robot, k * sc.period), ctl) is not None
    q.put(SetAutonomous(True))
    for k in range(6, 12):
        d.decide(k, k * sc.period, _reading(sc.robot, k * sc.period), ctl)
        assert d.autonomous, d.errors
    assert know.starts == 1 and know.updates == list(range(1, 12))
    assert d.supervisor is not None and d.supervisor.belief is d.belief
    assert d.supervisor.knowledge.summary() == {"mode": "blind"}
    q.put(SetAutonomous(False))
    d.decide(12, 12 * sc.period, _reading(sc.robot, 12 * sc.period), ctl)
    assert not d.autonomous and know.updates[-1] == 12
    without = ConsoleDriver(sc.robot, sc.period, FixedPose(sc.robot), realtime=False)
    without.start(_reading(sc.robot), ctl)
    without.apply(SetAutonomous(True))  # no mission: refused on the page
    assert not without.autonomous and "mission" in without.errors[-1]


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_driver_and_recovery_cannot_reach_the_simulator():
    """Structurally: no import of snakeshape.sim (or the runner, or MuJoCo) in the
    console's decisions, neither in their source nor among the modules they load."""
    for name in ("driver.py", "recovery.py"):
        bad = {m for m in _imports(CONSOLE / name)
               if m.startswith(("snakeshape.sim", "snakeshape.experiments", "mujoco"))}  # fmt: skip
        assert not bad, f"{name} imports {bad}"
    code = (
        "import sys, snakeshape.console.driver, snakeshape.console.recovery\n"
        "print(sorted(m for m in sys.modules if m.startswith("
        "('snakeshape.sim', 'snakeshape.experiments', 'mujoco'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


# --------------------------------------------------------- on the twin
def test_head_commands_are_applied_clipped_and_checked(sc):
    q: queue.Queue = queue.Queue()
    twin, ctl, know = _twin(sc)
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    r = twin.read()
    d.start(r, ctl)
    q.put(SetHead(HeadCommand(0.05, 100.0, 0.0, 0.2)))
    head = d.decide(0, 0.0, r, ctl)
    assert head is not None and head.v_c == 0.05 and head.roll == 0.2
    assert head.kappa_y == pytest.approx(sc.robot.max_yaw_curvature)
    q.put(SetHead(HeadCommand(math.nan)))
    assert d.decide(1, 0.05, r, ctl) == head  # refused, the previous command stays
    assert "finite" in d.status.errors[-1]
    q.put(Quit())
    assert d.decide(2, 0.1, r, ctl) is None and d.end_reason == "quit"
    with pytest.raises(SnakeshapeError, match="speed"):
        check_speed(0.0)
    assert clip_head(sc.robot, HeadCommand(1.0)).v_c == 0.2


@pytest.mark.parametrize("mode", ["onboard", "oracle"])
def test_execute_resume_and_refusals_on_the_twin(sc, mode):
    q: queue.Queue = queue.Queue()
    twin, ctl, know = _twin(sc, mode)
    know = Counting(know)
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    q.put(SetHead(HeadCommand(0.05)))
    q.put(Resume())  # nothing to resume: an error on the page, the loop goes on
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    errors = []

    class Script:
        def start(self, robot, controller, reading):
            pass

        def record(self, k, reading, cmd, head, driver):
            try:
                if k == 60:  # 3 s of pushing: stuck on the box
                    if mode == "oracle":  # the estimate of onboard odometry: see below
                        assert d.report is not None and d.report.points[0][:2] == (4, 5)
                    st = d.status  # the reading and belief of the same period
                    exe, summary = desk.execute(st.reading, st.belief, support=st.support)
                    assert summary.ok and summary.seconds < 1.0, summary.flags
                    q.put(exe)
                if k == 61:
                    assert cmd.mode == Mode.LOCAL
                if k == 61 + 200:
                    q.put(Resume())
                if k == 400:
                    q.put(Quit())
            except AssertionError as exc:
                errors.append(exc)
                q.put(Quit())

        def close(self, error):
            pass

    run_loop(twin, ctl, d, [Script()], 1000)
    assert not errors, errors[0]
    assert ctl.mode == Mode.SHAPE_SHIFT
    kinds = [e.kind.value for e in d.events]
    if mode == "oracle":
        assert kinds == ["stuck", "recover", "resume"]
    else:  # wheel odometry counts the spinning wheels as travel: the detector may miss it
        assert kinds[-2:] == ["recover", "resume"]
    assert any("already under shape shift" in e for e in d.errors)
    assert float(np.sum(twin.read().belly_forces)) < 1.0  # freed
    assert d.travel.distance > 0.2  # travelled (as the robot believes) after the resume
    assert know.starts == 1 and know.updates == list(range(len(know.updates)))  # once each


def test_autonomous_operator_gets_the_drivers_belief(sc):
    """The field supervisor inside the console runs on the belief the console driver
    made this period: the knowledge source is asked once per period."""
    q: queue.Queue = queue.Queue()
    twin, ctl, know = _twin(sc, "oracle")
    know = Counting(know)
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    q.put(SetAutonomous(True))
    run_loop(twin, ctl, d, [], 80)
    assert d.autonomous or any("autonomous operator finished" in w for _, w in d.notes)
    assert know.starts == 1 and know.updates == list(range(80))


def test_pause_holds_the_loop_until_step_or_run(sc):
    q: queue.Queue = queue.Queue()
    twin, ctl, know = _twin(sc)
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    q.put(Pause())
    q.put(Step(2))
    steps = []

    class Count:
        def start(self, *a):
            pass

        def record(self, k, *a):
            steps.append(k)

        def close(self, error):
            pass

    def wait_for(cond, what):  # on state, with a margin for a loaded machine
        deadline = time.monotonic() + 30.0
        while not cond():
            assert time.monotonic() < deadline, what
            time.sleep(0.01)

    th = threading.Thread(target=run_loop, args=(twin, ctl, d, [Count()], 1000), daemon=True)
    th.start()
    wait_for(lambda: len(steps) >= 2 and d.status is not None and d.status.paused, "2 steps")
    # a command applied while paused proves the loop is in its hold, not between periods
    held = HeadCommand(0.02)
    q.put(SetHead(held))
    wait_for(lambda: d.head == held, "the paused driver to apply a command")
    assert steps == [1, 2] and d.status.paused
    q.put(Run())
    wait_for(lambda: len(steps) > 2, "periods after Run")
    q.put(Quit())
    th.join(30.0)
    assert not th.is_alive()


def test_pacing_follows_speed(sc):
    q: queue.Queue = queue.Queue()
    twin, ctl, know = _twin(sc)
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, speed=20.0)
    t0 = time.monotonic()
    run_loop(twin, ctl, d, [], 41)  # 2 s of robot time at 20x: 0.1 s
    wall = time.monotonic() - t0
    assert 0.095 < wall < 1.0
    q.put(SetSpeed(-1.0))
    d.apply(q.get())
    assert d.speed == 20.0 and "speed" in d.errors[-1]


def _known(sc, mode="onboard"):
    twin, _, know = _twin(sc, mode)
    r = twin.read()
    return r, know.start(r)


def test_flagged_plan_needs_confirmation(sc):
    r, b = _known(sc)
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    desk.set_target((1.5, 0.0, 0.3))  # beyond the middle joint's reach: flagged
    with pytest.raises(SnakeshapeError, match="confirm"):
        desk.execute(r, b)
    exe, summary = desk.execute(r, b, confirmed=True)  # a confirmable flag: executed
    assert isinstance(exe, Execute) and "target_unreachable" in summary.flags
    assert exe.settings.target_point == (1.5, 0.0, 0.3)  # exactly what was previewed
    desk.set_target((0.25, 0.0, -0.05))  # below Σ_base: no confirmation overrides it
    for confirmed in (False, True):
        with pytest.raises(SnakeshapeError, match="target_below_base cannot be confirmed"):
            desk.execute(r, b, confirmed=confirmed)
    with pytest.raises(SnakeshapeError, match="rear_wheel"):
        desk.set_part(3, 10)
    with pytest.raises(SnakeshapeError, match=r"three numbers within ±2 m, got \(0, inf, 0\)"):
        desk.set_target((0.0, math.inf, 0.0))


def test_target_handle_round_trip_and_suggest(sc):
    from snakeshape.drivers.field import estimate_contacts, support_check
    from snakeshape.drivers.settings import AutonomySettings

    r, b = _known(sc)
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    w = desk.target_world(b)
    assert w[2] > 0.25  # above the part
    _, Rb = base_frame(sc.robot, desk.part, b)
    got = desk.set_target_world(w + Rb @ [0.0, 0.0, 0.05], b)
    assert got == pytest.approx((0.25, 0.0, 0.3), abs=1e-3)
    pts = desk.stuck_points((), r, 4.0)
    assert pts and pts[0][:2] == (4, 5)
    support = support_check(sc.robot, b, r, AutonomySettings())
    a = AutonomySettings()
    wheel, link = estimate_contacts(sc.robot, b.ground, b.body, r.belly_forces,
                                    a.wheel_contact_tolerance, a.belly_contact_force)  # fmt: skip
    assert (support.wheel_contact == wheel).all() and (support.link_contact == link).all()
    plan = desk.suggest(pts, r, b, support)
    assert plan.passed and desk.part == plan.part
    summary = desk.preview(r, b, support)  # the static stability check ran too
    assert "com_outside_support" in summary.result.flags


def test_without_belly_sensors_the_desk_locates_by_the_servos(sc):
    """The paper's robot on Exp. 4.1: the belief's loads (from the servos' torques) name
    the loaded links between wheels 4 and 5, Suggest plans over them and the links
    count as touching; a belief without loads knows no stuck point, and Suggest says so."""
    from snakeshape.drivers.field import support_check
    from snakeshape.drivers.settings import AutonomySettings

    bare = replace(sc, robot=replace(sc.robot, belly_sensors=False))
    r, b = _known(bare)
    assert r.belly_forces is None and b.loads is not None
    desk = RecoveryDesk(bare.robot, bare.phases[1].local, 3, 7)
    pts = desk.stuck_points((), r, 4.0, b)
    assert pts and (pts[0].front_wheel, pts[0].rear_wheel) == (4, 5)
    plan = desk.suggest(pts, r, b)
    assert plan.part.front_wheel <= 4 and plan.part.rear_wheel >= 5
    assert support_check(bare.robot, b, r, AutonomySettings()).link_contact[8:10].any()
    blind = b._replace(loads=None)
    assert desk.stuck_points((), r, 4.0, blind) == ()
    with pytest.raises(SnakeshapeError, match="location is unknown"):
        desk.suggest((), r, blind)


def test_desk_reads_the_belief_not_the_truth(sc):
    """A belief shifted by 1 m moves the target handle and the preview's ghosts by 1 m."""
    r, b = _known(sc, "oracle")
    shift = np.array([1.0, 0.0, 0.0])
    pose = b.pose._replace(position=b.pose.position + shift)
    moved = b._replace(pose=pose, body=place_body(sc.robot, r, pose))
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    assert desk.target_world(moved) - desk.target_world(b) == pytest.approx(shift)
    g0, g1 = desk.preview(r, b).ghosts[-1], desk.preview(r, moved).ghosts[-1]
    assert g1 - g0 == pytest.approx(np.tile(shift, (len(g0), 1)))


# --------------------------------------------------------------- session
def test_scene_feed_pairs_truth_with_belief_and_thins_the_map(sc):
    pytest.importorskip("mujoco")
    from snakeshape.console.session import SceneFeed

    twin, ctl, know = _twin(sc, "oracle")
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    q.put(SetHead(HeadCommand(0.1)))
    feed = SceneFeed(map_every=3600.0)
    frames = []

    class Grab:
        def start(self, *a):
            pass

        def record(self, k, *a):
            frames.append(feed.frame)

        def close(self, error):
            pass

    run_loop(twin, ctl, d, [feed, Grab()], 10)
    f = frames[-1]
    assert f.belief is not None and f.truth is not None
    # the oracle's belief is the truth of its reading: the frame pairs the two exactly
    assert f.truth[0] == pytest.approx(f.belief.pose.position, abs=1e-12)
    assert all(x.ground is None for x in frames)  # the oracle's terrain is no grid

    from snakeshape.console.session import map_view
    from snakeshape.mapping.elevation import MapGrid

    class Gridded:
        def grid(self):
            h = np.full((4, 3), np.nan)
            h[1, 1] = 0.05
            return MapGrid(0.0, 0.0, 0.02, h, np.full((4, 3), 1e-4), np.isfinite(h))

    v = map_view(Gridded(), 7)
    assert v.serial == 7 and v.observed.sum() == 1 and v.heights[1, 1] == 0.05
    assert map_view(FlatGround(), 1) is None


def test_map_tiles_hide_unknown_cells_and_keep_obstacles():
    from snakeshape.console.scene import map_tiles
    from snakeshape.console.session import MapView

    h = np.full((10, 6), np.nan)
    h[2, 3] = 0.1
    h[3, 3] = 0.02
    v = MapView(-1.0, 0.5, 0.1, h, np.full(h.shape, 1e-4), np.isfinite(h), 1)
    t = map_tiles(v)
    assert len(t.scales) == 60 and t.known == 2 and np.count_nonzero(t.scales) == 2
    i = int(np.argmax(t.scales * (t.centres[:, 2] > 0.05)))
    assert t.centres[i, :2] == pytest.approx((-1.0 + 0.25, 0.5 + 0.35))
    c = map_tiles(v, max_tiles=15)  # 2 × 2 blocks: the highest observed cell shows
    assert c.cell == pytest.approx(0.2) and len(c.scales) == 15 and c.known == 1
    assert np.max(c.centres[:, 2]) == pytest.approx(0.1 - 0.002)


def test_scene_draws_map_belief_and_ghost():
    viser = pytest.importorskip("viser")
    from snakeshape.console.scene import TwinScene, moved_body
    from snakeshape.console.session import MapView

    sc = load_scenario("stuck-initial")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = TwinScene(server.scene, sc.robot, None, sc.sim, ghost=True,
                          truth_terrain=sc.terrain)  # fmt: skip
        assert len(scene.truth_boxes) == len(sc.terrain.boxes)
        r = _reading(sc.robot)
        b = FixedPose(sc.robot).start(r)
        scene.update(b.body, r.belly_forces, None)
        p, R = b.pose.position, b.pose.rotation
        true = moved_body(b.body, (p, R), (p + np.array([0.1, 0.0, 0.0]), R))
        shift = np.tile([0.1, 0.0, 0.0], (len(true.points), 1))
        assert true.points - b.body.points == pytest.approx(shift)
        assert true.link_rotations == pytest.approx(b.body.link_rotations)
        scene.update_truth(true)
        assert scene.truth.visible
        h = np.full((40, 20), np.nan)
        h[5:10, 5:10] = 0.08
        v = MapView(0.0, -0.2, 0.02, h, np.full(h.shape, 1e-4), np.isfinite(h), 1)
        assert scene.update_map(v) and scene.map_known == 25
        assert not scene.update_map(v)  # the same snapshot: not sent again
        assert scene.update_map(v._replace(serial=2))
        scene.update_map(None)
        assert not scene.tiles.visible
    finally:
        server.stop()


def test_session_writes_log_and_console_metrics(sc, tmp_path):
    pytest.importorskip("mujoco")
    from snakeshape.console.replay import RunRecord
    from snakeshape.console.session import ConsoleSession

    with pytest.raises(SnakeshapeError, match="knowledge"):
        ConsoleSession(sc, tmp_path, knowledge="psychic")
    s = ConsoleSession(sc, tmp_path, time_limit=2.0, realtime=False, report=False)
    assert s.knowledge == "onboard" and s.goal_x == pytest.approx(sc.success.clear_x)
    s.start()
    assert s.done.wait(0) is False
    deadline = time.monotonic() + 30
    while s.runs < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert s.last_metrics is not None and s.status.ended == "time limit"
    m = s.stop()
    assert s.done.is_set() and m.kind == "console" and m.outcome.value == "failed"
    assert m.extra["knowledge"]["mode"] == "onboard" and m.extra["console"]["knowledge"] == (
        "onboard")  # fmt: skip
    assert (tmp_path / "metrics.json").is_file()
    rec = RunRecord(tmp_path)
    assert len(rec.data) == 40 and rec.scenario.name == "stuck-initial"
    assert rec.reading(10).joint_angles.shape == (sc.robot.n_joints,)
    assert np.isfinite(rec.column("est_x")).all()  # the driver's belief reached the log
    assert rec.body(10).points.shape == (sc.robot.n_joints + 2, 3)


def test_page_shows_the_knowledge_mode_without_a_browser(sc, tmp_path):
    """The oracle's page: its terrain boxes solid (it knows them), no map tiles, the
    mode and the ground-truth pose error (zero: it is the truth) on the status line."""
    pytest.importorskip("viser")
    pytest.importorskip("mujoco")
    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession

    s = ConsoleSession(sc, tmp_path, speed=5.0, time_limit=30.0, report=False,
                       knowledge="oracle")  # fmt: skip
    app = ConsoleApp(s, "127.0.0.1", 0, start_running=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and "pose error" not in app.status_md.content:
            time.sleep(0.1)
        text = app.status_md.content
        assert "knowledge: **oracle" in text and "pose error 0 mm" in text, text
        assert "ground truth (display only" in text
        assert app.scene.tiles is None and not app.scene.truth_boxes
        assert s.status.belief is not None and s.status.knowledge == "oracle"
    finally:
        app.close()
        s.stop()


def test_console_command_takes_the_knowledge_flag():
    pytest.importorskip("viser")
    from snakeshape.cli import build_parser

    args = build_parser().parse_args(["console", "--knowledge", "blind", "--port", "0"])
    assert args.knowledge == "blind"
    assert build_parser().parse_args(["console"]).knowledge is None


# ------------------------------------------------------------------ the e-stop
def test_e_stop_stops_the_head_holds_the_joints_and_is_latched(sc):
    """EStop: head v = 0 at once (the autonomous operator off), the joint targets stay
    where they are, announced in the messages and the notes; driving commands are
    refused until Release; the page binds it to a button and the Escape key."""
    from snakeshape.console.driver import EStop, Release

    robot = sc.robot
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(robot, sc.period, FixedPose(robot), 5.0, q, realtime=False)
    ctl = SnakeController.from_joint_angles(robot, sc.initial_joint_angles, sc.period)
    d.start(_reading(robot), ctl)
    q.put(SetHead(HeadCommand(0.05, 0.5)))
    q.put(SetAutonomous(True))

    def period(k):
        r = _reading(robot, k * sc.period)
        head = d.decide(k, k * sc.period, r, ctl)
        assert head is not None
        return head, ctl.step(r.joint_angles, head.v_c, head.kappa_y, head.kappa_p, head.roll)

    for k in range(1, 8):
        period(k)
    assert d.autonomous and not d.status.estopped
    q.put(EStop("test"))
    head, cmd = period(8)
    assert head == HeadCommand(0.0) and not d.autonomous and d.status.estopped
    assert np.allclose(cmd.wheel_speeds, 0.0)
    held = cmd.joint_targets.copy()
    q.put(SetHead(HeadCommand(0.1)))  # refused: latched
    q.put(SetAutonomous(True))
    for k in range(9, 15):
        head, cmd = period(k)
        assert head.v_c == 0.0 and np.allclose(cmd.wheel_speeds, 0.0)
        np.testing.assert_allclose(cmd.joint_targets, held, atol=1e-9)
    assert not d.autonomous
    assert any("E-STOP (test)" in e for e in d.status.errors)
    assert sum("E-STOP is on" in e for e in d.status.errors) == 2
    assert [w for _, w in d.notes if "E-STOP" in w] == [
        "E-STOP (test): head stopped (v = 0), joints held"
    ]
    q.put(Release())
    head, _ = period(15)
    assert head.v_c == 0.0 and not d.status.estopped  # still until told otherwise
    q.put(SetHead(HeadCommand(0.05)))
    head, _ = period(16)
    assert head.v_c == 0.05
    app = (CONSOLE / "app.py").read_text()
    assert 'hotkey="escape"' in app and '"E-STOP (Esc)"' in app and "session.e_stop(" in app


def test_the_session_e_stop_reaches_the_driver_and_a_real_robot(tmp_path):
    """The page's e-stop goes to the driver (EStop) and, on hardware, to the robot
    (its e-stop request at the next bus call)."""
    from snakeshape.console.driver import EStop
    from snakeshape.console.session import ConsoleSession
    from snakeshape.experiments.scenario import load_scenario

    session = ConsoleSession(load_scenario("flat"), tmp_path, report=False)
    asked: list[str] = []

    class Bot:
        def request_e_stop(self, source: str) -> None:
            asked.append(source)

    session.robot = Bot()  # type: ignore[assignment]
    session.e_stop("E-STOP button, tab 1")
    cmd = session.commands.get_nowait()
    assert isinstance(cmd, EStop) and cmd.source == "E-STOP button, tab 1"
    assert asked == ["console: E-STOP button, tab 1"]


def test_console_seed_is_for_field_scenarios(capsys):
    pytest.importorskip("viser")
    from snakeshape.cli import main

    assert main(["console", "flat", "--seed", "3"]) == 2
    assert "--seed applies to field scenarios, not flat" in capsys.readouterr().err
    assert main(["console", "step-field", "--seed", "-1"]) == 2
    assert "--seed must be an integer ≥ 0" in capsys.readouterr().err


@pytest.mark.parametrize("belly", [False, True])
def test_autonomous_mode_frees_exp_4_1_from_its_stuck_state(belly):
    """The console's autonomous operator on Exp. 4.1 (the paper's robot, and one with belly
    sensors): the stuck state is detected at the box (wheels 4-5, within one link),
    recovered by local body shape control, shape shift resumes, and the robot crosses."""
    pytest.importorskip("mujoco")
    from snakeshape.results import EventKind

    base = load_scenario("stuck-initial")
    sc = replace(base, robot=replace(base.robot, belly_sensors=belly))
    twin, ctl, know = _twin(sc)
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, know, _goal(sc), q, realtime=False)
    q.put(SetAutonomous(True))
    run_loop(twin, ctl, d, [], int(60.0 / sc.period))
    kinds = [e.kind for e in d.events]
    assert kinds[:3] == [EventKind.STUCK, EventKind.RECOVER, EventKind.RESUME], d.events
    stuck = d.events[0]
    assert stuck.t < 6.0
    front, rear = (int(w) for w in stuck.detail.split(",")[0].split("-"))
    assert abs(front - 4) <= 1 and rear == front + 1
    assert EventKind.CROSSED in kinds
    assert any("finished: crossed" in w for _, w in d.notes)
    assert twin.true_head_pose()[0][0] > sc.head_position[0] + 0.5  # it did move on


def test_suggest_is_the_field_supervisors_choice(robot):
    """One planner: the desk's Suggest and the field supervisor choose the same plan from the
    same shape, stuck points, world-up and contacts, and both skip a plan already tried."""
    from snakeshape.autonomy.stuck import StuckPoint, StuckReport
    from snakeshape.drivers.field import FieldSupervisor, support_check
    from snakeshape.drivers.settings import AutonomySettings

    rng = np.random.default_rng(5)
    psi = rng.uniform(-0.15, 0.15, robot.n_joints)
    reading = _reading(robot)
    belief = FixedPose(robot).start(reading)
    support = support_check(robot, belief, reading, AutonomySettings())
    points = (StuckPoint(4, 5, (9, 10), 30.0),)
    sup = FieldSupervisor(robot, FixedPose(robot), AutonomySettings(), 0.05, 1.0)
    rep = StuckReport(0.0, points, 0.0, 0.0, False)
    desk = RecoveryDesk(robot, planner=sup.settings.planner)
    from snakeshape.drivers.field import terrain_check

    ter = terrain_check(robot, belief, points, psi)  # the whole-body check's obstacles
    first = sup.choose_plan(psi, rep, belief.pose.up, support, ter)
    assert first is not None
    assert desk.suggest(points, reading, belief, support, psi).key == first.key
    desk.execute(reading, belief, True, support, psi)  # executed: now tried
    sup.tried.add(first.key)
    second = sup.choose_plan(psi, rep, belief.pose.up, support, ter)
    assert second is not None and second.key != first.key
    assert desk.suggest(points, reading, belief, support, psi).key == second.key
    desk.reset()
    assert desk.suggest(points, reading, belief, support, psi).key == first.key


def _session_metrics(sc, tmp_path, autonomous, time_limit):
    """A whole console session, recorded, run to its time limit; its metrics.json."""
    import json

    from snakeshape.console.session import ConsoleSession

    s = ConsoleSession(sc, tmp_path, time_limit=time_limit, realtime=False, report=False)
    if autonomous:
        s.send(SetAutonomous(True))
    s.start()
    deadline = time.monotonic() + 120
    while s.runs < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    s.stop()
    return json.loads((tmp_path / "metrics.json").read_text()), s


def test_a_session_left_on_its_side_failed_tipped_over(tmp_path):
    """One truth: a robot that ends on its side failed (tipped over), whatever else holds."""
    pytest.importorskip("mujoco")
    m, _ = _session_metrics(load_scenario("tipped-side"), tmp_path, False, 2.0)
    assert m["outcome"] == "failed" and m["failure_cause"] == "tipped over"
    assert m["recovered"] is False and m["console"]["ended_tipped"] is True


def test_a_session_that_crossed_succeeded_as_a_run_would(tmp_path):
    """The console's autonomous operator frees Exp. 4.1 and the tail passes the goal: the
    session's metrics say so, as ``snakeshape run`` judges it, and the events agree."""
    pytest.importorskip("mujoco")
    from snakeshape.experiments.metrics import judge_outcome

    base = load_scenario("stuck-initial")
    m, _ = _session_metrics(base, tmp_path, True, 45.0)
    kinds = [e["kind"] for e in m["events"]]
    assert "recover" in kinds and "crossed" in kinds
    assert m["outcome"] == "succeeded" and m["recovered"] is True and m["failure_cause"] is None
    assert m["tail_x_final_m"] > m["goal_x_m"]
    # the same function judges a run: the same facts give the same verdict
    assert (
        judge_outcome(
            field=False,
            goal_x=m["goal_x_m"],
            tail_x=m["tail_x_final_m"],
            ended_tipped=False,
            believed_crossed=True,
        )[0].value
        == "succeeded"
    )


def test_the_twin_waits_paused_until_the_first_page(sc, tmp_path):
    """Nobody watches, nothing moves: the console's twin holds at t = 0 until a page
    connects (or --start-running)."""
    pytest.importorskip("viser")
    pytest.importorskip("mujoco")
    from types import SimpleNamespace

    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession

    s = ConsoleSession(sc, tmp_path, speed=5.0, time_limit=30.0, report=False)
    app = ConsoleApp(s, "127.0.0.1", 0)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (s.status is None or not s.status.paused):
            time.sleep(0.05)
        time.sleep(0.5)
        assert s.status.paused and s.status.k == 0
        app._on_connect(SimpleNamespace(client_id=1))  # the first page
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and s.status.k < 5:
            time.sleep(0.05)
        assert not s.status.paused and s.status.k >= 5
    finally:
        app.close()
        s.stop()


def test_the_camera_follows_the_robot_until_freed(sc, tmp_path):
    """Each tab's camera moves with the head (view angle kept), not under a centimetre."""
    pytest.importorskip("viser")
    pytest.importorskip("mujoco")
    from types import SimpleNamespace

    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession

    s = ConsoleSession(sc, tmp_path, time_limit=5.0, realtime=False, report=False)
    app = ConsoleApp(s, "127.0.0.1", 0)
    try:
        cam = SimpleNamespace(position=(1.0, -1.5, 0.75), look_at=(0.3, 0.0, 0.05))
        app.server.get_clients = lambda: {7: SimpleNamespace(camera=cam)}
        app._follow_camera(np.array([0.0, 0.0, 0.06]))
        app._follow_camera(np.array([0.005, 0.0, 0.06]))  # under a centimetre: no move
        assert cam.position == (1.0, -1.5, 0.75)
        app._follow_camera(np.array([-0.2, 0.1, 0.06]))
        np.testing.assert_allclose(cam.position, (0.8, -1.4, 0.75))
        np.testing.assert_allclose(cam.look_at, (0.1, 0.1, 0.05))
    finally:
        app.close()
        s.stop()


def test_several_parts_are_previewed_and_executed_together(robot):
    """The desk previews two parts at once, the whole-body check against the stuck points
    included; Execute carries both; the driver starts local control of both."""
    from snakeshape.autonomy.stuck import StuckPoint
    from snakeshape.kinematics.deforming import DeformingPart

    reading = _reading(robot)
    belief = FixedPose(robot).start(reading)
    desk = RecoveryDesk(robot, front_wheel=1, rear_wheel=4)
    desk.set_target((0.18, 0.0, 0.2))
    rear = DeformingPart(robot, 5, 8)
    desk.set_more(((rear, (0.09, 0.0, 0.2)),))
    with pytest.raises(SnakeshapeError, match="disjoint"):
        desk.set_more(((DeformingPart(robot, 3, 6), (0.0, 0.0, 0.1)),))
    points = (StuckPoint(2, 3, (5, 6), 30.0), StuckPoint(5, 6, (11, 12), 30.0))
    summary = desk.preview(reading, belief, None, None, points)
    assert summary.more == ((rear, (0.09, 0.0, 0.2)),) and "1-4+5-8" in summary.describe()
    assert summary.result.parts == (desk.part, rear)
    assert summary.result.flags["body_into_terrain"] is False  # checked, and clear
    assert summary.ok, summary.flags
    exe, _ = desk.execute(reading, belief, points=points)
    assert exe.more == summary.more
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(robot, 0.05, FixedPose(robot), 1.0, q, realtime=False)
    ctl = SnakeController(robot)
    d.start(reading, ctl)
    d.apply(exe)
    assert not d.errors and ctl.parts == (desk.part, rear)
    assert d.events[-1].detail == "1-4+5-8"
