"""A DYNAMIXEL Protocol 2.0 bus emulator on a pseudo-terminal, with physics behind it.

``python -m snakeshape.hardware.emulator HW.toml`` (or ``snakeshape hardware emulate
HW.toml``) opens a pty in raw mode, prints its path (``/dev/pts/N``) and serves every
servo of the hardware file on it, until Ctrl-C. :func:`start_emulator` runs the same
in a child process and returns an :class:`Emulator` handle (``port_path``, fault
injection, register inspection) for tests and scripts.

Each servo has an X-series control table (:mod:`snakeshape.hardware.registers`) and
answers ping, read, write, sync read, sync write and reboot with status packets;
CRCs are checked (a bad one is answered with a CRC error), EEPROM is writable only
with torque off, goal positions outside the position limits and goal velocities
above the velocity limit are refused (data limit error), and the Bus Watchdog
stops a servo whose last instruction is older than its setting (Bus Watchdog
becomes -1, the goal registers read-only until it is written 0).

Timing: the bus runs at the configured baud rate in the model, not on the pty: an
instruction takes effect when its last byte would have arrived (10 bits per byte),
each status packet leaves after the servo's Return Delay Time and its own wire time,
and the servos of a sync read answer one after the other.

Physics (the coupling): the servos' shafts belong to a world that runs on the wall
clock, as a real robot's does. Every 10 ms of wall time the emulator turns the
goal registers into commands, steps the physics 10 ms and writes the present
registers back. ``physics="twin"`` is the MuJoCo twin
(:class:`snakeshape.sim.twin.MujocoRobot`, imported only then; torque off makes a
joint or wheel limp); ``physics="ideal"`` moves each joint to its goal at the profile
velocity and each wheel to its goal speed (no MuJoCo; for fast checks). A host that
stops sending does not stop the world: the wheels keep rolling until the watchdog
stops them. When the process falls more than 0.2 s behind, it skips ahead (counted
in ``stats()["physics_lag_skips"]``). Present Current is the actuator's torque over
the hardware file's torque constant (``joint_torque_constant`` for the joints,
``torque_constant`` for the wheels: the constants the twin's own servo readings use),
rounded to 2.69 mA and clipped to the Current Limit, without noise.

Fault injection (``Emulator.silence``, ``hardware_error``, ``temperature``): a
silent servo answers nothing; a hardware error sets Hardware_Error_Status, the
alert bit of every status packet, and (for the bits in Shutdown, 63) torque off; a
temperature above the servo's Temperature Limit (31) raises the overheating error.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import os
import select
import subprocess
import sys
import time
import tty
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.errors import SnakeshapeError
from snakeshape.hardware import protocol as proto
from snakeshape.hardware import registers as ctl
from snakeshape.hardware import units
from snakeshape.hardware.config import (
    BAUD_RATES,
    HardwareSpec,
    hardware_from_dict,
    load_hardware,
)
from snakeshape.kinematics.robot import RobotParams

SERVO_MODEL = 1020  # XM430-W350
SERVO_FIRMWARE = 46
IMU_FIRMWARE = 1
CHUNK_S = 0.010  # physics step of the emulated world [s]
AMBIENT_C = 35.0
SUPPLY_V = 12.0
MAX_LAG_S = 0.2
PHYSICS = ("twin", "ideal")

_READ_ONLY = (
    frozenset(range(0, 7)) | {ctl.HARDWARE_ERROR_STATUS.address} | frozenset(range(120, 148))
)


class EmulatorError(SnakeshapeError):
    """The emulator could not start or answer."""


# ------------------------------------------------------------------ servos
class Servo:
    """One emulated servo: its control table and its reaction to instructions."""

    def __init__(self, dxl_id: int, kind: str, index: int, baud_rate: int) -> None:
        self.id, self.kind, self.index = dxl_id, kind, index
        self.t = bytearray(max(ctl.TABLE_SIZE, ctl.IMU_DATA.address + ctl.IMU_DATA.size))
        self.silent = False
        self.injected_error = 0
        self.temperature_override: float | None = None
        self.last_instruction = 0.0
        self.restart = True  # the profile restarts from the present state (torque on, reboot)
        self.stale = False  # present registers older than the physics state
        self._baud = BAUD_RATES[baud_rate]
        self.reset()

    def reset(self) -> None:
        """Power-on values (a reboot keeps the EEPROM area)."""
        keep = bytes(self.t[: ctl.EEPROM_END]) if any(self.t[: ctl.EEPROM_END]) else None
        self.t[:] = bytes(len(self.t))
        if keep is not None:
            self.t[: ctl.EEPROM_END] = keep
        else:
            model = ctl.IMU_MODEL_NUMBER if self.kind == "imu" else SERVO_MODEL
            fw = IMU_FIRMWARE if self.kind == "imu" else SERVO_FIRMWARE
            for reg, v in (
                (ctl.MODEL_NUMBER, model),
                (ctl.FIRMWARE_VERSION, fw),
                (ctl.ID, self.id),
                (ctl.BAUD_RATE, self._baud),
                (ctl.RETURN_DELAY_TIME, 250),
                (ctl.OPERATING_MODE, 3),
                (ctl.TEMPERATURE_LIMIT, 80),
                (ctl.MAX_VOLTAGE_LIMIT, 160),
                (ctl.MIN_VOLTAGE_LIMIT, 95),
                (ctl.PWM_LIMIT, 885),
                (ctl.CURRENT_LIMIT, 1193),
                (ctl.VELOCITY_LIMIT, 200),
                (ctl.MAX_POSITION_LIMIT, 4095),
                (ctl.MIN_POSITION_LIMIT, 0),
                (ctl.SHUTDOWN, ctl.SHUTDOWN_DEFAULT),
            ):
                self.set(reg, v)
        self.set(ctl.STATUS_RETURN_LEVEL, 2)
        self.set(ctl.PRESENT_INPUT_VOLTAGE, int(SUPPLY_V / units.VOLTAGE_UNIT_V))
        self.set(ctl.PRESENT_TEMPERATURE, int(AMBIENT_C))
        self.set(ctl.HARDWARE_ERROR_STATUS, self.injected_error)

    def get(self, reg: ctl.Reg) -> int:
        return _val(self.t, reg)

    def set(self, reg: ctl.Reg, value: int) -> None:
        v = int(value) & ((1 << (8 * reg.size)) - 1)
        self.t[reg.address : reg.address + reg.size] = v.to_bytes(reg.size, "little")

    @property
    def torque(self) -> bool:
        return bool(self.t[ctl.TORQUE_ENABLE.address])

    @property
    def watchdog_tripped(self) -> bool:
        return self.get(ctl.BUS_WATCHDOG) == -1

    def error_byte(self, number: int = 0) -> int:
        return number | (proto.ALERT if self.t[ctl.HARDWARE_ERROR_STATUS.address] else 0)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if address + length > len(self.t) or length < 1:
            return self.error_byte(proto.StatusError.ACCESS), b""
        return self.error_byte(), bytes(self.t[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a write; the status error number (0 if accepted)."""
        end = address + len(data)
        if not data or end > len(self.t):
            return proto.StatusError.ACCESS
        span = range(address, end)
        if any(a in _READ_ONLY for a in span):
            return proto.StatusError.ACCESS
        if address < ctl.EEPROM_END and self.torque:
            return proto.StatusError.ACCESS
        if self.watchdog_tripped and any(a in ctl.GOAL_ADDRESSES for a in span):
            return proto.StatusError.DATA_RANGE
        new = bytearray(self.t)
        new[address:end] = data
        if _covers(span, ctl.GOAL_POSITION) and self.get(ctl.OPERATING_MODE) in (3, 5):
            g = _val(new, ctl.GOAL_POSITION)
            if not _val(new, ctl.MIN_POSITION_LIMIT) <= g <= _val(new, ctl.MAX_POSITION_LIMIT):
                return proto.StatusError.DATA_LIMIT
        speed = abs(_val(new, ctl.GOAL_VELOCITY))
        if _covers(span, ctl.GOAL_VELOCITY) and speed > _val(new, ctl.VELOCITY_LIMIT):
            return proto.StatusError.DATA_LIMIT
        if _covers(span, ctl.TORQUE_ENABLE) and new[ctl.TORQUE_ENABLE.address] > 1:
            return proto.StatusError.DATA_RANGE
        if (
            _covers(span, ctl.TORQUE_ENABLE)
            and new[ctl.TORQUE_ENABLE.address]
            and self.t[ctl.HARDWARE_ERROR_STATUS.address]
        ):
            return proto.StatusError.RESULT_FAIL
        wd = ctl.BUS_WATCHDOG.address
        if address <= wd < end and new[wd] not in range(0, 128):
            return proto.StatusError.DATA_RANGE
        turned_on = (
            _covers(span, ctl.TORQUE_ENABLE) and new[ctl.TORQUE_ENABLE.address] and not self.torque
        )
        self.t[address:end] = data
        if turned_on:
            self.restart = True
        return 0

    def raise_error(self, bits: int) -> None:
        """Set Hardware_Error_Status bits; torque off for the Shutdown bits."""
        status = self.t[ctl.HARDWARE_ERROR_STATUS.address] | bits
        self.t[ctl.HARDWARE_ERROR_STATUS.address] = status
        if status & self.t[ctl.SHUTDOWN.address]:
            self.t[ctl.TORQUE_ENABLE.address] = 0


