"""DynamixelRobot over the emulated bus on a pty: motion, faults, safety, the watchdog."""

import time
from dataclasses import replace

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.hardware.emulator import start_emulator
from snakeshape.hardware.robot import DynamixelRobot, HardwareFault
from snakeshape.interface import RobotInterface

ALL = list(range(1, 18)) + list(range(21, 39))


def _run(bot, q, w, periods):
    reading = None
    for _ in range(periods):
        bot.send(q, w)
        bot.advance()
        reading = bot.read()
    return reading


def _stopped(em, ids=ALL):
    """Every servo (but the silent one) has torque off and no wheel turns.

    The pty hands bytes on asynchronously, so a control command can overtake the
    host's last packets: look again for up to a second.
    """
    for _ in range(20):
        regs = {i: em.registers(i) for i in ids}
        if all(r["torque_enable"] == 0 for r in regs.values()):
            break
        time.sleep(0.05)
    for i, r in regs.items():
        assert r["torque_enable"] == 0, i
        if i >= 21:
            assert r["goal_velocity"] == 0, i


def test_moves_joints_and_wheels_in_the_twin(spec):
    q = np.zeros(17)
    q[[0, 2, 4]] = [0.3, -0.25, 0.2]  # yaw joints (no gravity load)
    w = np.full((9, 2), 2.0)
    with start_emulator(spec, physics="twin") as em:
        with DynamixelRobot(spec, port=em.port_path) as bot:
            assert isinstance(bot, RobotInterface)
            r0 = bot.read()
            assert np.allclose(r0.joint_angles, 0.0, atol=0.05)
            r = _run(bot, q, w, 20)
            assert np.allclose(r.joint_angles[[0, 2, 4]], q[[0, 2, 4]], atol=0.05)
            assert np.allclose(r.wheel_speeds, 2.0, atol=0.1)
            assert r.time > 0.9 and r.belly_forces is None  # no belly sensors on the bus
            assert r.joint_currents.shape == (17,) and r.wheel_currents.shape == (9, 2)
            np.testing.assert_allclose(r.wheel_torques, r.wheel_currents * 1.78)
            t = bot.timing()
            assert t["periods"] == 20 and t["imu_zeros"] and t["jitter_ms"]["p99"] < 20
        _stopped(em)  # close(): torque off, wheels stopped
        assert em.registers(1)["max_position_limit"] == 2048 + round(
            13 * np.pi / 36 / (2 * np.pi) * 4096
        )


def test_overcurrent_ends_the_run(spec):
    joints = list(spec.hardware.joints)
    joints[1] = replace(joints[1], current_limit=0.02)  # joint 2 (pitch) carries weight
    hw = replace(spec.hardware, joints=tuple(joints), overcurrent_time=0.1)
    weak = replace(spec, hardware=hw)
    with start_emulator(weak, physics="twin") as em:
        with pytest.raises(HardwareFault) as e, DynamixelRobot(weak, port=em.port_path) as bot:
            bot.read()
            q = np.zeros(17)
            q[1] = 0.4  # bend pitch joint 2: it lifts (or presses) the head
            _run(bot, q, np.zeros((9, 2)), 20)
        assert str(e.value).startswith("servo 2 (joint 2 (pitch)): current 0.02 A at its limit")
        _stopped(em)


@pytest.fixture
def ideal(fast_spec):
    with start_emulator(fast_spec, physics="ideal") as em:
        yield em


