import numpy as np
import pytest

from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalController, LocalSettings
from snakeshape.control.trajectory import TargetTrajectory
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams
from snakeshape.kinematics.so3 import exp_so3, log_so3


def _psi_c():
    """docs/method.md §7's bump on joints 6-14: ψ8, ψ10, ψ12 = 0.25, -0.5, 0.25; ψ7, ψ11 = ±0.05."""
    q = np.zeros(9)
    q[[2, 4, 6]] = [0.25, -0.5, 0.25]
    q[[1, 5]] = [0.05, -0.05]
    return q


def test_position_error_follows_eq11(robot):
    """With J full rank and k_v = 0, e_p(t) = e_p(0) exp(-K t) (Eq. 11)."""
    fast = RobotParams(joint_speed_limit=100.0)
    part = DeformingPart(fast, 3, 7)
    q0 = _psi_c()
    ctl = LocalController(part, LocalSettings(k_v=0.0, gain=2.0), q0)
    q = q0 + np.array([0.0, 0.03, -0.02, 0.02, 0.01, -0.03, 0.02, 0.01, 0.0])
    dt, K = 1e-3, 2.0
    e0 = ctl.step(q, 0.0).error
    ts = np.arange(0, 1.0, dt)
    errs = []
    for t in ts:
        s = ctl.step(q, t)
        errs.append(s.error)
        q = q + dt * s.u
    errs = np.array(errs)
    expected = e0[None, :3] * np.exp(-K * ts)[:, None]
    # Euler at 1 ms: the decay matches to 1 % of the initial error
    assert np.max(np.abs(errs[:, :3] - expected)) < 0.01 * np.linalg.norm(e0[:3])
    # the orientation error decays as well
    assert np.linalg.norm(errs[-1, 3:]) < np.exp(-K * 0.99) * np.linalg.norm(e0[3:]) * 1.05


def test_null_space_motion_does_not_increase_v(robot):
    """u_ctrl ≈ 0 (target held, no error): V is non-increasing (Eq. 23)."""
    part = DeformingPart(robot, 3, 7)
    q = _psi_c()
    ctl = LocalController(part, LocalSettings(T=1e9, gain=10.0), q)
    V = []
    for k in range(400):
        s = ctl.step(q, k * 0.01)
        V.append(s.V)
        q = q + 0.01 * s.u
    V = np.array(V)
    assert V[-1] < 0.9 * V[0]
    assert np.all(np.diff(V) <= 1e-9 * V[0])


def test_straight_start_is_finite_and_continuous(robot):
    part = DeformingPart(robot, 3, 7)
    q = np.zeros(9)
    ctl = LocalController(part, LocalSettings(), q)
    prev = None
    for k in range(200):
        s = ctl.step(q, k * 0.05)
        assert np.all(np.isfinite(s.u))
        assert np.max(np.abs(s.u)) <= robot.joint_speed_limit + 1e-12
        if prev is not None:
            assert np.max(np.abs(s.u - prev)) < 0.5
        prev = s.u
        q = q + 0.05 * s.u
    assert s.damping >= 0.0


def test_speed_limit_scales_command(robot):
    slow = RobotParams(joint_speed_limit=0.05)
    part = DeformingPart(slow, 3, 7)
    q = _psi_c()
    ctl = LocalController(part, LocalSettings(target_point=(0.3, 0.2, 0.4)), q)
    s = ctl.step(q + 0.1, 0.0)
    assert np.max(np.abs(s.u)) == pytest.approx(0.05)
    assert s.speed_scale < 1.0


