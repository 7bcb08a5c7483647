"""Local body shape control of several parts at once (docs/method.md §4c)."""

from __future__ import annotations

import numpy as np
import pytest

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalController, LocalSettings
from snakeshape.control.multi_part import (
    ChainLayout,
    MultiLocalController,
    check_parts,
    multi_evaluation,
    v3_multi_and_grad,
    world_targets,
)
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, chain_kinematics, part_state
from snakeshape.kinematics.robot import RobotParams

ROBOT = RobotParams()
P1, P2 = DeformingPart(ROBOT, 1, 4), DeformingPart(ROBOT, 5, 8)


def _fd(f, x: np.ndarray, idx: np.ndarray, h: float = 1e-6) -> np.ndarray:
    out = np.empty(idx.size)
    for i, k in enumerate(idx):
        a, b = x.copy(), x.copy()
        a[k] += h
        b[k] -= h
        out[i] = (f(a) - f(b)) / (2 * h)
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("a2", [0.0, 0.5])
def test_gradient_of_the_multi_part_evaluation_matches_finite_differences(seed, a2):
    rng = np.random.default_rng(seed)
    psi = rng.uniform(-0.6, 0.6, ROBOT.n_joints)
    targets = world_targets([P1, P2], psi, [(0.2, 0.01, 0.15), (0.1, -0.02, 0.2)])
    w = EvaluationWeights(a1=1.5, a2=a2, a3=2.0, psi_th=0.2)
    _, g = multi_evaluation([P1, P2], psi, targets, w)
    fd = _fd(
        lambda q: multi_evaluation([P1, P2], q, targets, w)[0], psi, ChainLayout([P1, P2]).deforming
    )
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * max(1.0, float(np.max(np.abs(fd)))))


def test_v3_gradient_covers_the_joints_between_parts():
    # the chain gradient also has entries for the following joints (not controlled): the
    # middle joint of a rear part moves when a joint between parts turns
    rng = np.random.default_rng(7)
    psi = rng.uniform(-0.5, 0.5, ROBOT.n_joints)
    lay = ChainLayout([P1, P2])
    targets = np.array([[0.1, 0.0, 0.2], [0.5, 0.1, 0.1]])

    def v3(q):
        r, axes, _ = chain_kinematics(q[lay.start : lay.stop], True, ROBOT.link_length)
        return v3_multi_and_grad(r, axes, lay.middles, targets)[0]

    r, axes, _ = chain_kinematics(psi[lay.start : lay.stop], True, ROBOT.link_length)
    _, _, g = v3_multi_and_grad(r, axes, lay.middles, targets)
    fd = _fd(v3, psi, np.arange(lay.start, lay.stop))
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-8)
    between = P1.last_joint  # 0-based index of the joint after part 1: joint 2b_1 + 1
    assert abs(g[between - lay.start]) > 1e-3


def test_world_targets_place_each_part_base_on_the_chain():
    rng = np.random.default_rng(3)
    psi = rng.uniform(-0.5, 0.5, ROBOT.n_joints)
    # part 2's own joints, seen through the first part's chain, are part_state's in its base
    lay = ChainLayout([P1, P2])
    r, _, frames = chain_kinematics(psi[lay.start : lay.stop], True, ROBOT.link_length)
    off = lay.offsets[1]
    st = part_state(P2, psi[P2.joint_slice])
    B, o = frames[off - 1], r[off]
    np.testing.assert_allclose(o + st.r @ B.T, r[off : off + P2.n_c], atol=1e-12)
    w = world_targets([P1, P2], psi, [(0.1, 0.0, 0.1), tuple(st.r[3])])
    np.testing.assert_allclose(w[1], r[off + 3], atol=1e-12)
    np.testing.assert_allclose(w[0], (0.1, 0.0, 0.1), atol=1e-15)


def test_one_part_is_the_single_part_law():
    rng = np.random.default_rng(1)
    psi = rng.uniform(-0.4, 0.4, ROBOT.n_joints)
    part = DeformingPart(ROBOT, 3, 7)
    s = LocalSettings(target_point=(0.25, 0.0, 0.2), weights=EvaluationWeights(a2=0.1))
    single = LocalController(part, s, psi[part.joint_slice], backend="numpy")
    multi = MultiLocalController([part], [s.target_point], s, psi)
    for t in (0.0, 2.5, 7.0, 12.0):
        q = psi + 0.05 * np.sin(t + np.arange(psi.size))
        a, b = single.step(q[part.joint_slice], t), multi.step(q, t)
        np.testing.assert_allclose(b.u, a.u, rtol=1e-9, atol=1e-12)
        assert b.d_c == pytest.approx(a.d_c, rel=1e-12)
    # and the controller's one-part call is start_local
    c1, c2 = (
        SnakeController.from_joint_angles(ROBOT, psi),
        SnakeController.from_joint_angles(ROBOT, psi),
    )
    c1.start_local(part, s)
    c2.start_local_parts([part], [s.target_point], s)
    for _ in range(20):
        np.testing.assert_array_equal(
            c1.step(c1.psi_cmd).joint_targets, c2.step(c2.psi_cmd).joint_targets
        )


def _two_part_run(psi0: np.ndarray, targets, steps: int):
    ctl = SnakeController.from_joint_angles(ROBOT, psi0)
    s = LocalSettings(switch_back_after=None)
    start = ctl.psi_cmd.copy()
    ctl.start_local_parts([P1, P2], targets, s)
    out = [ctl.step(ctl.psi_cmd) for _ in range(steps)]
    return ctl, start, out