def _val(buf: bytearray, reg: ctl.Reg) -> int:
    return proto.from_bytes(bytes(buf[reg.address : reg.address + reg.size]), reg.signed)


def _covers(span: range, reg: ctl.Reg) -> bool:
    return span.start < reg.address + reg.size and reg.address < span.stop


# ------------------------------------------------------------------ physics
class IdealPhysics:
    """Joints reach their (profile-limited) goal at once; wheels turn at their goal speed."""

    def __init__(self, robot: RobotParams, q0: np.ndarray | None = None) -> None:
        self.nj, self.nw = robot.n_joints, 2 * robot.n_wheels
        self.q = np.zeros(self.nj) if q0 is None else np.asarray(q0, dtype=float).copy()
        self.dq = np.zeros(self.nj)
        self.w = np.zeros(self.nw)

    def step(
        self, q: np.ndarray, w: np.ndarray, jon: np.ndarray, won: np.ndarray, dt: float
    ) -> None:
        q_new = np.where(jon, q, self.q)
        self.dq = (q_new - self.q) / dt
        self.q = q_new
        self.w = np.where(won, w, self.w * 0.5)  # a limp wheel coasts down

    def state(self) -> dict[str, np.ndarray]:
        return {
            "q": self.q,
            "dq": self.dq,
            "w": self.w,
            "tau_j": np.zeros(self.nj),
            "tau_w": np.zeros(self.nw),
            "acc": np.array([0.0, 0.0, 9.81]),
            "gyro": np.zeros(3),
        }


