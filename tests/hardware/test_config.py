"""The [hardware] table: the example, and one-line errors before anything moves."""

import re

import pytest

from snakeshape.config.bounds import BOUNDS
from snakeshape.errors import ConfigError
from snakeshape.hardware.config import HARDWARE_BOUNDS, load_hardware

from .conftest import EXAMPLE


def test_example_file(example):
    hw = example.hardware
    assert example.robot.name == "t2-snake-3.1"
    assert (len(hw.joints), len(hw.wheels), hw.baud_rate) == (17, 18, 3_000_000)
    assert hw.joints[0].profile_velocity == 4.0  # from joint_defaults
    assert [w.direction for w in hw.wheels[:2]] == [1, -1]
    names = [m.name for m in hw.motors()]
    assert (
        names[0] == "joint 1 (yaw)" and names[17] == "wheel 1 left" and names[-1] == "wheel 9 right"
    )
    assert all(k in BOUNDS for k in HARDWARE_BOUNDS)


def _write(tmp_path, text):
    p = tmp_path / "hw.toml"
    p.write_text(text)
    return p


def _edit(tmp_path, old, new, count=1):
    text = EXAMPLE.read_text()
    assert old in text
    return _write(tmp_path, text.replace(old, new, count))


def _error(path):
    with pytest.raises(ConfigError) as e:
        load_hardware(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(path))
    return msg


def test_duplicate_id(tmp_path):
    msg = _error(_edit(tmp_path, "id = 2\n", "id = 1\n"))
    assert "servo id 1 is used twice: by joint 1 (yaw) and joint 2 (pitch)" in msg


def test_missing_id(tmp_path):
    msg = _error(
        _edit(
            tmp_path,
            "[[hardware.joints]]   # joint 3 (yaw)\nid = 3\n",
            "[[hardware.joints]]   # joint 3 (yaw)\n",
        )
    )
    assert "hardware.joints[2]: missing key 'id'" in msg


def test_wrong_count(tmp_path):
    msg = _error(
        _edit(tmp_path, "[[hardware.wheels]]   # axle 9 right\nid = 38\ndirection = -1\n", "")
    )
    assert "hardware.wheels lists 17 servos; robot t2-snake-3.1 has 18 wheel motors" in msg
    msg = _error(_edit(tmp_path, "[[hardware.joints]]   # joint 17 (yaw)\nid = 17\n", ""))
    assert "hardware.joints lists 16 servos" in msg and "17 joints" in msg


def test_bad_baud_rate(tmp_path):
    msg = _error(_edit(tmp_path, "baud_rate = 3000000", "baud_rate = 250000"))
    assert "hardware: baud_rate = 250000 is not an X-series rate" in msg
    assert "4500000" in msg
    msg = _error(_edit(tmp_path, "baud_rate = 3000000", "baud_rate = 9000000"))
    assert re.search(r"hardware\.baud_rate = 9000000 is outside the allowed range", msg)


def test_limit_beyond_the_robot(tmp_path):
    msg = _error(_edit(tmp_path, "id = 4\n", "id = 4\nposition_limit = 2.5\n"))
    assert (
        "hardware.joints[3].position_limit = 2.5 rad exceeds the robot's joint 4 limit 1.92 rad"
        in msg
    )


def test_wheel_velocity_limit_below_the_robots(tmp_path):
    msg = _error(_edit(tmp_path, "velocity_limit = 10.0", "velocity_limit = 4.0"))
    assert (
        "hardware.wheels[0].velocity_limit = 4 rad/s is below robot t2-snake-3.1's "
        "wheel_speed_limit 10 rad/s" in msg
    )


def test_zero_offset_that_leaves_the_count_range(tmp_path):
    msg = _error(_edit(tmp_path, "id = 2\n", "id = 2\nzero_offset = 300\n"))
    assert "hardware.joints[1]: joint 2 at -1.92 rad would be count" in msg


@pytest.mark.parametrize(
    "old, new, match",
    [
        (
            'mode = "position"',
            'mode = "velocity"',
            r"joint_defaults|joints\[0\]\.mode must be one of",
        ),
        (
            "id = 22\ndirection = -1",
            "id = 22\ndirection = 0",
            r"wheels\[1\]: direction must be 1 or -1",
        ),
        ("protocol = 2.0", "protocol = 1.0", r"protocol = 1 is outside the allowed range"),
        ("bus_watchdog_ms = 100", "bus_watchdog_ms = 5000", r"bus_watchdog_ms = 5000 is outside"),
        ("velocity_limit = 10.0", "velocity_limit = 40.0", "needs 1668 velocity units"),
        ('imu = "none"', 'imu = "magic"', r"imu must be one of \['none', 'bus'\]"),
        ("port =", "prot =", r"unknown key\(s\) \['prot'\]"),
    ],
)
def test_other_errors_name_the_key(tmp_path, old, new, match):
    assert re.search(match, _error(_edit(tmp_path, old, new)))


def test_missing_tables(tmp_path):
    assert "missing [hardware] table" in _error(_write(tmp_path, 'robot = "t2-snake-3.1"\n'))
    assert "missing [[hardware.joints]]" in _error(_write(tmp_path, "[hardware]\nport = 'x'\n"))
