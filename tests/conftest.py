import pytest

from snakeshape.robot import preset_robot


@pytest.fixture
def robot():
    return preset_robot("t2-snake-3.1")