class TwinPhysics:
    """The MuJoCo twin behind the servos (imported only here)."""

    def __init__(
        self,
        robot: RobotParams,
        scenario: str | None = None,
        torque_constants: tuple[float, float] | None = None,
    ) -> None:
        from snakeshape.sensing.spec import SensorSpec, ServoSpec
        from snakeshape.sim.twin import MujocoRobot

        # the twin's own servo readings use the bus's torque constants (joints, wheels)
        servo = ServoSpec()
        if torque_constants is not None:
            kj, kw = torque_constants
            servo = ServoSpec(joint_torque_constant=kj, wheel_torque_constant=kw)
        sensors = SensorSpec(servo=servo)

        if scenario is not None:
            from snakeshape.experiments.scenario import load_scenario

            sc = load_scenario(scenario)
            # the terrain and the start pose; belly sensors or not, the bus reads none
            if dataclasses.replace(sc.robot, belly_sensors=robot.belly_sensors) != robot:
                raise EmulatorError(
                    f"scenario {sc.name} is for robot {sc.robot.name}, "
                    f"the hardware file for {robot.name}"
                )
            self.twin = MujocoRobot(
                robot,
                sc.sim,
                sc.terrain,
                sc.head_position,
                sc.head_yaw,
                sc.initial_joint_angles,
                CHUNK_S,
                head_roll=sc.head_roll,
                sensors=sensors,
            )
            settle = sc.settle
        else:
            self.twin = MujocoRobot(robot, period=CHUNK_S, sensors=sensors)
            settle = 0.3
        tw = self.twin
        m, d = tw.model, tw.data
        self.robot = robot
        n, nj = robot.n_wheels, robot.n_joints
        self._act_j = [m.actuator(f"servo{j}").id for j in range(1, nj + 1)]
        self._act_w = [m.actuator(f"motor{j}{s}").id for j in range(1, n + 1) for s in "lr"]
        self._gain = m.actuator_gainprm.copy()
        self._bias = m.actuator_biasprm.copy()
        self._on = np.ones(m.nu, dtype=bool)

        def adr(name: str) -> int:
            return int(m.sensor_adr[m.sensor(name).id])

        self._q = [adr(f"q{j}") for j in range(1, nj + 1)]
        self._dq = [adr(f"dq{j}") for j in range(1, nj + 1)]
        self._wv = [adr(f"wv{j}{s}") for j in range(1, n + 1) for s in "lr"]
        self._wt = [adr(f"wt{j}{s}") for j in range(1, n + 1) for s in "lr"]
        a, g = adr("acc"), adr("gyro")
        self._acc, self._gyro = list(range(a, a + 3)), list(range(g, g + 3))
        self._d = d
        tw.settle(settle)

    def _torque(self, jon: np.ndarray, won: np.ndarray) -> None:
        on = np.ones_like(self._on)
        on[self._act_j] = jon
        on[self._act_w] = won
        if np.array_equal(on, self._on):
            return
        m = self.twin.model
        m.actuator_gainprm[:] = self._gain
        m.actuator_biasprm[:] = self._bias
        off = np.flatnonzero(~on)
        m.actuator_gainprm[off] = 0.0
        m.actuator_biasprm[off] = 0.0
        self._on = on

    def step(
        self, q: np.ndarray, w: np.ndarray, jon: np.ndarray, won: np.ndarray, dt: float
    ) -> None:
        self._torque(jon, won)
        lim = self.robot.joint_limits
        self.twin.send(np.clip(q, -lim, lim), w.reshape(self.robot.n_wheels, 2))
        self.twin.advance()

    def state(self) -> dict[str, np.ndarray]:
        s = self._d.sensordata
        return {
            "q": s[self._q],
            "dq": s[self._dq],
            "w": s[self._wv],
            "tau_j": self._d.actuator_force[self._act_j],
            "tau_w": s[self._wt],
            "acc": s[self._acc],
            "gyro": s[self._gyro],
        }


