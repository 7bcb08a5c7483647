"""The compiled backend computes what the numpy backend computes."""

import numpy as np
import pytest

from snakeshape.control import kernels as _kernels
from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalController, LocalSettings
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")

CASES = [
    ((3, 7), LocalSettings()),
    ((2, 8), LocalSettings(weights=EvaluationWeights(1.5, 1e-3, 2.0), T=5.0)),
    ((1, 5), LocalSettings(extra_targets=((5, (0.1, 0.02, 0.2)),), gain=(5, 6, 7, 8, 9, 10))),
]


@pytest.mark.parametrize("ab, settings", CASES)
def test_backends_agree(robot, ab, settings):
    part = DeformingPart(robot, *ab)
    rng = np.random.default_rng(sum(ab))
    q0 = rng.uniform(-0.4, 0.4, part.n_c)
    a = LocalController(part, settings, q0, backend="numpy")
    b = LocalController(part, settings, q0, backend="numba")
    assert b.backend == "numba"
    configs = [q0 + 0.1 * rng.standard_normal(part.n_c) for _ in range(6)] + [np.zeros(part.n_c)]
    for k, q in enumerate(configs):
        t = 2.0 * k
        x, y = a.step(q, t), b.step(q, t)
        np.testing.assert_allclose(y.u, x.u, atol=1e-10)
        np.testing.assert_allclose(y.u_evl, x.u_evl, atol=1e-10)
        np.testing.assert_allclose(y.error, x.error, atol=1e-12)
        np.testing.assert_allclose(y.state.J, x.state.J, atol=1e-13)
        np.testing.assert_allclose(y.state.frames, x.state.frames, atol=1e-13)
        for f in ("V", "V1", "V3", "d_c", "sigma_min", "damping", "speed_scale"):
            assert getattr(y, f) == pytest.approx(getattr(x, f), rel=1e-9, abs=1e-12), f
        assert pytest.approx(x.V2, rel=1e-8) == y.V2


def test_speed_limit_in_kernel():
    slow = RobotParams(joint_speed_limit=0.05)
    part = DeformingPart(slow, 3, 7)
    c = LocalController(part, LocalSettings(target_point=(0.3, 0.2, 0.4)), np.zeros(9), "numba")
    s = c.step(np.full(9, 0.1), 0.0)
    assert np.max(np.abs(s.u)) == pytest.approx(0.05) and s.speed_scale < 1


def test_bad_backend(robot):
    with pytest.raises(SnakeshapeError, match="backend"):
        LocalController(DeformingPart(robot, 3, 7), LocalSettings(), np.zeros(9), "fortran")
