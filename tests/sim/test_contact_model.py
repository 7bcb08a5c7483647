"""The robot's contact model is a [sim] key: 3 (default), 4 or 6."""

from pathlib import Path

import pytest

from snakeshape.errors import ConfigError
from snakeshape.experiments.scenario import load_scenario
from snakeshape.sim.model import SimParams, build_mjcf


def test_contact_dimension_reaches_the_model(robot):
    assert 'priority="1"\n   condim="3"' in build_mjcf(robot)
    assert 'priority="1"\n   condim="6"' in build_mjcf(robot, SimParams(robot_condim=6))
    mujoco = pytest.importorskip("mujoco")
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot, SimParams(robot_condim=6)))
    assert 6 in set(m.geom_condim.tolist()) and 3 in set(m.geom_condim.tolist())  # terrain: 3


def test_bad_contact_dimension_and_the_shipped_variant():
    with pytest.raises(ConfigError, match="robot_condim must be 3, 4 or 6"):
        SimParams(robot_condim=5)
    path = Path(__file__).resolve().parents[2] / "examples/scenarios/step-field-condim6.toml"
    assert load_scenario(str(path)).sim.robot_condim == 6