def test_two_parts_reach_their_targets_and_the_rest_follows():
    psi0 = np.zeros(ROBOT.n_joints)
    psi0[[0, 8, 16]] = (0.2, -0.15, 0.1)  # a bent start: the followers have something to follow
    # part 2 slides 2l toward the head with part 1's contraction: a target above its base
    # now lies above the middle of its shortened chord then
    targets = [(0.18, 0.0, 0.15), (0.0, 0.0, 0.15)]
    ctl, start, out = _two_part_run(psi0, targets, 400)
    last = out[-1].local
    assert last is not None and ctl.mode == Mode.LOCAL
    assert np.max(np.abs(last.error[[0, 1, 2, 6, 7, 8]])) < 2e-3  # both control points
    assert max(last.d_c_parts) < 0.04  # both middle joints at their targets
    q = ctl.psi_cmd
    # the joint between the parts took its neighbour's angle two joints ahead (one shift)
    assert q[8] == pytest.approx(start[6], abs=1e-6)
    # the leading part held
    np.testing.assert_array_equal(q[:1], start[:1])
    # limits held and every command finite throughout
    for c in out:
        assert np.all(np.isfinite(c.joint_targets)) and np.all(np.isfinite(c.wheel_speeds))
        assert np.all(np.abs(c.joint_targets) <= ROBOT.joint_limits + 1e-12)
    # Eq. 17 rebuilds the whole curve: the next shape shift command is the last one
    ctl.resume_shape_shift()
    np.testing.assert_allclose(ctl.step(q, v_c=0.0).joint_targets, q, atol=1e-9)


def test_trailing_joints_shift_by_every_part_ahead():
    robot = RobotParams(n_wheels=12)
    a, b = DeformingPart(robot, 1, 4), DeformingPart(robot, 5, 8)
    rng = np.random.default_rng(5)
    psi0 = rng.uniform(-0.2, 0.2, robot.n_joints)
    ctl = SnakeController.from_joint_angles(robot, psi0)
    start = ctl.psi_cmd.copy()
    ctl.start_local_parts(
        [a, b], [(0.18, 0, 0.15), (0.0, 0, 0.15)], LocalSettings(switch_back_after=None)
    )
    for _ in range(int(round(10.0 / ctl.dt))):  # T: the shifts are complete
        ctl.step(ctl.psi_cmd)
    q = ctl.psi_cmd
    behind = np.arange(b.last_joint + 4, robot.n_joints)  # far enough behind to need 4 joints
    np.testing.assert_allclose(q[behind], start[behind - 4], atol=1e-6)


def test_limits_hold_for_random_starts_and_targets():
    rng = np.random.default_rng(11)
    for _ in range(6):
        psi0 = rng.uniform(-1.0, 1.0, ROBOT.n_joints)
        targets = [tuple(rng.uniform((-0.2, -0.2, 0.0), (0.5, 0.2, 0.4))) for _ in range(2)]
        _, _, out = _two_part_run(psi0, targets, 120)
        for c in out:
            assert np.all(np.isfinite(c.joint_targets))
            assert np.all(np.abs(c.joint_targets) <= ROBOT.joint_limits + 1e-12)


@pytest.mark.parametrize("a2", [0.0, 0.3])
def test_rollout_with_several_parts_equals_stepping(a2):
    # compiled (numba installed) or stepped, the rollout is what stepping commands
    rng = np.random.default_rng(3)
    psi0 = rng.uniform(-0.3, 0.3, ROBOT.n_joints)
    targets = [(0.18, 0.0, 0.15), (0.0, 0.0, 0.15)]
    s = LocalSettings(switch_back_after=None, weights=EvaluationWeights(a2=a2, psi_th=0.2))
    a = SnakeController.from_joint_angles(ROBOT, psi0)
    b = SnakeController.from_joint_angles(ROBOT, psi0)
    a.start_local_parts([P1, P2], targets, s)
    b.start_local_parts([P1, P2], targets, s)
    # with a2 > 0 the V2 gradient drives joints to the speed limit, where the largest joint
    # is picked and round-off decides between equals: compare the first periods only
    n = 50 if a2 == 0.0 else 10
    ro = a.rollout_local(n)
    for k in range(n):
        info = b.step(b.psi_cmd).local
        assert info is not None
        np.testing.assert_allclose(ro.psi[k + 1], b.psi_cmd, atol=1e-10)
        np.testing.assert_allclose(ro.error[k], info.error, atol=1e-10)
        np.testing.assert_allclose(ro.u[k], info.u, atol=1e-9)
        assert ro.d_c[k] == pytest.approx(info.d_c, abs=1e-10)
        assert ro.V2[k] == pytest.approx(info.V2, rel=1e-9)
    assert ro.error.shape == (n, 12) and ro.u.shape == (n, P1.n_c + P2.n_c)
    assert a.k_local == b.k_local == n


def test_bad_parts_and_targets_are_refused():
    with pytest.raises(SnakeshapeError, match="disjoint"):
        check_parts([P1, DeformingPart(ROBOT, 4, 7)])
    with pytest.raises(SnakeshapeError, match="disjoint"):
        check_parts([P2, P1])
    with pytest.raises(SnakeshapeError, match="different robots"):
        check_parts([P1, DeformingPart(RobotParams(n_wheels=12), 5, 8)])
    ctl = SnakeController(ROBOT)
    s = LocalSettings()
    with pytest.raises(SnakeshapeError, match="one target point per"):
        ctl.start_local_parts([P1, P2], [(0.1, 0, 0.1)], s)
    with pytest.raises(SnakeshapeError, match="finite"):
        ctl.start_local_parts([P1, P2], [(0.1, 0, 0.1), (0.1, float("nan"), 0.1)], s)
    with pytest.raises(SnakeshapeError, match="z must be ≥ 0"):
        ctl.start_local_parts([P1, P2], [(0.1, 0, 0.1), (0.1, 0, -0.1)], s)
    assert ctl.mode == Mode.SHAPE_SHIFT
