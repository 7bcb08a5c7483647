"""The console's session on Dynamixel servos over the emulated bus (no page needed)."""

from __future__ import annotations

import json
import time
from dataclasses import replace

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("dynamixel_sdk")

JOINTS = list(range(1, 18))
WHEELS = list(range(21, 39))


def _wait(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


@pytest.mark.slow
def test_console_drives_the_servos_and_its_e_stop_holds_them(spec, tmp_path):
    """Head commands from the console reach the wheels; Pause is refused (real time);
    the page's E-STOP stops the wheels and holds the joints with torque on, ends the
    run with the cause named, and the metrics and logs are kept."""
    from snakeshape.console.driver import Pause, SetHead
    from snakeshape.console.session import ConsoleSession
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.hardware.emulator import start_emulator
    from snakeshape.loop import HeadCommand

    hw = replace(spec, hardware=replace(spec.hardware, max_missed_reads=5, bus_watchdog_ms=1000))
    sc = load_scenario("flat")
    emu = start_emulator(hw, scenario="flat")
    session = ConsoleSession(sc, tmp_path, report=False, hardware=hw, port=emu.port_path)
    try:
        assert session.knowledge == "blind"  # the hardware file has no range sensor
        session.start()
        _wait(lambda: session.status is not None and session.status.t > 0.5, 120, "no periods")
        session.send(Pause())
        session.send(SetHead(HeadCommand(v_c=0.05)))
        _wait(lambda: emu.registers(21)["goal_velocity"] != 0, 30, "wheels never driven")
        assert session.status is not None and not session.status.paused
        session.e_stop("test button")
        _wait(lambda: session.status is not None and session.status.ended is not None, 30,
              "the e-stop did not end the run")  # fmt: skip
        time.sleep(0.5)  # the wheels coast down
        regs = {i: emu.registers(i) for i in JOINTS + WHEELS}
    finally:
        session.stop()
        emu.close()
    for i in WHEELS:
        assert regs[i]["goal_velocity"] == 0 and regs[i]["torque_enable"] == 1, (i, regs[i])
    for i in JOINTS:  # held: torque on, the goal where the joint is
        assert regs[i]["torque_enable"] == 1, i
        assert abs(regs[i]["goal_position"] - regs[i]["present_position"]) <= 20, (i, regs[i])
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "e-stop (console: test button)" in m["error"], m["error"]
    assert m["hardware"]["fault"].startswith("e-stop"), m["hardware"]
    errors = " ".join(m["console"]["errors"])
    assert "real robot runs in real time" in errors, errors
    assert (tmp_path / "log.csv").exists()
