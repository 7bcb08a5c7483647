"""The compiled support margins equal static_stability's, shape by shape."""

import numpy as np
import pytest

from snakeshape.autonomy import support_kernel
from snakeshape.autonomy.stability import BodyGeometry, quat_to_rotation, static_stability

pytestmark = pytest.mark.skipif(not support_kernel.AVAILABLE, reason="numba not installed")


def test_margins_equal_static_stability(robot):
    rng = np.random.default_rng(0)
    geom = BodyGeometry(link_mass=0.35, wheel_mass=0.06)
    seen = {"inside": 0, "outside": 0, "none": 0}
    for trial in range(200):
        psi = rng.uniform(-0.7, 0.7, (4, robot.n_joints))
        wc = rng.random((robot.n_wheels + 1, 2)) < (0.05 if trial % 7 == 0 else 0.5)
        lc = rng.random(robot.n_links) < (0.0 if trial % 5 == 0 else 0.2)
        q = rng.standard_normal(4) if trial % 3 else np.array([1.0, 0.0, 0.0, 0.0])
        q /= np.linalg.norm(q)
        want = np.array([static_stability(robot, p, wc, lc, q, geom).margin for p in psi])
        got = support_kernel.support_margins(psi, quat_to_rotation(q), robot.link_length,
                                             robot.wheel_offset, robot.wheel_radius, wc, lc,
                                             geom)  # fmt: skip
        fin = np.isfinite(want)
        assert np.array_equal(np.isfinite(got), fin)
        assert np.all(got[~fin] == -np.inf)
        np.testing.assert_allclose(got[fin], want[fin], atol=1e-12)
        seen["none"] += int((~fin).sum())
        seen["inside"] += int((want[fin] > 0).sum())
        seen["outside"] += int((want[fin] <= 0).sum())
    assert min(seen.values()) > 0  # every case met: inside, outside, no support
