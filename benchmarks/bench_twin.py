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

Physics inside the loop: the closed loop's ``mj_step`` calls are timed (wall clock,
around each call) and set beside the bare replay's, and beside two bare variants that
test why they differ: 8 MB of memory written between periods (evicts the data
caches) and a few hundred µs of numpy work between periods (runs other code, as the
loop does). The finding (docs/architecture.md, "The loop's cost"): inside the loop
``mj_step`` takes about 10 % longer; numpy work between periods reproduces it, the
evicted data caches do not.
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


class _TimedMujoco:
    """The twin's view of the ``mujoco`` module with ``mj_step`` timed."""

    def __init__(self, mj):
        self._mj = mj
        self.seconds = 0.0
        self.periods = 0

    def mj_step(self, m, d, nstep=1):
        t0 = time.perf_counter()
        self._mj.mj_step(m, d, nstep=nstep)
        self.seconds += time.perf_counter() - t0

    def __getattr__(self, name):
        return getattr(self._mj, name)


class _Recorder:
    """Observer: wall time of the loop alone, the actuator command of every period and
    the time spent in ``mj_step`` inside the loop."""

    def start(self, robot, controller, reading):
        self.robot = robot
        self.ctrl: list[np.ndarray] = []
        self.physics = _TimedMujoco(robot._mj)
        robot._mj = self.physics  # the twin steps through it (settling is not counted)
        self.t0 = time.process_time()

    def record(self, k, reading, cmd, head, driver):
        self.ctrl.append(self.robot.data.ctrl.copy())

    def close(self, error):
        self.wall = time.process_time() - self.t0


def closed(scenario, out: Path | None) -> tuple[float, list[np.ndarray], float]:
    """The closed loop's rate, its commands and its ``mj_step`` time per period [µs];
    ``out`` None: no log files (the memory log only)."""
    rec = _Recorder()
    r = run_scenario(scenario, out, video=False, extra_observers=(rec,))
    return r.metrics.time_s / rec.wall, rec.ctrl, rec.physics.seconds / len(rec.ctrl) * 1e6


_A = np.random.default_rng(0).normal(size=(12, 12))
_BIG = np.zeros(1_000_000)  # 8 MB


def _numpy_work() -> None:
    """A few hundred µs of small numpy calls, like the loop's controller and sensors."""
    for _ in range(20):
        np.linalg.pinv(_A)
        np.clip(_A @ _A, -1.0, 1.0)


def _evict() -> None:
    _BIG.fill(1.0)


def bare(scenario, ctrl: list[np.ndarray], between=None) -> tuple[float, float]:
    """Bare replay: the rate (CPU time), and ``mj_step``'s wall time per period [µs]
    with ``between`` (None, or a function run between periods, not timed)."""
    tw = make_twin(scenario)
    m, d, n = tw.model, tw.data, tw.substeps
    step = 0.0
    t0 = time.process_time()
    for c in ctrl:
        d.ctrl[:] = c
        if between is not None:
            between()
        s0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n)
        step += time.perf_counter() - s0
    rate = len(ctrl) * scenario.period / (time.process_time() - t0)
    return rate, step / len(ctrl) * 1e6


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
        step: dict[str, list[float]] = {"loop": [], "bare": [], "evict": [], "numpy": []}
        for _ in range(5):
            with tempfile.TemporaryDirectory() as tmp:
                loop_rate, ctrl, loop_step = closed(sc, Path(tmp))
            rates["loop"].append(loop_rate)
            step["loop"].append(loop_step)
            rates["nolog"].append(closed(sc, None)[0])
            rate, s = bare(sc, ctrl)
            rates["bare"].append(rate)
            step["bare"].append(s)
            step["evict"].append(bare(sc, ctrl, _evict)[1])
            step["numpy"].append(bare(sc, ctrl, _numpy_work)[1])
        b, c, q = max(rates["bare"]), max(rates["loop"]), max(rates["nolog"])
        per = (1.0 / c - 1.0 / b) * sc.period * 1e6
        per_q = (1.0 / q - 1.0 / b) * sc.period * 1e6
        print(f"{name:<14s} bare MuJoCo {b:6.1f}x real time   closed loop {c:6.1f}x   "
              f"loop/bare {c / b:5.2f}   per-period work {per:6.0f} µs   "
              f"(without log files: loop/bare {q / b:5.2f}, {per_q:4.0f} µs; "
              f"the CSV and ROS 2 logs {per - per_q:4.0f} µs)")  # fmt: skip
        s = {k: min(v) for k, v in step.items()}
        print(f"{'':<14s} mj_step per period: in the loop {s['loop']:5.0f} µs, bare "
              f"{s['bare']:5.0f} µs (×{s['loop'] / s['bare']:4.2f}); bare with 8 MB written "
              f"between periods {s['evict']:5.0f} µs (×{s['evict'] / s['bare']:4.2f}), with "
              f"numpy work between periods {s['numpy']:5.0f} µs (×{s['numpy'] / s['bare']:4.2f}); "
              f"at zero work per period loop/bare would be "
              f"{s['bare'] / s['loop']:4.2f}")  # fmt: skip
