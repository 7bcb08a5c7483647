"""Closed-loop speed of the twin against bare MuJoCo stepping of the same motion.

Closed loop: :func:`snakeshape.experiments.runner.run_scenario` (the one loop,
controller, driver, robot interface, memory and CSV log; no video), timed from the
loop's first period to its last (model building and settling excluded). Baseline:
the same scenario's model, settled the same way, stepped by bare ``mj_step`` while
replaying the actuator commands the closed loop sent, period by period, so both
simulate the same motion and contacts. The ratio loop/bare is the share of wall
time left to physics (1.0: control, sensing and logging cost nothing); the rest
of a period is the per-period work of controller, sensors and logging.
A third arm runs the same closed loop without log files (``log.csv``, ``log.mcap``;
the memory log stays) to show what writing them costs.
All run interleaved, five times each, in one process, timed in CPU time of this
process (``time.process_time``: less disturbed than wall time by other load on a
shared machine; MuJoCo steps on one thread); the best rate of each is printed.
Run: ``python benchmarks/bench_twin.py``.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
from _timing import environment_line

from snakeshape.experiments.runner import make_twin, run_scenario
from snakeshape.experiments.scenario import load_scenario

SIM_SECONDS = 10.0


class _Recorder:
    """Observer: wall time of the loop alone and the actuator command of every period."""

    def start(self, robot, controller, reading):
        self.robot = robot
        self.ctrl: list[np.ndarray] = []
        self.t0 = time.process_time()

    def record(self, k, reading, cmd, head, driver):
        self.ctrl.append(self.robot.data.ctrl.copy())

    def close(self, error):
        self.wall = time.process_time() - self.t0


def closed(scenario, out: Path | None) -> tuple[float, list[np.ndarray]]:
    """The closed loop's rate; ``out`` None: no log files (the memory log only)."""
    rec = _Recorder()
    r = run_scenario(scenario, out, video=False, extra_observers=(rec,))
    return r.metrics.time_s / rec.wall, rec.ctrl


def bare(scenario, ctrl: list[np.ndarray]) -> float:
    tw = make_twin(scenario)
    m, d, n = tw.model, tw.data, tw.substeps
    t0 = time.process_time()
    for c in ctrl:
        d.ctrl[:] = c
        mujoco.mj_step(m, d, nstep=n)
    return len(ctrl) * scenario.period / (time.process_time() - t0)


def scaled(name: str):
    sc = load_scenario(name)
    total = sum(p.duration for p in sc.phases)
    return replace(sc, phases=tuple(
        replace(p, duration=round(p.duration * SIM_SECONDS / total / sc.period) * sc.period)
        for p in sc.phases))  # fmt: skip


if __name__ == "__main__":
    print(f"environment: {environment_line()}")
    for name in ("flat", "stuck-initial"):
        sc = scaled(name)
        rates: dict[str, list[float]] = {"bare": [], "loop": [], "nolog": []}
        for _ in range(5):
            with tempfile.TemporaryDirectory() as tmp:
                loop_rate, ctrl = closed(sc, Path(tmp))
            rates["loop"].append(loop_rate)
            rates["nolog"].append(closed(sc, None)[0])
            rates["bare"].append(bare(sc, ctrl))
        b, c, q = max(rates["bare"]), max(rates["loop"]), max(rates["nolog"])
        per = (1.0 / c - 1.0 / b) * sc.period * 1e6
        per_q = (1.0 / q - 1.0 / b) * sc.period * 1e6
        print(f"{name:<14s} bare MuJoCo {b:6.1f}x real time   closed loop {c:6.1f}x   "
              f"loop/bare {c / b:5.2f}   per-period work {per:6.0f} µs   "
              f"(without log files: loop/bare {q / b:5.2f}, {per_q:4.0f} µs; "
              f"the CSV and ROS 2 logs {per - per_q:4.0f} µs)")  # fmt: skip
