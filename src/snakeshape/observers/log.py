"""The per-period log: one preallocated table in memory and the same rows in ``log.csv``.

:class:`PeriodLog` turns each period into one row of floats (the columns in
:func:`log_columns`) without allocating per step; :class:`MemoryLog` keeps the rows
in an array sized for the run (its memory is fixed when the run starts);
:class:`CsvLog` writes them to ``log.csv`` in blocks, flushed every 20 periods (a second
at the default 0.05 s period), so an interrupted or failed run keeps what it logged.
Ground-truth columns (the head's true pose, centre of mass, tail, obstacle force) are
NaN on a robot without :class:`~snakeshape.interface.GroundTruth`; the ``est_*`` columns
hold the driver's pose estimate (NaN for a driver without one) and ``pose_error_m`` the
distance between the estimated and the true head point. Progress (``head_distance_m``)
is measured on the true pose where there is one, else on the driver's estimate, else
(a scripted run on hardware) on the log's own odometry estimate (blind, flat ground).
The belly columns (``belly_force_N``, ``belly1..``) hold the reading's belly forces on
a robot with belly sensors; without them the twin's ground truth
(:meth:`~snakeshape.interface.GroundTruth.true_belly_forces`: an evaluation label,
never a reading), else NaN. ``joint_current*`` and ``wheel_current*`` are the servos'
present currents [A] as the reading gives them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.autonomy.travel import HeadTravel
from snakeshape.control.controller import Command, Mode, SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import GroundTruth, Reading, RobotInterface
from snakeshape.kinematics.robot import RobotParams
from snakeshape.kinematics.so3 import quat_from_matrix
from snakeshape.loop import Driver, HeadCommand, PhaseSpan
from snakeshape.mapping.heightmap import FlatGround

_FLAT = FlatGround()


def _tail(robot: RobotParams, psi: np.ndarray, pose: Any) -> np.ndarray:
    from snakeshape.kinematics.robot import forward_kinematics

    q = np.clip(psi, -robot.joint_limits, robot.joint_limits)
    return forward_kinematics(robot, q, pose.position, pose.rotation).points[-1]


MODE_CODE = {Mode.SHAPE_SHIFT: 0.0, Mode.LOCAL: 1.0}
MODE_NAME = {0: Mode.SHAPE_SHIFT.value, 1: Mode.LOCAL.value}


def log_columns(robot: RobotParams) -> list[str]:
    """Column names of the log, in order."""
    nj, n = robot.n_joints, robot.n_wheels
    return (
        ["t", "phase", "mode", "v_c", "kappa_y", "kappa_p", "head_x", "head_y", "head_z",
         "head_qw", "head_qx", "head_qy", "head_qz", "head_distance_m", "commanded_m",
         "com_x", "com_y", "com_z", "tail_x", "obstacle_force_N", "belly_force_N", "d_c_m",
         "V2", "roll_max_deg", "est_x", "est_y", "est_z", "est_yaw", "pose_error_m", "est_tail_x"]
        + [f"e{i}" for i in range(1, 7)]
        + [f"psi{j}" for j in range(1, nj + 1)]
        + [f"psi_cmd{j}" for j in range(1, nj + 1)]
        + [f"wheel_cmd{j}{s}" for j in range(1, n + 1) for s in "lr"]
        + [f"wheel_speed{j}{s}" for j in range(1, n + 1) for s in "lr"]
        + [f"wheel_torque{j}{s}" for j in range(1, n + 1) for s in "lr"]
        + [f"belly{k}" for k in range(1, 2 * n + 1)]
        + [f"joint_current{j}" for j in range(1, nj + 1)]
        + [f"wheel_current{j}{s}" for j in range(1, n + 1) for s in "lr"]
    )  # fmt: skip


class PeriodLog:
    """Fills one row per period; subclasses (or sinks) keep or write it.

    The phase column holds the index of the driver's label in :attr:`labels`.
    """

    def __init__(self, robot: RobotParams, max_steps: int):
        self.robot = robot
        self.columns = log_columns(robot)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self.row = np.full(len(self.columns), math.nan)
        self.labels: list[str] = []
        self._label_ids: dict[str, int] = {}
        self.travel = HeadTravel()
        self._truth: GroundTruth | None = None
        self._odometry: Any = None  # the log's own pose estimate (no truth, no belief)
        # where that estimate starts: the head's known placement (the scenario's)
        self.start_pose: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.eye(3))
        self.start_com = np.full(3, math.nan)  # centre of mass before the first period
        self._period = 0.05
        nj, n = robot.n_joints, robot.n_wheels
        i = self.index
        self._sl_e = slice(i["e1"], i["e1"] + 6)
        self._sl_psi = slice(i["psi1"], i["psi1"] + nj)
        self._sl_cmd = slice(i["psi_cmd1"], i["psi_cmd1"] + nj)
        self._sl_wc = slice(i["wheel_cmd1l"], i["wheel_cmd1l"] + 2 * n)
        self._sl_ws = slice(i["wheel_speed1l"], i["wheel_speed1l"] + 2 * n)
        self._sl_wt = slice(i["wheel_torque1l"], i["wheel_torque1l"] + 2 * n)
        self._sl_b = slice(i["belly1"], i["belly1"] + 2 * n)
        self._sl_jc = slice(i["joint_current1"], i["joint_current1"] + nj)
        self._sl_wi = slice(i["wheel_current1l"], i["wheel_current1l"] + 2 * n)
        self._sl_truth = [i[c] for c in ("com_x", "com_y", "com_z", "tail_x", "obstacle_force_N",
                                         "roll_max_deg")]  # fmt: skip
        if max_steps < 1:
            raise SnakeshapeError(f"a run needs ≥ 1 period, got {max_steps}")
        self.max_steps = int(max_steps)

    # -- observer protocol
    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        self._truth = robot if isinstance(robot, GroundTruth) else None
        self._period = robot.period
        self._odometry = None
        self._odo_pose = None
        pos = self._head_pose(None, reading)[0]
        self._prev_true = None if pos is None or self._truth is None else np.array(pos, dtype=float)
        self.travel.start(None if pos is None else pos)
        self.start_com = self._truth.com().copy() if self._truth is not None else self.start_com

    def _head_pose(
        self, driver: Driver | None, reading: Reading | None = None
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The true head pose (ground truth) if the robot has one, else the driver's
        estimate, else the log's own odometry (robots without truth, drivers without one)."""
        if self._truth is not None:
            return self._truth.true_head_pose()
        b = getattr(driver, "belief", None)
        if b is not None:
            return b.pose.position, b.pose.rotation
        if reading is None:
            return None, None
        if self._odometry is None:
            from snakeshape.estimation.odometry import PoseEstimator

            p0, R0 = self.start_pose
            self._odometry = PoseEstimator(self.robot, None, self._period, p0, R0)
        p = self._odometry.update(reading, _FLAT)
        self._odo_pose = p
        return p.position, p.rotation

    def _buffer(self) -> np.ndarray:
        """The row to fill for this period (subclasses may hand out their storage)."""
        return self.row

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        r, i = self._buffer(), self.index
        v = head.v_c if cmd.mode == Mode.SHAPE_SHIFT else 0.0
        hp, R = self._head_pose(driver, reading)
        if hp is not None and R is not None:
            self.travel.update(hp, R, v * self._period)
        label = driver.label
        lid = self._label_ids.get(label)
        if lid is None:
            lid = self._label_ids[label] = len(self.labels)
            self.labels.append(label)
        r[i["t"]] = k * self._period
        r[i["phase"]] = lid
        r[i["mode"]] = MODE_CODE[cmd.mode]
        r[i["v_c"]] = v
        r[i["kappa_y"]] = head.kappa_y
        r[i["kappa_p"]] = head.kappa_p
        truth = self._truth is not None
        r[i["head_x"] : i["head_x"] + 3] = hp if truth else math.nan
        r[i["head_qw"] : i["head_qw"] + 4] = (
            quat_from_matrix(R) if truth and R is not None else math.nan
        )
        b = getattr(driver, "belief", None)
        est = b.pose if b is not None else self._odo_pose
        if est is not None:
            p = est.position
            r[i["est_x"] : i["est_x"] + 3] = p
            r[i["est_yaw"]] = est.yaw
            # the belief was made from the previous reading: compare it with the truth then
            prev = self._prev_true
            r[i["pose_error_m"]] = (
                float(np.linalg.norm(p - prev)) if truth and b is not None and prev is not None
                else math.nan
            )  # fmt: skip
            # the tail as the robot believes it (what judges a run without ground truth)
            r[i["est_tail_x"]] = (
                math.nan if truth else float(_tail(self.robot, reading.joint_angles, est)[0])
            )
        else:
            r[i["est_x"] : i["est_tail_x"] + 1] = math.nan
        r[i["head_distance_m"]] = self.travel.distance
        r[i["commanded_m"]] = self.travel.commanded
        tr = self._truth
        if tr is not None:
            r[i["com_x"] : i["com_x"] + 3] = tr.com()
            r[i["tail_x"]] = tr.joint_points()[-1, 0]
            r[i["obstacle_force_N"]] = tr.obstacle_force()
            r[i["roll_max_deg"]] = math.degrees(float(np.max(np.abs(tr.roll_angles()))))
        else:
            r[self._sl_truth] = math.nan
        belly = reading.belly_forces
        if belly is None and tr is not None:  # no belly sensors: the twin's label
            belly = tr.true_belly_forces()
        if belly is None:
            r[i["belly_force_N"]] = math.nan
            r[self._sl_b] = math.nan
        else:
            r[i["belly_force_N"]] = float(np.add.reduce(belly))
            r[self._sl_b] = belly
        info = cmd.local
        if info is not None:
            r[self._sl_e] = info.error[:6]  # the first part's (several parts: docs/logs.md)
            r[i["d_c_m"]] = info.d_c
            r[i["V2"]] = info.V2
        else:
            r[self._sl_e] = math.nan
            r[i["d_c_m"]] = math.nan
            r[i["V2"]] = math.nan
        r[self._sl_psi] = reading.joint_angles
        r[self._sl_cmd] = cmd.joint_targets
        r[self._sl_wc] = cmd.wheel_speeds.ravel()
        r[self._sl_ws] = reading.wheel_speeds.ravel()
        r[self._sl_wt] = reading.wheel_torques.ravel()
        r[self._sl_jc] = reading.joint_currents
        r[self._sl_wi] = reading.wheel_currents.ravel()
        if truth and hp is not None:
            self._prev_true = np.array(hp, dtype=float)
        self.emit(k, r)

    def emit(self, k: int, row: np.ndarray) -> None:  # pragma: no cover - overridden
        """Keep or write ``row`` (the row buffer is reused: copy what you keep)."""

    def close(self, error: str | None) -> None:
        """Nothing to release here."""


