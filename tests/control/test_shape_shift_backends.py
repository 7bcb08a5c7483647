"""The compiled shape shift step gives the numpy step's command, saturation included."""

import numpy as np
import pytest

from snakeshape.control import kernels
from snakeshape.control.shape_shift import ShapeShift
from snakeshape.errors import SnakeshapeError

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")


@pytest.mark.parametrize("kind", ["random", "saturating", "backward"])
def test_backends_agree(robot, kind):
    a = ShapeShift(robot, dt=0.05, backend="numpy")
    b = ShapeShift(robot, dt=0.05, backend="numba")
    rng = np.random.default_rng(len(kind))
    for k in range(400):
        if kind == "random":
            cmd = (rng.uniform(-0.1, 0.2), rng.uniform(-8, 8), rng.uniform(-12, 12), 0.3)
        elif kind == "saturating":  # beyond ψ_lim / 2l in both planes: joints clip
            cmd = (0.1, 9.0, -14.0, 0.0)
        else:  # forward, then back over the stored curve and past its start
            cmd = (0.1 if k < 150 else -0.15, 3.0 * np.sin(0.05 * k), 2.0, 0.0)
        ca, cb = a.step(*cmd), b.step(*cmd)
        np.testing.assert_allclose(cb.joint_targets, ca.joint_targets, atol=1e-12)
        np.testing.assert_allclose(cb.wheel_speeds, ca.wheel_speeds, atol=1e-12)
        np.testing.assert_array_equal(cb.saturated, ca.saturated)
    assert a.saturation_count == b.saturation_count
    if kind == "saturating":
        assert a.saturation_count > 0


def test_bad_backend(robot):
    with pytest.raises(SnakeshapeError, match="backend"):
        ShapeShift(robot, backend="gpu")
