import numpy as np
import pytest

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.control.shape_shift import joint_angles
from snakeshape.control.wheels import local_wheel_speeds
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams


def test_round_trip_has_no_jump(robot):
    ctl = SnakeController(robot, dt=0.05)
    targets = []
    modes = []
    for k in range(300):  # drive on a gentle S so the body is bent at the switch
        cmd = ctl.step(ctl.psi_cmd, 0.05, 1.0 * np.sin(0.05 * k), 0.8 * np.cos(0.03 * k))
        targets.append(cmd.joint_targets)
        modes.append(cmd.mode)
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=12.0))
    for _ in range(400):
        cmd = ctl.step(ctl.psi_cmd, 0.05, 0.0, 0.0)
        targets.append(cmd.joint_targets)
        modes.append(cmd.mode)
        assert np.all(np.abs(cmd.joint_targets) <= robot.joint_limits)
        assert np.all(np.isfinite(cmd.wheel_speeds))
    assert Mode.LOCAL in modes and modes[-1] == Mode.SHAPE_SHIFT
    jumps = np.max(np.abs(np.diff(np.array(targets), axis=0)), axis=1)
    # each period changes the shape by at most one servo step (4 rad/s · 0.05 s)
    assert jumps.max() < 0.2
    # at the switch back: Eq. 17 reproduces the commanded shape
    k = modes.index(Mode.SHAPE_SHIFT, 301)
    assert jumps[k - 1] < 0.05


def test_reconstructed_curve_matches_command(robot):
    ctl = SnakeController(robot)
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=None))
    for _ in range(50):
        ctl.step(ctl.psi_cmd)
    held = ctl.psi_cmd.copy()
    ctl.resume_shape_shift()
    np.testing.assert_allclose(
        joint_angles(ctl.shape_shift.track, robot, ctl.s_head), held, atol=1e-12
    )


def test_leading_part_frozen_and_trailing_follows(robot):
    ctl = SnakeController(robot)
    for k in range(200):
        ctl.step(ctl.psi_cmd, 0.05, 2.0 * np.sin(0.1 * k))
    before = ctl.psi_cmd.copy()
    part = DeformingPart(robot, 3, 7)
    ctl.start_local(part, LocalSettings(switch_back_after=None))
    for _ in range(200):  # T = 10 s
        cmd = ctl.step(ctl.psi_cmd)
    np.testing.assert_array_equal(cmd.joint_targets[part.leading_joints()], before[:5])
    # trailing joints moved two joints forward along the original shape
    tr = part.trailing_joints()
    np.testing.assert_allclose(cmd.joint_targets[tr], before[tr.start - 2 : tr.stop - 2], atol=1e-9)
    assert np.all(cmd.wheel_speeds[:2] == 0.0)


def test_tail_part_slides_its_tail_point_one_wheel_pitch(robot):
    """A part ending at the tail wheel (5-9): in T the tail point slides 2l forward along
    the body to joint 16's place (Eq. 12-16 with the tail point as control point), the
    arch rises, the leading part stays, every command is finite and within the limits;
    Eq. 17 then takes the shape back into shape shift without a jump."""
    from snakeshape.kinematics.robot import forward_kinematics

    ctl = SnakeController(robot, dt=0.05)
    part = DeformingPart(robot, 5, 9)
    before = forward_kinematics(robot, ctl.psi_cmd).points
    ctl.start_local(part, LocalSettings(target_point=(0.3, 0.0, 0.15), switch_back_after=None))
    for _ in range(240):  # T = 10 s and 2 s more
        cmd = ctl.step(ctl.psi_cmd)
        assert np.all(np.abs(cmd.joint_targets) <= robot.joint_limits)
        assert np.all(np.isfinite(cmd.wheel_speeds))
        assert np.all(cmd.wheel_speeds[: part.front_wheel - 1] == 0.0)
    after = forward_kinematics(robot, ctl.psi_cmd).points
    np.testing.assert_array_equal(cmd.joint_targets[part.leading_joints()], 0.0)
    np.testing.assert_allclose(after[18], before[16], atol=5e-3)
    assert after[part.middle_joint, 2] > 0.1  # the arch (about 0.16 m)
    held = ctl.psi_cmd.copy()
    ctl.resume_shape_shift()
    np.testing.assert_allclose(
        joint_angles(ctl.shape_shift.track, robot, ctl.s_head), held, atol=1e-12
    )


