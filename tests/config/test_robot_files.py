"""Robot tables and robot TOML files (the config layer reads ``RobotParams``)."""

import pytest

from snakeshape.config.specs import load_robot_toml, robot_from_spec, save_robot_toml
from snakeshape.errors import ConfigError
from snakeshape.kinematics.robot import RobotParams


def test_unknown_keys():
    msg = r"robot: unknown key\(s\) \['n_wheel'\]; allowed: .*preset"
    with pytest.raises(ConfigError, match=msg):
        robot_from_spec({"n_wheel": 3})


def test_toml_round_trip(tmp_path):
    p = tmp_path / "r.toml"
    custom = RobotParams(n_wheels=5, link_length=0.1, name="five")
    save_robot_toml(custom, p)
    assert load_robot_toml(p) == custom
    (tmp_path / "bad.toml").write_text("n_wheels = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_robot_toml(tmp_path / "bad.toml")
    assert robot_from_spec({"preset": "t2-snake-3.1", "link_length": 0.1}).n_wheels == 9