# ------------------------------------------------------------------ the bus
class BusEmulator:
    """Every servo of a hardware file, their instructions and their physics (no I/O)."""

    def __init__(
        self,
        spec: HardwareSpec,
        physics: str = "twin",
        scenario: str | None = None,
        latency: bool = True,
        clock=time.perf_counter,
    ) -> None:
        if physics not in PHYSICS:
            raise EmulatorError(f"physics must be one of {list(PHYSICS)}, got {physics!r}")
        self.spec, self.hw, self.robot = spec, spec.hardware, spec.robot
        hw = self.hw
        self.byte_s = 10.0 / hw.baud_rate if latency else 0.0
        self.latency = latency
        self.servos: dict[int, Servo] = {}
        for m in hw.motors():
            self.servos[m.id] = Servo(m.id, m.kind, m.index, hw.baud_rate)
        self.joints = [self.servos[s.id] for s in hw.joints]
        self.wheels = [self.servos[s.id] for s in hw.wheels]
        self.imu = self.servos.get(hw.imu_id) if hw.imu == "bus" else None
        self.physics: TwinPhysics | IdealPhysics = (
            TwinPhysics(self.robot, scenario, (hw.joint_torque_constant, hw.torque_constant))
            if physics == "twin"
            else IdealPhysics(self.robot)
        )
        self._clock = clock
        self.t0 = clock()
        self.sim_time = 0.0
        self.stats = {
            "instructions": 0,
            "status_packets": 0,
            "crc_errors": 0,
            "bytes_in": 0,
            "bytes_out": 0,
            "physics_steps": 0,
            "physics_lag_skips": 0,
            "watchdog_stops": 0,
        }
        self._jdir = np.array([s.direction for s in hw.joints], dtype=float)
        self._jzero = np.array([s.zero_offset for s in hw.joints], dtype=float)
        self._jgear = np.array([s.gear_ratio for s in hw.joints], dtype=float)
        self._wdir = np.array([s.direction for s in hw.wheels], dtype=float)
        self._wgear = np.array([s.gear_ratio for s in hw.wheels], dtype=float)
        st = self.physics.state()
        self._jtraj = np.array(st["q"], dtype=float)
        self._wtraj = np.array(st["w"], dtype=float)
        self._tick_ms = 0
        self._write_present()

    # ---------------------------------------------------------- instructions
    def handle(self, pkt: proto.Packet | proto.BadPacket, now: float) -> list[tuple[float, bytes]]:
        """React to one instruction; the status packets to send, each with its return delay."""
        if isinstance(pkt, proto.BadPacket):
            self.stats["crc_errors"] += 1
            s = self.servos.get(pkt.id)
            if s is None or s.silent:
                return []
            return [
                (self._delay(s), proto.encode_status(s.id, s.error_byte(proto.StatusError.CRC)))
            ]
        if pkt.is_status:
            return []
        self.stats["instructions"] += 1
        inst, params = pkt.instruction, pkt.params
        if inst == proto.Instruction.SYNC_READ or inst == proto.Instruction.SYNC_WRITE:
            return self._sync(pkt, now)
        if pkt.id == proto.BROADCAST_ID:
            targets = list(self.servos.values())
        elif pkt.id in self.servos:
            targets = [self.servos[pkt.id]]
        else:
            return []
        out = []
        for s in targets:
            if s.silent:
                continue
            s.last_instruction = now
            reply = self._one(s, inst, params)
            if reply is not None and (
                pkt.id != proto.BROADCAST_ID or inst == proto.Instruction.PING
            ):
                out.append((self._delay(s), reply))
        return out

    def _delay(self, s: Servo) -> float:
        return (
            s.t[ctl.RETURN_DELAY_TIME.address] * units.RETURN_DELAY_UNIT_S if self.latency else 0.0
        )

    def _one(self, s: Servo, inst: int, params: bytes) -> bytes | None:
        if inst == proto.Instruction.PING:
            return proto.encode_status(
                s.id, s.error_byte(), proto.u16(s.get(ctl.MODEL_NUMBER)) + bytes((s.t[6],))
            )
        if inst == proto.Instruction.READ:
            if len(params) != 4:
                return proto.encode_status(s.id, s.error_byte(proto.StatusError.DATA_LENGTH))
            addr, n = proto.from_bytes(params[:2]), proto.from_bytes(params[2:])
            self._materialize(s)
            err, data = s.read(addr, n)
            return proto.encode_status(s.id, err, data)
        if inst == proto.Instruction.WRITE:
            if len(params) < 3:
                return proto.encode_status(s.id, s.error_byte(proto.StatusError.DATA_LENGTH))
            err = s.write(proto.from_bytes(params[:2]), params[2:])
            self._after_write(s)
            return proto.encode_status(s.id, s.error_byte(err))
        if inst == proto.Instruction.REBOOT:
            s.reset()
            s.restart = True
            self._thermal(s)
            return proto.encode_status(s.id, s.error_byte())
        return proto.encode_status(s.id, s.error_byte(proto.StatusError.INSTRUCTION))

    def _sync(self, pkt: proto.Packet, now: float) -> list[tuple[float, bytes]]:
        p = pkt.params
        if len(p) < 4:
            return []
        addr, n = proto.from_bytes(p[:2]), proto.from_bytes(p[2:4])
        out = []
        if pkt.instruction == proto.Instruction.SYNC_READ:
            for dxl_id in p[4:]:
                s = self.servos.get(dxl_id)
                if s is None or s.silent:
                    continue
                s.last_instruction = now
                self._materialize(s)
                err, data = s.read(addr, n)
                out.append((self._delay(s), proto.encode_status(s.id, err, data)))
            return out
        body = p[4:]
        for k in range(0, len(body) - n, n + 1):
            s = self.servos.get(body[k])
            if s is None or s.silent:
                continue
            s.last_instruction = now
            s.write(addr, body[k + 1 : k + 1 + n])
            self._after_write(s)
        return out

    def _after_write(self, s: Servo) -> None:
        if s.get(ctl.PRESENT_TEMPERATURE) >= s.t[ctl.TEMPERATURE_LIMIT.address]:
            s.raise_error(1 << 2)

    # ------------------------------------------------------------- faults
    def silence(self, dxl_id: int, on: bool = True) -> None:
        self._servo(dxl_id).silent = on

    def hardware_error(self, dxl_id: int, bits: int) -> None:
        s = self._servo(dxl_id)
        s.injected_error |= bits
        s.raise_error(bits)

    def temperature(self, dxl_id: int, celsius: float | None) -> None:
        s = self._servo(dxl_id)
        s.temperature_override = celsius
        self._thermal(s)

    def _servo(self, dxl_id: int) -> Servo:
        if dxl_id not in self.servos:
            raise EmulatorError(f"no servo {dxl_id} on the emulated bus")
        return self.servos[dxl_id]

    def _thermal(self, s: Servo) -> None:
        temp = AMBIENT_C if s.temperature_override is None else s.temperature_override
        s.set(ctl.PRESENT_TEMPERATURE, int(round(min(255.0, max(0.0, temp)))))
        if temp >= s.t[ctl.TEMPERATURE_LIMIT.address]:
            s.raise_error(1 << 2)

    def registers(self, dxl_id: int) -> dict[str, int]:
        """The named registers of one servo (for tests and inspection)."""
        s = self._servo(dxl_id)
        self._materialize(s)
        return {
            name.lower(): s.get(reg)
            for name, reg in vars(ctl).items()
            if isinstance(reg, ctl.Reg)
            and name.isupper()
            and reg.address < ctl.TABLE_SIZE
            and name not in ("FEEDBACK", "MONITOR", "IMU_DATA")
        }

    # ------------------------------------------------------------- time
    def tick(self, now: float, max_steps: int = 1_000_000) -> None:
        """Watchdogs, then the physics chunks that wall time asks for (at most ``max_steps``)."""
        for s in self.servos.values():
            wd = s.get(ctl.BUS_WATCHDOG)
            if s.torque and wd > 0 and now - s.last_instruction > wd * units.WATCHDOG_UNIT_S:
                self._watchdog_stop(s)
        target = now - self.t0
        if target - self.sim_time > MAX_LAG_S:
            skipped = int((target - self.sim_time - CHUNK_S) / CHUNK_S)
            self.sim_time += skipped * CHUNK_S
            self.stats["physics_lag_skips"] += 1
        for _ in range(max_steps):
            if self.sim_time + CHUNK_S > target:
                break
            self._step()

    def next_step_in(self, now: float) -> float:
        return max(0.0, self.t0 + self.sim_time + CHUNK_S - now)

    def _watchdog_stop(self, s: Servo) -> None:
        s.set(ctl.BUS_WATCHDOG, -1)
        s.set(ctl.PROFILE_ACCELERATION, 0)
        s.set(ctl.PROFILE_VELOCITY, 0)
        if s.kind == "wheel":
            s.set(ctl.GOAL_VELOCITY, 0)
            self._wtraj[s.index] = 0.0
        elif s.kind == "joint":
            self._materialize(s)
            s.set(ctl.GOAL_POSITION, s.get(ctl.PRESENT_POSITION))
        self.stats["watchdog_stops"] += 1

    def _step(self) -> None:
        """One physics chunk: goals (profile-limited) in, present values out."""
        dt = CHUNK_S
        st = self.physics.state()
        J, W = self.joints, self.wheels
        jon = np.array([s.torque for s in J])
        won = np.array([s.torque for s in W])
        goal_q = units.counts_to_angle(
            np.array([s.get(ctl.GOAL_POSITION) for s in J]), self._jdir, self._jzero, self._jgear
        )
        pv = units.velocity_units_to_speed(
            np.array([s.get(ctl.PROFILE_VELOCITY) for s in J]), 1, self._jgear
        )
        restart = np.array([s.restart for s in J]) | ~jon
        self._jtraj = np.where(restart, st["q"], self._jtraj)
        step = np.where(pv > 0, pv * dt, np.inf)
        self._jtraj = self._jtraj + np.clip(goal_q - self._jtraj, -step, step)
        goal_w = units.velocity_units_to_speed(
            np.array([s.get(ctl.GOAL_VELOCITY) for s in W]), self._wdir, self._wgear
        )
        acc = units.units_to_acceleration(
            np.array([s.get(ctl.PROFILE_ACCELERATION) for s in W]), self._wgear
        )
        wrestart = np.array([s.restart for s in W]) | ~won
        self._wtraj = np.where(wrestart, st["w"], self._wtraj)
        wstep = np.where(acc > 0, acc * dt, np.inf)
        self._wtraj = self._wtraj + np.clip(goal_w - self._wtraj, -wstep, wstep)
        for s in J + W:
            s.restart = False
        self.physics.step(self._jtraj, np.where(won, self._wtraj, 0.0), jon, won, dt)
        self.sim_time += dt
        self.stats["physics_steps"] += 1
        self._write_present()

    def _write_present(self) -> None:
        """Convert the physics state to register values (written lazily, when read)."""
        st = self.physics.state()
        kt, ktj = self.hw.torque_constant, self.hw.joint_torque_constant
        jd, jz, jg, wd, wg = self._jdir, self._jzero, self._jgear, self._wdir, self._wgear
        dq = units.speed_to_velocity_units(st["dq"], jd, jg)
        wv = units.speed_to_velocity_units(st["w"], wd, wg)
        self._present = {
            "pos": units.angle_to_counts(st["q"], jd, jz, jg),
            "jvel": dq,
            "jcur": units.current_to_units(units.torque_to_current(st["tau_j"], ktj, jd, jg)),
            "jtraj": units.angle_to_counts(np.nan_to_num(self._jtraj), jd, jz, jg),
            "wvel": wv,
            "wcur": units.current_to_units(units.torque_to_current(st["tau_w"], kt, wd, wg)),
            "wtraj": units.speed_to_velocity_units(np.nan_to_num(self._wtraj), wd, wg),
        }
        self._tick_ms = int((self.sim_time * 1000.0) % 32768)
        for s in self.servos.values():
            s.stale = True
        if self.imu is not None:
            vals = np.concatenate([st["acc"], st["gyro"]]) * 1000.0
            data = np.rint(vals).astype("<i4").tobytes()
            a = ctl.IMU_DATA.address
            self.imu.t[a : a + len(data)] = data

    def _materialize(self, s: Servo) -> None:
        """Write the latest present values into ``s``'s control table."""
        if not s.stale:
            return
        s.stale = False
        p, i = self._present, s.index
        s.set(ctl.REALTIME_TICK, self._tick_ms)
        if s.kind == "joint":
            lim = s.get(ctl.CURRENT_LIMIT)
            s.set(ctl.PRESENT_POSITION, int(p["pos"][i]))
            s.set(ctl.PRESENT_VELOCITY, int(p["jvel"][i]))
            s.set(ctl.PRESENT_CURRENT, int(np.clip(p["jcur"][i], -lim, lim)))
            s.set(ctl.POSITION_TRAJECTORY, int(p["jtraj"][i]))
            s.set(ctl.MOVING, int(abs(p["jvel"][i]) > 1))
        elif s.kind == "wheel":
            lim = s.get(ctl.CURRENT_LIMIT)
            s.set(ctl.PRESENT_VELOCITY, int(p["wvel"][i]))
            s.set(ctl.PRESENT_CURRENT, int(np.clip(p["wcur"][i], -lim, lim)))
            s.set(ctl.VELOCITY_TRAJECTORY, int(p["wtraj"][i]))
            s.set(ctl.MOVING, int(abs(p["wvel"][i]) > 1))


