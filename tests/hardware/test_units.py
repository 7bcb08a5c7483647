"""Unit conversions: known values and round trips."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from snakeshape.hardware import units as U  # noqa: N812


def test_known_values():
    assert U.angle_to_counts(0.0) == 2048
    assert U.angle_to_counts(math.pi / 2) == 3072
    assert U.angle_to_counts(math.pi / 2, direction=-1) == 1024
    assert U.angle_to_counts(math.pi / 4, gear_ratio=2.0) == 3072
    assert U.counts_to_angle(3072, zero_offset=2048) == pytest.approx(math.pi / 2)
    # 1 unit = 0.229 rpm = 0.02398 rad/s
    assert U.velocity_units_to_speed(1) == pytest.approx(0.229 * 2 * math.pi / 60)
    assert U.speed_to_velocity_units(2 * math.pi * 0.229 * 100 / 60) == 100
    assert U.units_to_current(1000) == pytest.approx(2.69)
    assert U.current_to_units(1.0) == 372
    assert U.current_to_torque(2.0, 1.78, direction=-1, gear_ratio=2.0) == pytest.approx(-7.12)
    assert U.watchdog_units(0.1) == 5 and U.watchdog_units(10.0) == 127
    assert U.return_delay_units(500e-6) == 250


@given(st.floats(-2.0, 2.0), st.sampled_from([1, -1]), st.integers(1000, 3000), st.floats(0.5, 3.0))
def test_position_round_trip_within_one_count(angle, d, zero, gear):
    c = U.angle_to_counts(angle, d, zero, gear)
    back = U.counts_to_angle(c, d, zero, gear)
    assert abs(back - angle) <= 0.5 * 2 * math.pi / 4096 / gear + 1e-12


@given(st.floats(-20.0, 20.0), st.sampled_from([1, -1]), st.floats(0.5, 3.0))
def test_velocity_round_trip_within_one_unit(speed, d, gear):
    u = U.speed_to_velocity_units(speed, d, gear)
    assert abs(U.velocity_units_to_speed(u, d, gear) - speed) <= 0.5 * 0.02398 / gear + 1e-9
    assert np.sign(u) in (0, np.sign(speed) * d)


def test_torque_current_inverse_and_arrays():
    tau = np.array([-1.0, 0.0, 0.5])
    amps = U.torque_to_current(tau, 1.78, np.array([1, -1, 1]), 2.0)
    assert U.current_to_torque(amps, 1.78, np.array([1, -1, 1]), 2.0) == pytest.approx(tau)
    counts = U.angle_to_counts(np.array([0.0, 0.1]), np.array([1, -1]))
    assert counts.dtype.kind == "i" and counts.tolist() == [2048, 1983]


def test_present_current_in_the_joints_sense():
    """2.69 mA per unit, the sign turned by the servo's direction (one place for both)."""
    assert U.units_to_current(100, -1) == pytest.approx(-0.269)
    assert U.units_to_current(np.array([100, -7]), np.array([1, -1])) == pytest.approx(
        [0.269, 0.01883]
    )
    assert U.current_to_units(0.00135) == 1 and U.current_to_units(0.00134) == 0
    assert U.current_to_units(-0.269, -1) == 100  # the inverse, in the servo's sense


@given(st.floats(-5.0, 5.0), st.sampled_from([1, -1]))
def test_current_round_trip_within_half_a_unit(amps, d):
    u = U.current_to_units(amps, d)
    assert abs(U.units_to_current(u, d) - amps) <= 0.5 * 2.69e-3 + 1e-12


def test_signed_registers():
    assert U.to_signed(0xFFFFFFFB, 32) == -5 and U.to_signed(5, 32) == 5
    assert U.to_unsigned(-1, 8) == 0xFF
    assert U.to_signed(U.to_unsigned(-300, 16), 16) == -300
    assert U.acceleration_to_units(U.units_to_acceleration(10)) == 10
