"""The console's driver, recovery desk and session without a browser."""

import math
import queue
import threading
import time

import numpy as np
import pytest

from snakeshape.console.driver import (
    ConsoleDriver,
    Execute,
    Pause,
    Quit,
    Resume,
    Run,
    SetHead,
    SetSpeed,
    Step,
    check_speed,
    clip_head,
)
from snakeshape.console.recovery import RecoveryDesk, base_frame
from snakeshape.control.controller import Mode, SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.scenario import load_scenario
from snakeshape.loop import HeadCommand, run_loop

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def sc():
    return load_scenario("stuck-initial")


def _twin(sc):
    from snakeshape.experiments.runner import make_twin

    twin = make_twin(sc)
    ctl = SnakeController.from_joint_angles(sc.robot, sc.initial_joint_angles, sc.period)
    return twin, ctl


def test_head_commands_are_applied_clipped_and_checked(sc):
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, q, realtime=False)
    twin, ctl = _twin(sc)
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


def test_execute_resume_and_refusals_on_the_twin(sc):
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, q, terrain=sc.terrain, realtime=False)
    twin, ctl = _twin(sc)
    q.put(SetHead(HeadCommand(0.05)))
    q.put(Resume())  # nothing to resume: an error on the page, the loop goes on
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)

    class Script:
        def start(self, robot, controller, reading):
            pass

        def record(self, k, reading, cmd, head, driver):
            if k == 60:  # 3 s of pushing: stuck on the box
                assert d.report is not None and d.report.points[0][:2] == (4, 5)
                exe, summary = desk.execute(reading)
                assert summary.ok and summary.seconds < 1.0
                q.put(exe)
            if k == 61:
                assert cmd.mode == Mode.LOCAL
            if k == 61 + 200:
                q.put(Resume())
            if k == 400:
                q.put(Quit())

        def close(self, error):
            pass

    run_loop(twin, ctl, d, [Script()], 1000)
    assert ctl.mode == Mode.SHAPE_SHIFT
    kinds = [e.kind.value for e in d.events]
    assert kinds == ["stuck", "recover", "resume"]
    assert any("already under shape shift" in e for e in d.errors)
    assert float(np.sum(twin.read().belly_forces)) < 1.0  # freed
    assert d.travel.distance > 0.2  # travelled after the resume


def test_pause_holds_the_loop_until_step_or_run(sc):
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, q, realtime=False)
    twin, ctl = _twin(sc)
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

    th = threading.Thread(target=run_loop, args=(twin, ctl, d, [Count()], 1000), daemon=True)
    th.start()
    time.sleep(0.5)
    assert steps == [1, 2] and d.status.paused
    q.put(Run())
    time.sleep(0.2)
    q.put(Quit())
    th.join(5.0)
    assert not th.is_alive() and len(steps) > 2


def test_pacing_follows_speed(sc):
    q: queue.Queue = queue.Queue()
    d = ConsoleDriver(sc.robot, sc.period, q, speed=20.0)
    twin, ctl = _twin(sc)
    t0 = time.monotonic()
    run_loop(twin, ctl, d, [], 41)  # 2 s of robot time at 20x: 0.1 s
    wall = time.monotonic() - t0
    assert 0.095 < wall < 1.0
    q.put(SetSpeed(-1.0))
    d.apply(q.get())
    assert d.speed == 20.0 and "speed" in d.errors[-1]


def test_flagged_plan_needs_confirmation(sc):
    twin, _ = _twin(sc)
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    desk.set_target((0.25, 0.0, -0.05))  # below Σ_base: flagged
    with pytest.raises(SnakeshapeError, match="confirm"):
        desk.execute(twin.read())
    exe, summary = desk.execute(twin.read(), confirmed=True)
    assert isinstance(exe, Execute) and "target_below_base" in summary.flags
    with pytest.raises(SnakeshapeError, match="rear_wheel"):
        desk.set_part(3, 9)
    with pytest.raises(SnakeshapeError, match="target point"):
        desk.set_target((0.0, math.inf, 0.0))


def test_target_handle_round_trip_and_suggest(sc):
    twin, _ = _twin(sc)
    r = twin.read()
    desk = RecoveryDesk(sc.robot, sc.phases[1].local, 3, 7)
    w = desk.target_world(r)
    assert w[2] > 0.25  # above the part
    _, Rb = base_frame(sc.robot, desk.part, r)
    got = desk.set_target_world(w + Rb @ [0.0, 0.0, 0.05], r)
    assert got == pytest.approx((0.25, 0.0, 0.3), abs=1e-3)
    pts = desk.stuck_points((), r, 4.0)
    assert pts and pts[0][:2] == (4, 5)
    plan = desk.suggest(pts, r)
    assert plan.passed and desk.part == plan.part


def test_session_writes_log_and_console_metrics(sc, tmp_path):
    from snakeshape.console.replay import RunRecord
    from snakeshape.console.session import ConsoleSession

    s = ConsoleSession(sc, tmp_path, time_limit=2.0, realtime=False, report=False)
    s.start()
    assert s.done.wait(0) is False
    deadline = time.monotonic() + 20
    while s.runs < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert s.last_metrics is not None and s.status.ended == "time limit"
    m = s.stop()
    assert s.done.is_set() and m.kind == "console" and m.outcome.value == "failed"
    assert (tmp_path / "metrics.json").is_file()
    rec = RunRecord(tmp_path)
    assert len(rec.data) == 40 and rec.scenario.name == "stuck-initial"
    assert rec.reading(10).joint_angles.shape == (sc.robot.n_joints,)