def test_trajectory_endpoints(robot):
    from snakeshape.kinematics.deforming import part_state

    part = DeformingPart(robot, 3, 7)
    st = part_state(part, _psi_c())
    tr = TargetTrajectory(st, 10.0)
    np.testing.assert_allclose(tr.at(0.0).p, st.r[-1])
    np.testing.assert_allclose(tr.at(5.0).p, st.r[-2])
    np.testing.assert_allclose(tr.at(10.0).p, st.r[-3])
    np.testing.assert_allclose(tr.at(12.0).p, st.r[-3])
    np.testing.assert_allclose(tr.at(10.0).R, st.frames[-3], atol=1e-12)
    # ω_d is the derivative of R_d
    h = 1e-6
    w = log_so3(tr.at(3.0 + h).R @ tr.at(3.0 - h).R.T) / (2 * h)
    np.testing.assert_allclose(w, tr.at(3.0).omega, atol=1e-8)
    v = (tr.at(7.0 + h).p - tr.at(7.0 - h).p) / (2 * h)
    np.testing.assert_allclose(v, tr.at(7.0).v, atol=1e-8)
    assert np.allclose(exp_so3(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize(
    "kw, needle",
    [
        ({"k_v": 1.0}, "k_v"),
        ({"gain": -1.0}, "gain"),
        ({"gain": (1.0, 2.0)}, "gain"),
        ({"T": 0.0}, "T"),
        ({"target_point": (0.0, float("nan"), 0.0)}, "target_point"),
        ({"target_point": (1.0, 2.0)}, "target_point"),
        ({"weights": EvaluationWeights(a2=1.0), "safety_band": -1.0}, "safety_band"),
    ],
)
def test_bad_settings(kw, needle):
    with pytest.raises(SnakeshapeError, match=needle):
        LocalSettings(**kw)


def test_extra_targets_gradient_and_descent(robot):
    """Two target points: V3 is the sum of squared distances and η its exact gradient."""
    part = DeformingPart(robot, 2, 8)  # joints 4..16
    q = np.zeros(part.n_c)
    q[[2, 6, 10]] = [0.2, -0.4, 0.2]
    s = LocalSettings(
        target_point=(0.3, 0.0, 0.2),
        extra_targets=((8, (0.15, 0.0, 0.15)),),
        weights=EvaluationWeights(a1=0.0, a2=0.0, a3=1.0),
        k_v=-1.0,
        T=1e9,
    )
    ctl = LocalController(part, s, q)
    from snakeshape.kinematics.deforming import part_state

    def V(x):
        st = part_state(part, x)
        return np.sum((st.r[part.middle_index] - [0.3, 0, 0.2]) ** 2) + np.sum(
            (st.r[8 - part.first_joint] - [0.15, 0, 0.15]) ** 2
        )

    step = ctl.step(q, 0.0)
    assert pytest.approx(V(q)) == step.V3
    # u_evl = k_v (I - J†J) η with η = ∇V: check η against finite differences
    h = 1e-6
    fd = np.array([(V(q + h * e) - V(q - h * e)) / (2 * h) for e in np.eye(part.n_c)])
    G = np.linalg.pinv(step.state.J)
    expected = s.k_v * (fd - G @ (step.state.J @ fd))
    np.testing.assert_allclose(step.u_evl, expected, atol=1e-6)
    with pytest.raises(SnakeshapeError, match="extra target joint"):
        LocalController(part, LocalSettings(extra_targets=((2, (0, 0, 0.1)),)), q)


def test_trajectory_breakpoints_take_the_next_segment(robot):
    """A time a round-off short of T/2 or T already feeds the next segment forward."""
    from snakeshape.kinematics.deforming import part_state

    st = part_state(DeformingPart(robot, 3, 7), _psi_c())
    tr = TargetTrajectory(st, 10.0)
    summed = sum([0.05] * 100)  # 4.99999999999999
    assert summed < 5.0
    np.testing.assert_array_equal(tr.at(summed).v, tr.at(5.0).v)
    np.testing.assert_allclose(tr.at(5.0).v, 2.0 * (st.r[-3] - st.r[-2]) / 10.0)
    end = sum([0.05] * 200) - 2e-14  # just short of T
    np.testing.assert_array_equal(tr.at(end).v, np.zeros(3))
    np.testing.assert_array_equal(tr.at(end).omega, np.zeros(3))
    assert np.any(tr.at(9.999).v != 0.0)  # a real time before T is not snapped


def test_damped_pinv_and_control_law(robot):
    """Undamped, G^T is J's pseudo-inverse and V2 = 1/det(J J^T); u_evl lies in J's null
    space (Eq. 8-9); at a straight (rank-4) part the damping is λ_max."""
    from snakeshape.control.local_control import control_law, damped_pinv
    from snakeshape.kinematics.deforming import part_state

    part = DeformingPart(robot, 3, 7)
    J = part_state(part, _psi_c()).J
    pv = damped_pinv(J, 0.02, 0.05)
    assert pv.damping == 0.0 and pv.sigma_min > 0.02
    np.testing.assert_allclose(pv.G.T, np.linalg.pinv(J), atol=1e-10)
    assert pytest.approx(1.0 / np.linalg.det(J @ J.T), rel=1e-9) == pv.V2
    assert pv.V2_damped == pytest.approx(pv.V2, rel=1e-12)
    rng = np.random.default_rng(3)
    nu, eta = rng.standard_normal(6), rng.standard_normal(9)
    law = control_law(pv.G, J, nu, eta, -4.0, 100.0)
    np.testing.assert_allclose(J @ law.u_evl, 0.0, atol=1e-10)
    np.testing.assert_allclose(J @ law.u_ctrl, nu, atol=1e-10)
    assert law.speed_scale == 1.0 and law.peak == pytest.approx(np.max(np.abs(law.u)))
    straight = damped_pinv(part_state(part, np.zeros(9)).J, 0.02, 0.05)
    assert straight.damping == pytest.approx(0.05) and np.all(np.isfinite(straight.G))