def test_several_parts_refuse_a_tail_part(robot):
    from snakeshape.control.multi_part import check_parts

    with pytest.raises(SnakeshapeError, match="one-part control only"):
        check_parts([DeformingPart(robot, 1, 4), DeformingPart(robot, 5, 9)])


def test_refuses_target_below_base(robot):
    ctl = SnakeController(robot)
    with pytest.raises(SnakeshapeError, match="target_point z"):
        ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(target_point=(0.2, 0, -0.1)))


def test_safety_band_against_measurement(robot):
    ctl = SnakeController(robot)
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings())
    stuck = np.zeros(17)  # the robot does not move at all
    for _ in range(100):
        cmd = ctl.step(stuck)
    assert np.max(np.abs(cmd.joint_targets[5:14] - stuck[5:14])) <= 0.35 + 1e-12


def test_wheel_rule_base_fixed(robot):
    """The front-end wheel's axle does not move: its motor only cancels its link's pitch."""
    part = DeformingPart(robot, 3, 7)
    psi = np.zeros(17)
    dpsi = np.zeros(17)
    dpsi[5] = 0.2  # joint 6 pitches: link 7 rotates about the left axis
    sp = local_wheel_speeds(part, psi, dpsi)
    # Σ_base axis of a pitch joint is -y_base = world left: the link's pitch rate is +0.2
    np.testing.assert_allclose(sp[2], [-0.2, -0.2])
    # wheel 4 (two links behind) swings: its axle moves down/up, not along x
    assert np.allclose(sp[3], -0.2, atol=1e-12)
    # a pure translation along the body is rolling: check by pulling with yaw-free motion
    assert np.all(sp[:2] == 0)


def test_bad_measurement(robot):
    ctl = SnakeController(robot)
    with pytest.raises(SnakeshapeError, match="measured_psi"):
        ctl.step(np.full(17, np.nan))


def test_joint_commands_respect_the_servo_speed_limit(robot):
    """Whatever the operator asks, no joint command moves faster than the servo limit."""
    ctl = SnakeController(robot, dt=0.05)
    prev = ctl.psi_cmd.copy()
    step_max = robot.joint_speed_limit * 0.05
    for k in range(200):  # a head curvature flipping sign at the limit every period
        ky = (-1) ** k * robot.max_yaw_curvature
        cmd = ctl.step(ctl.psi_cmd, 0.5, ky, 0.0)
        assert np.max(np.abs(cmd.joint_targets - prev)) <= step_max + 1e-12
        prev = cmd.joint_targets
    assert ctl.rate_limited_count > 0
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=None))
    jumpy = ctl.psi_cmd + 0.3  # a measurement far from the command pulls the band
    for _ in range(20):
        cmd = ctl.step(np.clip(jumpy, -robot.joint_limits, robot.joint_limits))
        assert np.max(np.abs(cmd.joint_targets - prev)) <= step_max + 1e-12
        prev = cmd.joint_targets


def test_wheel_commands_respect_the_wheel_speed_limit():
    """No wheel command exceeds wheel_speed_limit: in local mode the period's whole
    motion is slowed (joint step and wheels by one factor, so the wheels keep pace with
    the joints); in shape shift the wheels are scaled. Both are counted."""
    from dataclasses import replace

    fast = RobotParams()  # 10 rad/s: 0.3 m/s straight is 6 rad/s
    slow = replace(fast, wheel_speed_limit=0.5)
    ctl = SnakeController(slow, dt=0.05)
    s0 = ctl.shape_shift.s_head
    for _ in range(20):  # shape shift at 0.3 m/s asks 6 rad/s of every wheel
        cmd = ctl.step(ctl.psi_cmd, 0.3)
        assert np.max(np.abs(cmd.wheel_speeds)) <= slow.wheel_speed_limit + 1e-12
    assert ctl.wheel_limited_count == 20
    # straight, every wheel rolls at v_c / r_w: the head was slowed to limit · r_w
    v = slow.wheel_speed_limit * slow.wheel_radius
    assert ctl.shape_shift.s_head - s0 == pytest.approx(20 * 0.05 * v, rel=1e-9)
    fast_ctl = SnakeController(fast, dt=0.05)  # within the limit nothing is slowed
    for _ in range(5):
        fast_ctl.step(fast_ctl.psi_cmd, 0.3)
    assert fast_ctl.wheel_limited_count == 0

    def local_run(r: RobotParams) -> tuple[list, int]:  # the same plan, ideal servos
        c = SnakeController(r, dt=0.05)
        c.start_local(DeformingPart(r, 3, 7), LocalSettings(switch_back_after=None))
        out = []
        for _ in range(40):
            before = c.psi_cmd.copy()
            cmd = c.step(c.psi_cmd)
            out.append((cmd.joint_targets - before, cmd.wheel_speeds))
        return out, c.wheel_limited_count

    f, n_f = local_run(fast)
    first = float(np.max(np.abs(f[0][1])))
    slow = replace(fast, wheel_speed_limit=0.5 * first)
    s, n_s = local_run(slow)
    assert n_f == 0 and n_s > 0
    assert max(float(np.max(np.abs(w))) for _, w in s) <= slow.wheel_speed_limit + 1e-12
    # the first period: joint step and wheels are the fast robot's times one factor
    np.testing.assert_allclose(s[0][0], 0.5 * f[0][0], atol=1e-12)
    np.testing.assert_allclose(s[0][1], 0.5 * f[0][1], atol=1e-12)