# ------------------------------------------------------------------ the pty server
def open_pty() -> tuple[int, int, str]:
    """A pseudo-terminal in raw mode: ``(master fd, slave fd, slave path)``."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


def serve(bus: BusEmulator, master: int, control: int | None = None, reply=None, stop=None) -> None:
    """Serve the bus on ``master`` until ``stop()`` is true, EOF on ``control``, or quit.

    ``control`` (a readable fd) carries JSON lines (:data:`COMMANDS`); each is
    answered with one JSON line through ``reply(text)``.
    """
    parser = proto.PacketParser()
    outq: deque[tuple[float, bytes]] = deque()
    bus_free = 0.0
    ctl_buf = b""
    clock = bus._clock
    while stop is None or not stop():
        now = clock()
        bus.tick(now, max_steps=1)  # one chunk, then the port again: answers come first
        while outq and outq[0][0] <= now:
            data = outq.popleft()[1]
            os.write(master, data)
            bus.stats["bytes_out"] += len(data)
            bus.stats["status_packets"] += 1
        wait = min(bus.next_step_in(now), 0.005)
        if outq:
            wait = min(wait, max(0.0, outq[0][0] - now))
        fds = [master] if control is None else [master, control]
        r, _, _ = select.select(fds, [], [], wait)
        if master in r:
            try:
                data = os.read(master, 65536)
            except OSError:
                data = b""
            t = clock()
            bus.stats["bytes_in"] += len(data)
            for pkt in parser.feed(data):
                size = len(pkt.encode()) if isinstance(pkt, proto.Packet) else proto.MIN_PACKET
                done = max(t, bus_free) + size * bus.byte_s  # its last byte arrives
                rel = done
                for delay, status in bus.handle(pkt, done):
                    rel += delay + len(status) * bus.byte_s
                    outq.append((rel, status))
                bus_free = rel
        if control is not None and control in r:
            chunk = os.read(control, 65536)
            if not chunk:
                return
            ctl_buf += chunk
            while b"\n" in ctl_buf:
                line, ctl_buf = ctl_buf.split(b"\n", 1)
                answer, quit_now = _command(bus, line)
                if reply is not None:
                    reply(json.dumps(answer))
                if quit_now:
                    return


COMMANDS = ("silence", "unsilence", "hardware_error", "temperature", "registers", "stats",
            "truth", "quit")  # fmt: skip


def _command(bus: BusEmulator, line: bytes) -> tuple[dict[str, Any], bool]:
    try:
        cmd = json.loads(line)
        op = cmd.get("cmd")
        if op == "silence":
            bus.silence(int(cmd["id"]))
        elif op == "unsilence":
            bus.silence(int(cmd["id"]), False)
        elif op == "hardware_error":
            bus.hardware_error(int(cmd["id"]), int(cmd["bits"]))
        elif op == "temperature":
            v = cmd.get("celsius")
            bus.temperature(int(cmd["id"]), None if v is None else float(v))
        elif op == "registers":
            return {"ok": True, "registers": bus.registers(int(cmd["id"]))}, False
        elif op == "stats":
            return {"ok": True, "stats": dict(bus.stats), "sim_time": bus.sim_time}, False
        elif op == "truth":  # the twin's ground truth, for evaluating a run (never for control)
            twin = getattr(bus.physics, "twin", None)
            if twin is None:
                return {"ok": False, "error": "ideal physics has no ground truth"}, False
            pts = twin.joint_points()
            return {"ok": True, "head": pts[0].tolist(), "tail": pts[-1].tolist()}, False
        elif op == "quit":
            return {"ok": True}, True
        else:
            return {"ok": False, "error": f"unknown command {op!r}; known: {list(COMMANDS)}"}, False
    except (ValueError, KeyError, TypeError, SnakeshapeError) as exc:
        return {"ok": False, "error": str(exc)}, False
    return {"ok": True}, False


# ------------------------------------------------------------------ the handle
def spec_to_dict(spec: HardwareSpec) -> dict[str, Any]:
    """A hardware spec as the dict of a hardware file (None values left out)."""

    def clean(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items() if v is not None}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return {"robot": spec.robot.to_dict(), "hardware": clean(dataclasses.asdict(spec.hardware))}


class Emulator:
    """A running emulator process: its pty, fault injection and register inspection."""

    def __init__(self, proc: subprocess.Popen, port_path: str) -> None:
        self.proc = proc
        self.port_path = port_path
        self._buf = b""

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def request(self, timeout: float = 10.0, **cmd: Any) -> dict[str, Any]:
        """Send one control command and return its answer."""
        if self.proc.poll() is not None:
            raise EmulatorError(f"the emulator exited with status {self.proc.returncode}")
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write((json.dumps(cmd) + "\n").encode())
        self.proc.stdin.flush()
        line = _readline(self.proc.stdout.fileno(), timeout, self)
        answer = json.loads(line)
        if not answer.get("ok"):
            raise EmulatorError(answer.get("error", "command failed"))
        return answer

    def silence(self, dxl_id: int, on: bool = True) -> None:
        """Make a servo answer nothing (a broken cable), or answer again."""
        self.request(cmd="silence" if on else "unsilence", id=dxl_id)

    def hardware_error(self, dxl_id: int, bits: int) -> None:
        """Raise Hardware_Error_Status bits (``0x20`` overload, ``0x04`` overheating, ...)."""
        self.request(cmd="hardware_error", id=dxl_id, bits=bits)

    def temperature(self, dxl_id: int, celsius: float | None) -> None:
        """Set a servo's temperature [°C] (None: ambient again)."""
        self.request(cmd="temperature", id=dxl_id, celsius=celsius)

    def registers(self, dxl_id: int) -> dict[str, int]:
        return self.request(cmd="registers", id=dxl_id)["registers"]

    def stats(self) -> dict[str, Any]:
        return self.request(cmd="stats")

    def truth(self) -> dict[str, Any]:
        """The twin's true head and tail points (evaluation only)."""
        return self.request(cmd="truth")

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(EmulatorError, OSError, ValueError):
                self.request(cmd="quit", timeout=5.0)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


