import math

import numpy as np
import pytest

from snakeshape.kinematics.robot import preset_robot
from snakeshape.kinematics.so3 import exp_so3, quat_from_matrix
from snakeshape.observers.log import MemoryLog


def test_head_pitch_from_the_logged_quaternion():
    """Nose up positive, whatever the heading; against the rotation's own x axis."""
    log = MemoryLog(preset_robot("t2-snake-3.1"), 8)
    rng = np.random.default_rng(0)
    want = []
    for k in range(8):
        pitch, yaw = rng.uniform(-1.2, 1.2), rng.uniform(-math.pi, math.pi)
        R = exp_so3(np.array([0.0, 0.0, yaw])) @ exp_so3(np.array([0.0, -pitch, 0.0]))
        row = log.data[k]  # the log fills its rows in place
        row[log.index["head_qw"] : log.index["head_qw"] + 4] = 2.0 * quat_from_matrix(R)
        log.emit(k, row)
        want.append(math.asin(R[2, 0]))
        assert want[-1] == pytest.approx(pitch, abs=1e-12)
    assert log.head_pitch() == pytest.approx(np.array(want), abs=1e-12)