def test_local_time_is_counted_in_periods(robot):
    """t_local = k·dt from a step count: 100 periods of 0.05 s are exactly 5 s (a running
    float sum gives 4.99999999999999, short of T/2 = 5 for T = 10)."""
    ctl = SnakeController(robot, dt=0.05)
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=None))
    for k in range(1, 101):
        cmd = ctl.step(ctl.psi_cmd)
        assert cmd.t_local == k * 0.05 == ctl.t_local
    assert ctl.t_local == 5.0 and ctl.k_local == 100
    ctl.resume_shape_shift()
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=None))
    assert ctl.t_local == 0.0


def _bent_local(robot, part, settings, backend):
    """A controller in local mode from a bent shape, its local law on ``backend``."""
    from snakeshape.control.local_control import LocalController

    rng = np.random.default_rng(3)
    q = rng.uniform(-0.3, 0.3, robot.n_joints)
    ctl = SnakeController.from_joint_angles(robot, q, 0.05)
    ctl.start_local(part, settings)
    ctl.local = LocalController(part, settings, ctl.psi_cmd[part.joint_slice], backend)
    return ctl


@pytest.mark.parametrize("wheels", [(3, 7), (1, 4), (5, 8), (5, 9)])
def test_rollout_equals_stepping(robot, wheels):
    """rollout_local commands what as many step(psi_cmd) calls command, on either backend,
    and leaves the controller where they leave it."""
    from snakeshape.control import kernels

    part = DeformingPart(robot, *wheels)
    settings = LocalSettings(target_point=(0.25, 0.05, 0.3), switch_back_after=None)
    backends = ["numpy"] + (["numba"] if kernels.AVAILABLE else [])
    for backend in backends:
        ref = _bent_local(robot, part, settings, backend)
        psi = [ref.psi_cmd.copy()]
        d_c, heights = [], []
        for _ in range(120):
            cmd = ref.step(ref.psi_cmd)
            psi.append(cmd.joint_targets)
            d_c.append(cmd.local.d_c)
            heights.append(cmd.local.state.r[part.middle_index, 2])
        ctl = _bent_local(robot, part, settings, backend)
        ro = ctl.rollout_local(120)
        np.testing.assert_allclose(ro.psi, np.array(psi), atol=1e-12)
        np.testing.assert_allclose(ro.d_c, d_c, atol=1e-12)
        np.testing.assert_allclose(ro.middle_height[:-1], heights, atol=1e-12)
        assert np.all(np.abs(ro.psi) <= robot.joint_limits)
        assert ctl.k_local == ref.k_local == 120
        assert ctl.rate_limited_count == ref.rate_limited_count
        np.testing.assert_allclose(ctl.psi_cmd, ref.psi_cmd, atol=1e-12)
        nxt = ctl.step(ctl.psi_cmd).joint_targets  # and it goes on from there
        np.testing.assert_allclose(nxt, ref.step(ref.psi_cmd).joint_targets, atol=1e-12)


def test_rollout_refuses_outside_local_mode_and_across_a_switch_back(robot):
    ctl = SnakeController(robot, dt=0.05)
    with pytest.raises(SnakeshapeError, match="local mode"):
        ctl.rollout_local(10)
    ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=2.0))
    with pytest.raises(SnakeshapeError, match="switch back"):
        ctl.rollout_local(40)
    with pytest.raises(SnakeshapeError, match="steps"):
        ctl.rollout_local(0)
    assert ctl.rollout_local(39).psi.shape == (40, robot.n_joints)