class MemoryLog(PeriodLog):
    """Every row in a preallocated array (fixed memory for the whole run)."""

    def __init__(self, robot: RobotParams, max_steps: int):
        super().__init__(robot, max_steps)
        self.data = np.full((self.max_steps, len(self.columns)), math.nan)
        self.n = 0

    def _buffer(self) -> np.ndarray:
        # fill the next stored row in place; past the end, a scratch row (not kept)
        return self.data[self.n] if self.n < self.max_steps else self.row

    def emit(self, k: int, row: np.ndarray) -> None:
        if self.n < self.max_steps:
            self.n += 1

    def column(self, name: str) -> np.ndarray:
        """One column over the periods logged so far (a view)."""
        return self.data[: self.n, self.index[name]]

    def block(self, first: str, width: int) -> np.ndarray:
        """``width`` adjacent columns from ``first`` (a view), e.g. all ψ."""
        j = self.index[first]
        return self.data[: self.n, j : j + width]

    def head_pitch(self) -> np.ndarray:
        """The head link's true pitch per period [rad], nose up positive: the angle of its
        x axis above the horizontal, from the logged head quaternion (NaN without one)."""
        q = self.block("head_qw", 4)
        n = np.sqrt(np.sum(q * q, axis=1))
        w, x, y, z = (q[:, k] / n for k in range(4))
        return np.arcsin(np.clip(2.0 * (x * z - w * y), -1.0, 1.0))

    def body_points(self, row: int) -> np.ndarray:
        """World positions of head point, joints and tail at ``row`` (from FK of the log)."""
        from snakeshape.kinematics.robot import forward_kinematics
        from snakeshape.kinematics.so3 import matrix_from_quat

        d = self.data[row]
        i, nj = self.index, self.robot.n_joints
        psi = np.clip(d[i["psi1"] : i["psi1"] + nj], -self.robot.joint_limits,
                      self.robot.joint_limits)  # fmt: skip
        hp = d[i["head_x"] : i["head_x"] + 3]
        q = d[i["head_qw"] : i["head_qw"] + 4]
        if not np.all(np.isfinite(q)):  # no ground truth (hardware): the estimate, if any
            hp = d[i["est_x"] : i["est_x"] + 3]
            yaw = d[i["est_yaw"]]
            q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]) if math.isfinite(
                yaw) else np.array([1.0, 0.0, 0.0, 0.0])  # fmt: skip
        R = matrix_from_quat(q)
        return forward_kinematics(self.robot, psi, np.nan_to_num(hp), R).points

    @property
    def modes(self) -> np.ndarray:
        return self.column("mode")

    def label_spans(self) -> list[PhaseSpan]:
        """Stretches of rows with one driver label (a field run's phases)."""
        ph, mode = self.column("phase"), self.modes
        spans: list[PhaseSpan] = []
        start = 0
        for i in range(1, len(ph) + 1):
            if i == len(ph) or ph[i] != ph[start]:
                m = MODE_NAME[int(mode[start])]
                spans.append(PhaseSpan(self.labels[int(ph[start])], m, start, i))
                start = i
        return spans


