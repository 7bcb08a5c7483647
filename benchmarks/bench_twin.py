"""Closed-loop real-time factor of the twin against bare MuJoCo stepping of the same model.

Baseline: ``mj_step`` with constant controls (straight, wheels at v/r_w). Closed loop:
the same model driven by :func:`snakeshape.experiments.runner.run_scenario` (the one
loop, controller, driver, robot interface, memory and CSV log; no video). The ratio
loop/bare is the share of wall time left to physics (1.0: control and logging free).
Both run interleaved, three times each, in one process; medians are printed.
Run: ``python benchmarks/bench_twin.py``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.sim.twin import MujocoRobot

SIM_SECONDS = 10.0


def bare(scenario) -> float:
    tw = MujocoRobot(scenario.robot, scenario.sim, scenario.terrain, scenario.head_position)
    tw.data.ctrl[17:] = 0.05 / scenario.robot.wheel_radius
    steps = int(SIM_SECONDS / tw.model.opt.timestep)
    t0 = time.perf_counter()
    mujoco.mj_step(tw.model, tw.data, nstep=steps)
    return SIM_SECONDS / (time.perf_counter() - t0)


class _LoopTimer:
    """Wall time of the loop alone (model building and settling excluded, as in bare)."""

    def start(self, robot, controller, reading):
        self.t0 = time.perf_counter()

    def record(self, k, reading, cmd, head, driver):
        pass

    def close(self, error):
        self.wall = time.perf_counter() - self.t0


def closed(scenario, out) -> float:
    timer = _LoopTimer()
    r = run_scenario(scenario, out, video=False, extra_observers=(timer,))
    return r.metrics.time_s / timer.wall


if __name__ == "__main__":
    from dataclasses import replace

    for name in ("flat", "stuck-initial"):
        sc = load_scenario(name)
        sc = replace(sc, settle=0.0, phases=tuple(
            replace(p, duration=p.duration * SIM_SECONDS / sum(q.duration for q in sc.phases))
            for p in sc.phases))  # fmt: skip
        rates = {"bare": [], "loop": []}
        for _ in range(3):
            rates["bare"].append(bare(sc))
            with tempfile.TemporaryDirectory() as d:
                rates["loop"].append(closed(sc, Path(d)))
        b, c = np.median(rates["bare"]), np.median(rates["loop"])
        print(f"{name:<14s} bare MuJoCo {b:6.1f}x real time   closed loop {c:6.1f}x   "
              f"loop/bare {c / b:5.2f}")  # fmt: skip
