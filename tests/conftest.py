import pytest

from snakeshape.kinematics.robot import preset_robot


@pytest.fixture
def robot():
    return preset_robot("t2-snake-3.1")
