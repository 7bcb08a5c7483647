"""The compiled backend computes what the numpy backend computes, stage by stage."""

import numpy as np
import pytest

from snakeshape.control import kernels as _kernels
from snakeshape.control.evaluation import EvaluationWeights, evaluate
from snakeshape.control.local_control import (
    LocalController,
    LocalSettings,
    control_law,
    damped_pinv,
    pose_error,
)
from snakeshape.control.trajectory import TargetTrajectory
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, part_state
from snakeshape.kinematics.robot import RobotParams

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")

TOL = 1e-10
CASES = [
    ((3, 7), LocalSettings()),
    ((2, 8), LocalSettings(weights=EvaluationWeights(1.5, 1e-3, 2.0), T=5.0)),
    ((1, 5), LocalSettings(extra_targets=((5, (0.1, 0.02, 0.2)),), gain=(5, 6, 7, 8, 9, 10))),
    ((5, 9), LocalSettings(target_point=(0.3, 0.0, 0.15))),  # a tail part
]


def _configs(part, seed):
    """Bent, random and straight (singular, damped) configurations."""
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-0.4, 0.4, part.n_c)
    return q0, [q0 + 0.1 * rng.standard_normal(part.n_c) for _ in range(5)] + [
        np.zeros(part.n_c),
        rng.choice([-1.0, 1.0], part.n_c) * rng.uniform(0.55, 0.8, part.n_c),  # V1 active
    ]


def _kernel_inputs(part, settings, q0):
    ctl = LocalController(part, settings, q0, backend="numba")
    return (ctl, *ctl.kernel_inputs)


@pytest.mark.parametrize("ab, settings", CASES)
def test_backends_agree(robot, ab, settings):
    part = DeformingPart(robot, *ab)
    q0, configs = _configs(part, sum(ab))
    a = LocalController(part, settings, q0, backend="numpy")
    b = LocalController(part, settings, q0, backend="numba")
    assert b.backend == "numba"
    for k, q in enumerate(configs):
        t = 2.0 * k
        x, y = a.step(q, t), b.step(q, t)
        np.testing.assert_allclose(y.u, x.u, atol=TOL)
        np.testing.assert_allclose(y.u_ctrl, x.u_ctrl, atol=TOL)
        np.testing.assert_allclose(y.u_evl, x.u_evl, atol=TOL)
        np.testing.assert_allclose(y.error, x.error, atol=1e-12)
        for f in ("r", "axes", "frames", "p", "R", "J"):
            np.testing.assert_allclose(getattr(y.state, f), getattr(x.state, f), atol=1e-13)
        for f in ("V", "V1", "V3", "d_c", "sigma_min", "damping", "speed_scale"):
            assert getattr(y, f) == pytest.approx(getattr(x, f), rel=1e-9, abs=1e-12), f
        assert pytest.approx(x.V2, rel=1e-8) == y.V2


@pytest.mark.parametrize("ab", [(3, 7), (2, 8), (1, 5), (5, 9), (2, 9)])
def test_chain_and_jacobian_match_part_state(robot, ab):
    part = DeformingPart(robot, *ab)
    for q in _configs(part, 1)[1]:
        st = part_state(part, q)
        ch = _kernels.chain(q, robot.link_length, float(part.tail))
        for f in ("r", "axes", "frames", "p", "R"):
            np.testing.assert_allclose(getattr(ch, f), getattr(st, f), atol=TOL, err_msg=f)
        np.testing.assert_allclose(_kernels.jacobian(ch), st.J, atol=TOL)


@pytest.mark.parametrize("T", [2.5, 5.0, 10.0])
def test_target_matches_trajectory(robot, T):
    part = DeformingPart(robot, 3, 7)
    q0, _ = _configs(part, 2)
    tr = TargetTrajectory(part_state(part, q0), T)
    rec = _kernels.make_trajectory(tr)
    times = [0.0, 0.3 * T, 0.5 * T, sum([0.05] * int(round(T / 0.1))), 0.7 * T, T, 1.2 * T]
    for t in [*times, sum([0.05] * int(round(T / 0.05)))]:
        a, b = tr.at(t), _kernels.target_at(rec, t)
        for f in ("p", "R", "v", "omega"):
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), atol=TOL, err_msg=f"{f} {t}")


@pytest.mark.parametrize("ab, settings", CASES)
def test_pose_error_and_pinv_match_numpy(robot, ab, settings):
    part = DeformingPart(robot, *ab)
    q0, configs = _configs(part, 3)
    ctl = LocalController(part, settings, q0, backend="numpy")
    for k, q in enumerate(configs):
        t = 1.5 * k
        st, ch = part_state(part, q), _kernels.chain(q, robot.link_length, float(part.tail))
        e, nu = pose_error(st, ctl.trajectory.at(t), settings.K)
        rec = _kernels.make_trajectory(ctl.trajectory)
        ke = _kernels.pose_error(ch, _kernels.target_at(rec, t), settings.K)
        np.testing.assert_allclose(ke.e, e, atol=TOL)
        np.testing.assert_allclose(ke.nu, nu, atol=TOL)
        a = damped_pinv(st.J, settings.sigma_eps, settings.damping_max)
        b = _kernels.damped_pinv(st.J, settings.sigma_eps, settings.damping_max)
        np.testing.assert_allclose(b.G, a.G, atol=TOL)
        assert b.sigma_min == pytest.approx(a.sigma_min, abs=TOL)
        assert b.damping == pytest.approx(a.damping, abs=TOL)
        assert pytest.approx(a.V2, rel=1e-8) == b.V2
        assert b.V2_damped == pytest.approx(a.V2_damped, rel=1e-8)
    straight = damped_pinv(part_state(part, np.zeros(part.n_c)).J, 0.02, 0.05)
    assert straight.damping > 0.0 and np.inf == straight.V2


