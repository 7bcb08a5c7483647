import pytest

import snakeshape.sim  # noqa: F401  (chooses the GL backend before any test imports MuJoCo)
from snakeshape.kinematics.robot import preset_robot


@pytest.fixture
def robot():
    return preset_robot("t2-snake-3.1")