class CsvLog:
    """Writes the rows of a :class:`PeriodLog` to ``log.csv`` in blocks.

    Usage: pass it a source log (its ``sink``); rows are buffered and written every
    ``flush_every`` periods and at close, so a failed run keeps its rows.
    """

    def __init__(self, path: Path, columns: list[str], flush_every: int = 20):
        self.path = path
        self.columns = columns
        self.flush_every = max(1, int(flush_every))
        self._buf = np.empty((self.flush_every, len(columns)))
        self._n = 0
        self._phase_col = columns.index("phase")
        self._mode_col = columns.index("mode")
        try:
            self._f = path.open("w", newline="")
            self._f.write(",".join(columns) + "\n")
        except OSError as exc:
            raise SnakeshapeError(f"cannot write {path}: {exc.strerror or exc}") from None
        fmt = ["%g"] * len(columns)  # "%g" is "%.6g", and 2-3x faster to format
        fmt[self._phase_col] = "%d"
        fmt[self._mode_col] = "%s"
        self._fmt = ",".join(fmt) + "\n"
        self.labels: list[str] = []

    def add(self, row: np.ndarray) -> None:
        self._buf[self._n] = row
        self._n += 1
        if self._n == self.flush_every:
            self.flush()

    def flush(self) -> None:
        if self._n == 0 or self._f.closed:
            return
        lines = []
        pc, mc = self._phase_col, self._mode_col
        for row in self._buf[: self._n]:
            vals = row.tolist()
            vals[pc] = int(vals[pc])
            vals[mc] = MODE_NAME[int(vals[mc])]
            lines.append(self._fmt % tuple(vals))
        try:
            self._f.write("".join(lines))
            self._f.flush()
        except OSError as exc:
            self._n = 0
            raise SnakeshapeError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self._n = 0

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if not self._f.closed:
                self._f.close()


class RunLog(MemoryLog):
    """The memory log, also written to ``log.csv`` when ``csv_path`` is given."""

    def __init__(self, robot: RobotParams, max_steps: int, csv_path: Path | None = None):
        super().__init__(robot, max_steps)
        self.csv = CsvLog(csv_path, self.columns) if csv_path is not None else None

    def emit(self, k: int, row: np.ndarray) -> None:
        super().emit(k, row)
        if self.csv is not None:
            self.csv.add(row)

    def close(self, error: str | None) -> None:
        if self.csv is not None:
            self.csv.close()
