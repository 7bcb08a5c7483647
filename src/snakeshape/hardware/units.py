"""Unit conversions between the robot's SI quantities and DYNAMIXEL X-series register units.

One place for every conversion, each with its inverse:

* position: 4096 counts per servo revolution; ``counts = zero_offset +
  direction · gear_ratio · angle · 4096 / 2π`` (``zero_offset`` is the count at the
  robot's zero angle, 2048 at the middle of the range).
* velocity (Goal/Present Velocity, Profile Velocity, Velocity Limit): 0.229 rpm per unit.
* profile acceleration: 214.577 rev/min² per unit.
* current (Goal/Present Current, Current Limit): 2.69 mA per unit (XM430-W350 and
  XM540-W270 alike); ``amps = direction · 2.69 mA · units`` in the joint's (or the
  wheel's) sign convention.
* torque: ``τ = direction · gear_ratio · k_t · I`` at the joint or wheel, with the
  servo's torque constant ``k_t`` [N·m/A] (the X series' torque is close to linear in
  the current below stall; the configuration states the constant it uses).
* voltage 0.1 V per unit, temperature 1 °C per unit, Bus Watchdog 20 ms per unit,
  Return Delay Time 2 µs per unit.

``gear_ratio`` is servo revolutions per joint (or wheel) revolution: 1 for a
direct drive, 2 for a 2:1 reduction after the horn. ``direction`` is +1 or -1: the
sign between the robot's positive angle and the servo's counter-clockwise one.
The functions take scalars or numpy arrays alike.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

COUNTS_PER_REV = 4096
CENTER_COUNT = 2048
MAX_COUNT = 4095
VELOCITY_UNIT_RPM = 0.229
ACCELERATION_UNIT_RPM2 = 214.577
CURRENT_UNIT_A = 2.69e-3
VOLTAGE_UNIT_V = 0.1
WATCHDOG_UNIT_S = 0.020
RETURN_DELAY_UNIT_S = 2e-6

_RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV
_RAD_S_PER_UNIT = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0
_RAD_S2_PER_UNIT = ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0

A = TypeVar("A", float, np.ndarray)


def _round(x):  # to the nearest register value (ints for scalars)
    r = np.rint(x)
    return int(r) if np.ndim(r) == 0 else r.astype(np.int64)


def angle_to_counts(angle, direction=1, zero_offset=CENTER_COUNT, gear_ratio=1.0):
    """Joint angle [rad] to a Goal Position count (rounded)."""
    return _round(zero_offset + np.multiply(direction * gear_ratio, angle) / _RAD_PER_COUNT)


def counts_to_angle(counts, direction=1, zero_offset=CENTER_COUNT, gear_ratio=1.0):
    """Present Position count to the joint angle [rad]."""
    motor = (np.asarray(counts, dtype=float) - zero_offset) * _RAD_PER_COUNT
    out = motor / (np.multiply(direction, gear_ratio))
    return float(out) if np.ndim(out) == 0 else out


def speed_to_velocity_units(speed, direction=1, gear_ratio=1.0):
    """Joint or wheel speed [rad/s] to Goal Velocity units (0.229 rpm, rounded)."""
    return _round(np.multiply(direction * gear_ratio, speed) / _RAD_S_PER_UNIT)


def velocity_units_to_speed(units, direction=1, gear_ratio=1.0):
    """Present Velocity units to the joint or wheel speed [rad/s]."""
    out = np.asarray(units, dtype=float) * _RAD_S_PER_UNIT / np.multiply(direction, gear_ratio)
    return float(out) if np.ndim(out) == 0 else out


def acceleration_to_units(acc, gear_ratio=1.0):
    """Joint or wheel acceleration [rad/s²] to Profile Acceleration units (rounded, ≥ 0)."""
    return _round(np.abs(np.multiply(gear_ratio, acc)) / _RAD_S2_PER_UNIT)


def units_to_acceleration(units, gear_ratio=1.0):
    """Profile Acceleration units to the joint or wheel acceleration [rad/s²]."""
    out = np.asarray(units, dtype=float) * _RAD_S2_PER_UNIT / gear_ratio
    return float(out) if np.ndim(out) == 0 else out


def current_to_units(amps, direction=1):
    """Current [A] to Goal Current / Present Current / Current Limit units (2.69 mA,
    rounded); ``direction`` turns a current in the joint's sense into the servo's."""
    return _round(np.multiply(direction, amps) / CURRENT_UNIT_A)


def units_to_current(units, direction=1):
    """Present Current units to amperes (in the joint's or wheel's sense with its
    ``direction``; the servo's own with the default 1)."""
    out = np.multiply(direction, np.asarray(units, dtype=float)) * CURRENT_UNIT_A
    return float(out) if np.ndim(out) == 0 else out


def current_to_torque(amps, torque_constant, direction=1, gear_ratio=1.0):
    """Servo current [A] to the joint or wheel torque [N·m]: ``direction · gear · k_t · I``."""
    out = np.multiply(direction * gear_ratio * torque_constant, amps)
    return float(out) if np.ndim(out) == 0 else out


def torque_to_current(torque, torque_constant, direction=1, gear_ratio=1.0):
    """Joint or wheel torque [N·m] to the servo current [A] (inverse of the above)."""
    out = np.asarray(torque, dtype=float) / (np.multiply(direction * gear_ratio, torque_constant))
    return float(out) if np.ndim(out) == 0 else out


def to_signed(value, bits: int):
    """A register's unsigned value read back as two's complement of ``bits`` bits."""
    v = np.asarray(value, dtype=np.int64)
    out = np.where(v >= 1 << (bits - 1), v - (1 << bits), v)
    return int(out) if np.ndim(out) == 0 else out


def to_unsigned(value, bits: int):
    """A signed value as the unsigned register value of ``bits`` bits."""
    v = np.asarray(value, dtype=np.int64) & ((1 << bits) - 1)
    return int(v) if np.ndim(v) == 0 else v


def watchdog_units(seconds: float) -> int:
    """Bus Watchdog value for a timeout [s] (20 ms units, 1..127; rounded up)."""
    return max(1, min(127, int(math.ceil(seconds / WATCHDOG_UNIT_S - 1e-9))))


def return_delay_units(seconds: float) -> int:
    """Return Delay Time value for a delay [s] (2 µs units, 0..254)."""
    return max(0, min(254, int(round(seconds / RETURN_DELAY_UNIT_S))))
