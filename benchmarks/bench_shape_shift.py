"""One shape shift control step (17 joints + 18 wheels) against a plain baseline.

Baseline: the curve kept as a dense grid (Δs = l/10), shifted with ``np.roll`` and
Eq. 3 integrated joint by joint with ``np.trapz``-style sums, the way a first
script would do it. Run: ``python benchmarks/bench_shape_shift.py``.
"""

from __future__ import annotations

import math

import numpy as np
from _timing import per_call_us, report

from snakeshape.control.shape_shift import ShapeShift
from snakeshape.kinematics.robot import preset_robot

robot = preset_robot("t2-snake-3.1")
dt, v = 0.05, 0.05
ss = ShapeShift(robot, dt=dt, backend="auto")  # compiled when numba is installed
ss_np = ShapeShift(robot, dt=dt, backend="numpy")
k = [0]


def snakeshape_step():
    k[0] += 1
    ss.step(v, 1.5 * math.sin(0.05 * k[0]), 0.8 * math.cos(0.03 * k[0]))


def snakeshape_numpy_step():
    k[0] += 1
    ss_np.step(v, 1.5 * math.sin(0.05 * k[0]), 0.8 * math.cos(0.03 * k[0]))


class PlainGrid:
    def __init__(self):
        self.l = robot.link_length
        self.ds = self.l / 10
        self.n = int(round((robot.n_links + 2) * self.l / self.ds))
        self.ky = np.zeros(self.n)
        self.kp = np.zeros(self.n)
        self.acc = 0.0

    def step(self, v_c, ky, kp):
        self.acc += v_c * dt
        while self.acc >= self.ds:  # shift the grid one cell toward the tail
            self.ky = np.roll(self.ky, -1)
            self.kp = np.roll(self.kp, -1)
            self.ky[-1], self.kp[-1] = ky, kp
            self.acc -= self.ds
        psi = np.empty(robot.n_joints)
        for i in range(1, robot.n_joints + 1):
            c = self.n - 1 - i * 10
            f = self.ky if i % 2 else self.kp
            psi[i - 1] = -np.sum(f[c - 10 : c + 10]) * self.ds
        wheels = np.empty((robot.n_wheels, 2))
        for j in range(1, robot.n_wheels + 1):
            c = self.n - 1 - 2 * j * 10
            kyj = self.ky[c]
            wheels[j - 1] = [
                (1 - robot.wheel_offset * kyj) * v_c,
                (1 + robot.wheel_offset * kyj) * v_c,
            ]
        return np.clip(psi, -robot.joint_limits, robot.joint_limits), wheels / robot.wheel_radius


grid = PlainGrid()


def plain_step():
    k[0] += 1
    grid.step(v, 1.5 * math.sin(0.05 * k[0]), 0.8 * math.cos(0.03 * k[0]))


if __name__ == "__main__":
    res = per_call_us({
        "plain grid baseline": plain_step,
        f"snakeshape ShapeShift.step ({ss.backend})": snakeshape_step,
        "snakeshape ShapeShift.step (numpy)": snakeshape_numpy_step,
    })  # fmt: skip
    report("shape shift step, T² Snake-3.1 (17 joints, 18 wheels)", res, "plain grid baseline")