def _readline(fd: int, timeout: float, owner: Emulator) -> bytes:
    deadline = time.monotonic() + timeout
    while b"\n" not in owner._buf:
        left = deadline - time.monotonic()
        r, _, _ = select.select([fd], [], [], max(0.0, left))
        if not r:
            raise EmulatorError(f"the emulator did not answer within {timeout:.0f} s")
        chunk = os.read(fd, 65536)
        if not chunk:
            raise EmulatorError("the emulator closed its output")
        owner._buf += chunk
    line, owner._buf = owner._buf.split(b"\n", 1)
    return line


def start_emulator(
    hw: HardwareSpec | str | Path,
    scenario: str | None = None,
    physics: str = "twin",
    latency: bool = True,
    timeout: float = 60.0,
) -> Emulator:
    """Start an emulator process for ``hw`` (a spec or a hardware file) and wait for its pty.

    ``scenario`` (a built-in name or a scenario file) sets the twin's terrain and
    start pose; ``physics`` is ``"twin"`` or ``"ideal"``; ``latency=False`` answers
    without the modelled wire time.
    """
    spec = load_hardware(hw) if isinstance(hw, str | Path) else hw
    if physics not in PHYSICS:
        raise EmulatorError(f"physics must be one of {list(PHYSICS)}, got {physics!r}")
    cmd = [
        sys.executable,
        "-m",
        "snakeshape.hardware.emulator",
        "--spec-json",
        json.dumps(spec_to_dict(spec)),
        "--control",
        "--physics",
        physics,
    ]
    if scenario is not None:
        cmd += ["--scenario", str(scenario)]
    if not latency:
        cmd.append("--no-latency")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    em = Emulator(proc, "")
    try:
        assert proc.stdout is not None
        line = _readline(proc.stdout.fileno(), timeout, em).decode()
    except EmulatorError:
        proc.kill()
        proc.wait()
        raise
    if not line.startswith("PORT "):
        proc.kill()
        proc.wait()
        raise EmulatorError(f"the emulator did not start: {line}")
    em.port_path = line[5:].strip()
    return em


