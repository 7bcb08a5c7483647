"""The ``[hardware]`` table: the serial bus and every servo of a real robot.

A hardware file (``examples/t2-snake-3.1-hardware.toml``) holds the robot
(``robot = "t2-snake-3.1"`` or a robot table) and ``[hardware]`` with the port, the
baud rate, the safety limits, ``[hardware.joint_defaults]`` /
``[hardware.wheel_defaults]`` (keys every servo of that kind shares) and one
``[[hardware.joints]]`` per joint (head to tail) and one ``[[hardware.wheels]]`` per
wheel motor (axle 1 left, axle 1 right, axle 2 left, ...). Everything is checked
before anything moves: :func:`load_hardware` raises one :class:`ConfigError` line
naming the file, the key and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from snakeshape.config.bounds import Bound, add_bounds
from snakeshape.config.reader import in_file, read_dataclass, show
from snakeshape.config.toml import load_toml_file
from snakeshape.errors import ConfigError
from snakeshape.hardware import units
from snakeshape.kinematics.robot import RobotParams

BAUD_RATES: dict[int, int] = {
    9600: 0,
    57600: 1,
    115200: 2,
    1_000_000: 3,
    2_000_000: 4,
    3_000_000: 5,
    4_000_000: 6,
    4_500_000: 7,
}
"""X-series baud rates [bit/s] and their Baud Rate (8) register values."""
OPERATING_MODES: dict[str, int] = {"velocity": 1, "position": 3, "current-position": 5}
"""Operating Mode (11) register values of the modes used here."""
JOINT_MODES = ("position", "current-position")
WHEEL_MODES = ("velocity",)
IMU_SOURCES = ("none", "bus")
MAX_VELOCITY_UNITS = 1023  # Velocity Limit (44) range of the X series
MAX_CURRENT_UNITS = 2047  # Current Limit (38) range (model dependent; XM430: 1193)


def _b(lo: float | None, hi: float | None, unit: str = "", **kw: Any) -> Bound:
    return Bound(lo, hi, unit, **kw)


HARDWARE_BOUNDS: dict[str, Bound] = {
    "HardwareConfig.port": Bound(max_len=200),
    "HardwareConfig.baud_rate": _b(9600, 4_500_000, "bit/s"),
    "HardwareConfig.protocol": _b(2.0, 2.0),
    "HardwareConfig.return_delay_us": _b(0, 508, "µs"),
    "HardwareConfig.bus_watchdog_ms": _b(20, 2540, "ms"),
    "HardwareConfig.temperature_limit": _b(20.0, 100.0, "°C"),
    "HardwareConfig.overcurrent_time": _b(0.0, 10.0, "s"),
    "HardwareConfig.monitor_every": _b(1, 1000, "periods"),
    "HardwareConfig.max_missed_reads": _b(1, 10),
    "HardwareConfig.rx_margin_ms": _b(0.5, 100.0, "ms"),
    "HardwareConfig.usb_latency_ms": _b(0.0, 100.0, "ms"),
    "HardwareConfig.torque_constant": _b(0.01, 20.0, "N·m/A"),
    "HardwareConfig.joint_torque_constant": _b(0.01, 20.0, "N·m/A"),
    "HardwareConfig.imu": Bound(choices=IMU_SOURCES),
    "HardwareConfig.imu_id": _b(0, 252),
    "HardwareConfig.joints": Bound(max_items=79),
    "HardwareConfig.wheels": Bound(max_items=80),
    "JointServo.id": _b(0, 252),
    "JointServo.direction": _b(-1, 1),
    "JointServo.zero_offset": _b(0, 4095, "counts"),
    "JointServo.gear_ratio": _b(0.01, 100.0),
    "JointServo.mode": Bound(choices=JOINT_MODES),
    "JointServo.current_limit": _b(0.01, 5.5, "A"),
    "JointServo.profile_velocity": _b(0.0, 50.0, "rad/s"),
    "JointServo.profile_acceleration": _b(0.0, 1000.0, "rad/s²"),
    "JointServo.position_limit": _b(0.01, math.pi, "rad"),
    "JointServo.name": Bound(max_len=100),
    "WheelServo.id": _b(0, 252),
    "WheelServo.direction": _b(-1, 1),
    "WheelServo.gear_ratio": _b(0.01, 100.0),
    "WheelServo.mode": Bound(choices=WHEEL_MODES),
    "WheelServo.current_limit": _b(0.01, 5.5, "A"),
    "WheelServo.profile_acceleration": _b(0.0, 1000.0, "rad/s²"),
    "WheelServo.velocity_limit": _b(0.1, 100.0, "rad/s"),
    "WheelServo.name": Bound(max_len=100),
}
"""The documented range of every ``[hardware]`` key (registered with ``add_bounds``)."""
add_bounds(HARDWARE_BOUNDS)


def _direction(d: int) -> None:
    if d not in (-1, 1):
        raise ConfigError(f"direction must be 1 or -1, got {d}")


def _current(a: float) -> None:
    if units.current_to_units(a) > MAX_CURRENT_UNITS or units.current_to_units(a) < 1:
        raise ConfigError(f"current_limit = {a} A is outside the register's range")


@dataclass(frozen=True)
class JointServo:
    """One joint's servo (position control).

    Attributes:
        id: servo ID on the bus (0-252).
        direction: +1 if the robot's positive angle turns the servo counter-clockwise.
        zero_offset: the Present Position count at the robot's zero angle.
        gear_ratio: servo revolutions per joint revolution.
        mode: ``"position"`` (mode 3) or ``"current-position"`` (mode 5).
        current_limit: Current Limit (38) [A].
        profile_velocity: Profile Velocity (112) [rad/s at the joint]; 0: none.
        profile_acceleration: Profile Acceleration (108) [rad/s²]; 0: none.
        position_limit: ±limit written to the position limit registers [rad];
            none: the robot's joint limit (a larger one is refused).
        name: a label for messages (default ``joint k (yaw|pitch)``).
    """

    id: int
    direction: int = 1
    zero_offset: int = units.CENTER_COUNT
    gear_ratio: float = 1.0
    mode: str = "position"
    current_limit: float = 1.5
    profile_velocity: float = 0.0
    profile_acceleration: float = 0.0
    position_limit: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        _direction(self.direction)
        _current(self.current_limit)
        pv = units.speed_to_velocity_units(self.profile_velocity, 1, self.gear_ratio)
        if pv > 32767:
            raise ConfigError(f"profile_velocity = {self.profile_velocity} rad/s is too large")


@dataclass(frozen=True)
class WheelServo:
    """One wheel motor (velocity control).

    Attributes:
        id: servo ID on the bus (0-252).
        direction: +1 if the robot's positive wheel speed turns the servo counter-clockwise.
        gear_ratio: servo revolutions per wheel revolution.
        mode: ``"velocity"`` (mode 1).
        current_limit: Current Limit (38) [A].
        profile_acceleration: Profile Acceleration (108) [rad/s² at the wheel]; 0: none.
        velocity_limit: Velocity Limit (44) [rad/s at the wheel]; faster commands are refused.
        name: a label for messages (default ``wheel j left|right``).
    """

    id: int
    direction: int = 1
    gear_ratio: float = 1.0
    mode: str = "velocity"
    current_limit: float = 1.5
    profile_acceleration: float = 0.0
    velocity_limit: float = 10.0
    name: str = ""

    def __post_init__(self) -> None:
        _direction(self.direction)
        _current(self.current_limit)
        n = units.speed_to_velocity_units(self.velocity_limit, 1, self.gear_ratio)
        if n > MAX_VELOCITY_UNITS:
            most = units.velocity_units_to_speed(MAX_VELOCITY_UNITS, 1, self.gear_ratio)
            raise ConfigError(
                f"velocity_limit = {self.velocity_limit} rad/s needs {n} velocity units; "
                f"the servo allows {MAX_VELOCITY_UNITS} ({most:.2f} rad/s at this gear ratio)"
            )


@dataclass(frozen=True)
class HardwareConfig:
    """The bus and its servos.

    Attributes:
        port: serial device (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``).
        baud_rate: one of the X series' rates [bit/s] (every servo set to it).
        protocol: DYNAMIXEL protocol version; only 2.0.
        return_delay_us: Return Delay Time (9) written to every servo [µs] (2 µs steps).
        bus_watchdog_ms: Bus Watchdog (98) [ms] (20 ms steps): a servo stops when no
            instruction reaches it for this long; must exceed two control periods.
        temperature_limit: the run ends when a servo is hotter [°C] (below the
            servos' own Temperature Limit, which shuts them down).
        overcurrent_time: the run ends when a servo's current stays at or above its
            current_limit for this long [s].
        monitor_every: read voltage and temperature every this many periods.
        max_missed_reads: the run ends when a servo misses this many status packets in a row.
        rx_margin_ms: added to the computed wire time of a sync read before it times out [ms].
        usb_latency_ms: the USB-serial adapter's latency (FTDI default 16 ms; 1 ms after
            setting its latency_timer); a ping, read or write waits twice this + 2 ms.
        torque_constant: the wheel servos' torque per ampere [N·m/A] (the wheel torques
            from their Present Current; XM430-W350 at 12 V: 4.1 N·m / 2.3 A = 1.78).
        joint_torque_constant: the joint servos' torque per ampere [N·m/A]
            (XM540-W270 at 12 V: 10.6 N·m / 4.4 A = 2.41; the emulator's joint currents).
        imu: ``"none"`` (imu_acc and imu_gyro read zeros; ``timing()["imu"]`` says so)
            or ``"bus"`` (a Protocol 2.0 IMU device at ``imu_id``: 6 int32 at address
            128, acceleration [mm/s²] then angular rate [mrad/s], head link frame).
        imu_id: the bus IMU's ID.
        joints: one per joint, head to tail.
        wheels: one per wheel motor: axle 1 left, axle 1 right, axle 2 left, ...
    """

    port: str = "/dev/ttyUSB0"
    baud_rate: int = 1_000_000
    protocol: float = 2.0
    return_delay_us: int = 0
    bus_watchdog_ms: int = 100
    temperature_limit: float = 70.0
    overcurrent_time: float = 0.5
    monitor_every: int = 10
    max_missed_reads: int = 2
    rx_margin_ms: float = 8.0
    usb_latency_ms: float = 16.0
    torque_constant: float = 1.78
    joint_torque_constant: float = 2.41
    imu: str = "none"
    imu_id: int = 200
    joints: tuple[JointServo, ...] = ()
    wheels: tuple[WheelServo, ...] = ()

    def __post_init__(self) -> None:
        if self.baud_rate not in BAUD_RATES:
            raise ConfigError(
                f"baud_rate = {self.baud_rate} is not an X-series rate; allowed: "
                f"{sorted(BAUD_RATES)}"
            )
        if self.protocol != 2.0:
            raise ConfigError(f"protocol = {self.protocol}: only 2.0 is supported")

    # ---------------------------------------------------------------- servos
    def motors(self) -> list[Motor]:
        """Every servo with its kind, index and label (joints, then wheels, then the IMU)."""
        out: list[Motor] = []
        for i, j in enumerate(self.joints):
            kind = "yaw" if i % 2 == 0 else "pitch"
            out.append(Motor("joint", i, j.id, j.name or f"joint {i + 1} ({kind})"))
        for i, w in enumerate(self.wheels):
            side = "left" if i % 2 == 0 else "right"
            out.append(Motor("wheel", i, w.id, w.name or f"wheel {i // 2 + 1} {side}"))
        if self.imu == "bus":
            out.append(Motor("imu", 0, self.imu_id, "IMU"))
        return out

    def name_of(self, dxl_id: int) -> str:
        for m in self.motors():
            if m.id == dxl_id:
                return m.name
        return "unknown servo"

    def joint_limits(self, robot: RobotParams) -> list[float]:
        """The position limit of each joint [rad]: its own or the robot's."""
        lim = robot.joint_limits
        return [
            lim[i] if j.position_limit is None else j.position_limit
            for i, j in enumerate(self.joints)
        ]

    def check(self, robot: RobotParams) -> None:
        """Refuse a bus that does not fit ``robot``: counts, IDs, limits, register ranges,
        belly sensors (the bus reads none)."""
        nj, nw = robot.n_joints, 2 * robot.n_wheels
        if robot.belly_sensors:
            raise ConfigError(
                f"robot {robot.name} has belly_sensors = true, but the DYNAMIXEL bus reads "
                "no belly sensors; allowed: belly_sensors = false"
            )
        if len(self.joints) != nj:
            raise ConfigError(
                f"hardware.joints lists {len(self.joints)} servos; robot {robot.name} has "
                f"{nj} joints"
            )
        if len(self.wheels) != nw:
            raise ConfigError(
                f"hardware.wheels lists {len(self.wheels)} servos; robot {robot.name} has "
                f"{nw} wheel motors ({robot.n_wheels} axles, left and right)"
            )
        seen: dict[int, str] = {}
        for m in self.motors():
            if m.id in seen:
                raise ConfigError(f"servo id {m.id} is used twice: by {seen[m.id]} and {m.name}")
            seen[m.id] = m.name
        for i, w in enumerate(self.wheels):
            if w.velocity_limit < robot.wheel_speed_limit - 1e-9:
                raise ConfigError(
                    f"hardware.wheels[{i}].velocity_limit = {w.velocity_limit:g} rad/s is below "
                    f"robot {robot.name}'s wheel_speed_limit {robot.wheel_speed_limit:g} rad/s "
                    "(the controller may command up to it and the servo would refuse); "
                    f"allowed: velocity_limit ≥ {robot.wheel_speed_limit:g}, or a lower "
                    "robot wheel_speed_limit"
                )
        lim = robot.joint_limits
        for i, j in enumerate(self.joints):
            where = f"hardware.joints[{i}]"
            if j.position_limit is not None and j.position_limit > lim[i] + 1e-12:
                raise ConfigError(
                    f"{where}.position_limit = {j.position_limit:.4g} rad exceeds the robot's "
                    f"joint {i + 1} limit {lim[i]:.4g} rad; allowed: in [0.01, {lim[i]:.4g}]"
                )
            q = self.joint_limits(robot)[i]
            for s in (-1.0, 1.0):
                c = units.angle_to_counts(s * q, j.direction, j.zero_offset, j.gear_ratio)
                if not 0 <= c <= units.MAX_COUNT:
                    raise ConfigError(
                        f"{where}: joint {i + 1} at {s * q:+.4g} rad would be count {c}, "
                        f"outside the servo's [0, {units.MAX_COUNT}] (zero_offset "
                        f"{j.zero_offset}, gear_ratio {j.gear_ratio:g})"
                    )


@dataclass(frozen=True)
class Motor:
    """A servo on the bus: ``kind`` ``"joint"``/``"wheel"``/``"imu"``, 0-based index, ID, label."""

    kind: str
    index: int
    id: int
    name: str


@dataclass(frozen=True)
class HardwareSpec:
    """A hardware file: the robot and its bus."""

    robot: RobotParams
    hardware: HardwareConfig
    source: str = ""


def _merge(table: dict[str, Any], key: str, defaults_key: str) -> None:
    defaults = table.pop(defaults_key, {})
    if not isinstance(defaults, dict):
        raise ConfigError(f"hardware.{defaults_key} must be a table, got {show(defaults)}")
    entries = table.get(key)
    if isinstance(entries, list) and defaults:
        table[key] = [{**defaults, **e} if isinstance(e, dict) else e for e in entries]


def read_hardware(table: Any, robot: RobotParams, where: str = "hardware") -> HardwareConfig:
    """A checked :class:`HardwareConfig` from a ``[hardware]`` table."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, got {show(table)}")
    t = dict(table)
    _merge(t, "joints", "joint_defaults")
    _merge(t, "wheels", "wheel_defaults")
    for key in ("joints", "wheels"):
        if key not in t:
            raise ConfigError(f"{where}: missing [[{where}.{key}]] tables")
    hw = read_dataclass(HardwareConfig, t, where)
    hw.check(robot)
    return hw


def hardware_from_dict(data: dict[str, Any], source: str = "") -> HardwareSpec:
    """A :class:`HardwareSpec` from a parsed hardware file (``robot`` and ``[hardware]``)."""
    from snakeshape.config.specs import read_robot

    unknown = sorted(k for k in data if k not in ("robot", "hardware"))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown}; allowed: ['hardware', 'robot']")
    if "hardware" not in data:
        raise ConfigError("missing [hardware] table")
    robot = read_robot(data.get("robot"))
    return HardwareSpec(robot, read_hardware(data["hardware"], robot), source)


def load_hardware(path: str | Path) -> HardwareSpec:
    """Read and check a hardware file; every error is one line naming the file and key."""
    data = load_toml_file(path)
    return in_file(str(path), lambda: hardware_from_dict(data, str(path)))


def key_tables() -> str:
    """Markdown: the ``[hardware]`` keys, one table per TOML table (for docs/hardware.md)."""
    from snakeshape.config.reader import keys_doc

    special = {
        "baud_rate": "one of " + ", ".join(str(b) for b in BAUD_RATES) + " bit/s",
        "direction": "1 or -1",
        "protocol": "2.0",
    }
    out = []
    for title, cls in (
        ("`[hardware]`", HardwareConfig),
        ("`[[hardware.joints]]` (and `[hardware.joint_defaults]`)", JointServo),
        ("`[[hardware.wheels]]` (and `[hardware.wheel_defaults]`)", WheelServo),
    ):
        out.append(f"### {title}\n\n| key | type | default | allowed |\n| --- | --- | --- | --- |")
        for key, typ, default, allowed in keys_doc(cls):
            out.append(f"| `{key}` | {typ} | {default} | {special.get(key, allowed)} |")
        out.append("")
    return "\n".join(out)