def test_silent_servo_ends_the_run_safely(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        _run(bot, np.zeros(17), np.full((9, 2), 1.0), 3)
        ideal.silence(5)
        with pytest.raises(HardwareFault) as e:
            _run(bot, np.zeros(17), np.full((9, 2), 1.0), 3)
    msg = str(e.value)
    assert msg.startswith("servo 5 (joint 5 (yaw)): stopped answering") and "\n" not in msg
    assert e.value.servo_id == 5 and bot.timing()["fault"] == msg
    _stopped(ideal, [i for i in ALL if i != 5])


def test_overload_ends_the_run_safely(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        _run(bot, np.zeros(17), np.full((9, 2), 1.5), 3)
        ideal.hardware_error(23, 0x20)
        with pytest.raises(
            HardwareFault,
            match=r"^servo 23 \(wheel 2 left\): overload "
            r"\(Hardware_Error_Status 0x20\); wheels stopped",
        ):
            _run(bot, np.zeros(17), np.full((9, 2), 1.5), 3)
    _stopped(ideal)


def test_too_hot_ends_the_run(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        ideal.temperature(12, 74.0)  # above the host's 70 °C, below the servo's own 80 °C
        with pytest.raises(
            HardwareFault, match=r"^servo 12 \(joint 12 \(pitch\)\): temperature 74 °C"
        ):
            _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
    _stopped(ideal)


def test_watchdog_stops_the_wheels_when_the_host_stalls(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        _run(bot, np.zeros(17), np.full((9, 2), 2.0), 3)
        assert ideal.registers(21)["present_velocity"] != 0
        time.sleep(0.3)  # the host stalls: no instruction for 300 ms > the 100 ms watchdog
        for i in (21, 30, 38):
            regs = ideal.registers(i)
            assert regs["bus_watchdog"] == -1 and regs["goal_velocity"] == 0, i
            assert regs["present_velocity"] == 0 and regs["torque_enable"] == 1, i
        with pytest.raises(
            HardwareFault, match=r"^host stalled for \d+ ms, longer than the bus watchdog"
        ):
            bot.send(np.zeros(17), np.full((9, 2), 2.0))
    _stopped(ideal)


def test_commands_are_validated_before_writing(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        bad_q = np.zeros(17)
        bad_q[3] = np.nan
        with pytest.raises(SnakeshapeError, match="NaN"):
            bot.send(bad_q, np.zeros((9, 2)))
        with pytest.raises(SnakeshapeError, match=r"wheel 1 right speed 12.000 rad/s exceeds"):
            bot.send(np.zeros(17), np.array([[0.0, 12.0]] + [[0.0, 0.0]] * 8))
        assert ideal.registers(22)["goal_velocity"] == 0
        bot.e_stop()
        r = _run(bot, np.full(17, 0.2), np.full((9, 2), 3.0), 2)  # latched: held, wheels 0
        assert np.allclose(r.joint_angles, 0.0, atol=0.01) and np.allclose(r.wheel_speeds, 0.0)
        bot.release()
        r = _run(bot, np.full(17, 0.2), np.full((9, 2), 3.0), 2)
        assert np.allclose(r.joint_angles, 0.2, atol=0.01)


def test_exception_in_the_loop_disables_torque(fast_spec, ideal):
    with pytest.raises(KeyboardInterrupt), DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        _run(bot, np.zeros(17), np.full((9, 2), 1.0), 2)
        raise KeyboardInterrupt  # Ctrl-C, or SIGTERM through signals.terminate_as_interrupt
    _stopped(ideal)


def test_missing_servo_refuses_to_start(fast_spec):
    spec = replace(fast_spec, hardware=replace(fast_spec.hardware, bus_watchdog_ms=100))
    with start_emulator(spec, physics="ideal") as em:
        em.silence(30)
        with pytest.raises(
            HardwareFault, match=r"not answering on /dev/pts/\d+: 30 \(wheel 5 right\)"
        ):
            DynamixelRobot(spec, port=em.port_path).open()
        assert em.registers(1)["torque_enable"] == 0


def test_watchdog_must_exceed_two_periods(spec):
    with pytest.raises(
        SnakeshapeError, match="bus_watchdog_ms = 100 must exceed two control periods"
    ):
        DynamixelRobot(spec, period=0.08)


def test_bus_imu_and_scenario_helpers(spec):
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.hardware.robot import hardware_metrics, open_for_scenario

    hw = replace(spec.hardware, imu="bus", imu_id=200)
    imu_spec = replace(spec, hardware=hw)
    with start_emulator(imu_spec, physics="ideal") as em:
        sc = load_scenario("flat")
        with open_for_scenario(imu_spec, sc, port=em.port_path) as bot:
            assert bot.period == sc.period
            r = _run(bot, np.zeros(17), np.zeros((9, 2)), 2)
            assert r.imu_acc == pytest.approx([0.0, 0.0, 9.81]) and not r.imu_gyro.any()
            m = hardware_metrics(bot)["hardware"]
            assert m["imu"] == "bus" and not m["imu_zeros"] and m["servos"] == 35
    assert hardware_metrics(object()) == {}


def _doctor_monitor(bot, dxl_id, data, times):
    """The next ``times`` monitor reads give ``dxl_id``'s status as ``data`` (a stale or
    garbled packet that passed the bus's checks); the servo itself is fine."""
    from snakeshape.hardware.bus import Status

    real = bot.bus.sync_read
    left = [times]

    def sync_read(address, length, ids):
        got = real(address, length, ids)
        if address == 144 and left[0] > 0:
            left[0] -= 1
            got[dxl_id] = Status(bytes(data), 0)
        return got

    bot.bus.sync_read = sync_read


def test_an_impossible_value_once_is_a_read_error_not_a_fault(fast_spec, ideal):
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        _doctor_monitor(bot, 12, b"\xff\xff\xff", 1)  # 6553.5 V, 255 °C
        _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
        _doctor_monitor(bot, 12, b"\x00\x00\x23", 1)  # 0 V
        _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
        _doctor_monitor(bot, 12, b"\x78\x00\x4a", 1)  # 74 °C, but the servo reads 35 °C
        _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
        t = bot.timing()
        assert t["fault"] is None and t["read_errors"] == 3 and t["missed_reads"] >= 3
        assert t["max_temperature_c"] == 35.0 and t["min_voltage_v"] == 12.0
        _doctor_monitor(bot, 12, b"\xff\xff\xff", 2)  # twice in a row: the run ends
        with pytest.raises(HardwareFault, match=r"^servo 12 \(joint 12 \(pitch\)\): unreliable"):
            _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
    _stopped(ideal)


def test_an_alert_bit_needs_the_servos_hardware_error_status(fast_spec, ideal):
    from snakeshape.hardware.bus import Status

    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        real = bot.bus.sync_read
        once = [True]

        def sync_read(address, length, ids):
            got = real(address, length, ids)
            if address == 126 and once[0]:
                once[0] = False
                got[7] = Status(got[7].data, 0x80)  # alert bit, Hardware_Error_Status 0
            return got

        bot.bus.sync_read = sync_read
        _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
        assert bot.timing()["fault"] is None and bot.timing()["read_errors"] == 1


def test_a_servo_that_answers_too_late_is_told_from_a_silent_one(fast_spec, ideal):
    """Its packets come after the timeout (the bus discards them as an earlier read's)."""
    with DynamixelRobot(fast_spec, port=ideal.port_path) as bot:
        bot.read()
        real = bot.bus.sync_read

        def sync_read(address, length, ids):
            got = real(address, length, ids)
            if got.pop(9, None) is not None:  # its answer came, but after the timeout
                bot.bus.late[9] = bot.bus.late.get(9, 0) + 1
            return got

        bot.bus.sync_read = sync_read
        with pytest.raises(HardwareFault, match=r"^servo 9 \(joint 9 \(yaw\)\): answers too late"):
            _run(bot, np.zeros(17), np.zeros((9, 2)), 3)
    _stopped(ideal)