@pytest.mark.parametrize("ab, settings", CASES)
def test_evaluation_matches_evaluate(robot, ab, settings):
    part = DeformingPart(robot, *ab)
    q0, configs = _configs(part, 4)
    w = EvaluationWeights(1.5, 1e-3, 2.0) if settings.weights.a2 == 0 else settings.weights
    s = LocalSettings(**{**settings.__dict__, "weights": w})
    ctl, params, _, targets = _kernel_inputs(part, s, q0)
    for q in configs:
        st, ch = part_state(part, q), _kernels.chain(q, robot.link_length, float(part.tail))
        pv = damped_pinv(st.J, s.sigma_eps, s.damping_max)
        a = evaluate(st, q, part.middle_index, s.target_point, w, extra_targets=ctl.extra_targets,
                     pinv=(pv.G, pv.V2, pv.V2_damped))  # fmt: skip
        b = _kernels.evaluation(q, ch, st.J, _kernels.damped_pinv(st.J, s.sigma_eps,
                                s.damping_max), params, targets)  # fmt: skip
        for f in ("grad", "grad_V1", "grad_V3"):
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), atol=TOL, err_msg=f)
        # ∇V2 scales with V2 (~1e3-1e6 here): 1e-10 relative to its size
        scale = max(1.0, float(np.max(np.abs(a.grad_V2))))
        np.testing.assert_allclose(b.grad_V2, a.grad_V2, atol=TOL * scale)
        for f in ("V", "V1", "V3", "d_c"):
            assert getattr(b, f) == pytest.approx(getattr(a, f), rel=1e-10, abs=TOL), f
        assert pytest.approx(a.V2, rel=1e-8) == b.V2


def test_evaluation_gradient_matches_finite_differences(robot):
    """η of the compiled stage against central differences of its own V (h = 1e-6)."""
    part = DeformingPart(robot, 3, 7)
    s = LocalSettings(weights=EvaluationWeights(1.5, 1e-3, 2.0), sigma_eps=1e-9,
                      extra_targets=((8, (0.3, 0.1, 0.1)),))  # fmt: skip
    q0, configs = _configs(part, 5)
    _, params, _, targets = _kernel_inputs(part, s, q0)

    def V_and_grad(q):
        ch = _kernels.chain(q, robot.link_length)
        J = _kernels.jacobian(ch)
        ev = _kernels.evaluation(q, ch, J, _kernels.damped_pinv(J, 1e-9, 0.0), params, targets)
        return ev.V, ev.grad

    h = 1e-6
    for q in configs[:3] + configs[-1:]:
        _, g = V_and_grad(q)
        fd = np.array([(V_and_grad(q + h * e)[0] - V_and_grad(q - h * e)[0]) / (2 * h)
                       for e in np.eye(part.n_c)])  # fmt: skip
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(fd)))


def test_control_law_matches_numpy():
    rng = np.random.default_rng(7)
    for limit in (100.0, 0.05):
        G, J = rng.standard_normal((6, 9)), rng.standard_normal((6, 9))
        nu, eta = rng.standard_normal(6), rng.standard_normal(9)
        a = control_law(G, J, nu, eta, -4.0, limit)
        b = _kernels.control_law(G, J, nu, eta, -4.0, limit)
        for f in ("u", "u_ctrl", "u_evl"):
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), atol=TOL, err_msg=f)
        assert (b.speed_scale, b.peak) == pytest.approx((a.speed_scale, a.peak), rel=1e-12)
    assert a.speed_scale < 1.0 and np.max(np.abs(a.u)) == pytest.approx(0.05)


def test_inputs_are_structured_arrays(robot):
    part = DeformingPart(robot, 1, 5)
    s = CASES[2][1]
    _, params, traj, targets = _kernel_inputs(part, s, np.zeros(part.n_c))
    assert params.dtype == _kernels.PARAMS_DTYPE and params.shape == (1,)
    np.testing.assert_array_equal(params["K"][0], s.K)
    assert traj.dtype == _kernels.TRAJECTORY_DTYPE and traj["T"][0] == s.T
    assert targets.dtype == _kernels.TARGETS_DTYPE
    assert list(targets["index"]) == [part.middle_index, 5 - part.first_joint]
    np.testing.assert_array_equal(targets["point"][1], (0.1, 0.02, 0.2))


def test_speed_limit_in_kernel():
    slow = RobotParams(joint_speed_limit=0.05)
    part = DeformingPart(slow, 3, 7)
    c = LocalController(part, LocalSettings(target_point=(0.3, 0.2, 0.4)), np.zeros(9), "numba")
    s = c.step(np.full(9, 0.1), 0.0)
    assert np.max(np.abs(s.u)) == pytest.approx(0.05) and s.speed_scale < 1


def test_bad_backend(robot):
    with pytest.raises(SnakeshapeError, match="backend"):
        LocalController(DeformingPart(robot, 3, 7), LocalSettings(), np.zeros(9), "fortran")