# ------------------------------------------------------------------ entry point
def build_parser(p: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = p or argparse.ArgumentParser(
        prog="python -m snakeshape.hardware.emulator",
        description="Emulate a DYNAMIXEL bus on a pty.",
    )
    p.add_argument("hardware", nargs="?", help="hardware TOML file (see docs/hardware.md)")
    p.add_argument("--scenario", help="twin's terrain and start pose: built-in name or .toml")
    p.add_argument(
        "--physics",
        choices=PHYSICS,
        default="twin",
        help="twin (MuJoCo, default) or ideal (servos reach their goals)",
    )
    p.add_argument("--no-latency", action="store_true", help="answer without the wire time")
    p.add_argument(
        "--silent",
        type=int,
        action="append",
        default=[],
        metavar="ID",
        help="a servo that never answers (repeatable)",
    )
    p.add_argument("--spec-json", help=argparse.SUPPRESS)
    p.add_argument("--control", action="store_true", help=argparse.SUPPRESS)
    return p


def run(args: argparse.Namespace) -> int:
    """Serve until Ctrl-C (or, with ``--control``, until told to quit)."""
    if args.spec_json:
        spec = hardware_from_dict(json.loads(args.spec_json), "<spec>")
    elif args.hardware:
        spec = load_hardware(args.hardware)
    else:
        raise SnakeshapeError("give the hardware TOML file")
    bus = BusEmulator(spec, args.physics, args.scenario, latency=not args.no_latency)
    for dxl_id in args.silent:
        bus.silence(dxl_id)
    master, slave, path = open_pty()
    bus.t0 = bus._clock()  # the world starts when the port does
    try:
        if args.control:
            out = sys.stdout

            def reply(text: str) -> None:
                out.write(text + "\n")
                out.flush()

            reply(f"PORT {path}")
            serve(bus, master, sys.stdin.fileno(), reply)
        else:
            n = len(bus.servos)
            print(
                f"emulating {n} servos ({args.physics} physics) at {spec.hardware.baud_rate} "
                f"bit/s on {path}  (Ctrl-C to stop)",
                flush=True,
            )
            from snakeshape.signals import terminate_as_interrupt

            try:
                with terminate_as_interrupt():  # SIGTERM ends it like Ctrl-C
                    serve(bus, master)
            except KeyboardInterrupt:
                print("stopped", flush=True)
    finally:
        os.close(slave)
        os.close(master)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except Exception as exc:  # one line for the parent (control) or the person
        if args.control:
            print(f"ERROR {exc}", flush=True)
        else:
            print(f"emulator: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
