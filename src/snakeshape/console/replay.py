"""Replay a finished run's ``log.csv`` in the console's scene, with a time slider.

Any run folder works: ``snakeshape run``, a study trial, a console session. The
robot and terrain come from ``metrics.json``'s scenario (and seed, for a field
trial), or from the scenario given on the command line. The body is drawn from
the logged joint angles at the logged head pose: the twin's true pose where the
log has it (a replay is evaluation, after the run), else the logged pose estimate
(position and heading: a robot without ground truth); loaded links from the logged
belly forces; the deforming part from the run's local phases (scripted) or
recovery events (field and console runs).
"""

from __future__ import annotations

import csv
import json
import math
import re
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.scenario import Scenario, load_scenario
from snakeshape.interface import Reading
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import BodyPose, forward_kinematics
from snakeshape.kinematics.so3 import matrix_from_quat
from snakeshape.observers.log import MODE_NAME

MODE_CODE = {v: float(k) for k, v in MODE_NAME.items()}


class RunRecord:
    """A run folder: the log as an array, its columns, metrics and scenario."""

    def __init__(self, folder: Path, scenario: str | None = None):
        self.folder = Path(folder)
        path = self.folder / "log.csv"
        if not path.is_file():
            raise SnakeshapeError(f"--replay {folder}: no log.csv there")
        try:
            with path.open(newline="") as f:
                rows = list(csv.reader(f))
        except OSError as exc:
            raise SnakeshapeError(f"{path}: cannot read ({exc.strerror})") from None
        if len(rows) < 2:
            raise SnakeshapeError(f"{path}: no logged period")
        self.columns = rows[0]
        self.index = {c: i for i, c in enumerate(self.columns)}
        for c in ("t", "mode", "head_x", "head_qw", "psi1", "belly1"):
            if c not in self.index:
                raise SnakeshapeError(f"{path}: column {c!r} missing (not a snakeshape log)")
        mc = self.index["mode"]
        data = np.full((len(rows) - 1, len(self.columns)), math.nan)
        for r, row in enumerate(rows[1:]):
            if len(row) != len(self.columns):
                data = data[:r]  # a run cut off mid-line: keep the complete rows
                break
            vals = [MODE_CODE.get(v, math.nan) if j == mc else _num(v) for j, v in enumerate(row)]
            data[r] = vals
        if not len(data):
            raise SnakeshapeError(f"{path}: no complete row")
        self.data = data
        mpath = self.folder / "metrics.json"
        self.metrics: dict[str, Any] = {}
        if mpath.is_file():
            try:
                self.metrics = json.loads(mpath.read_text())
            except (OSError, ValueError) as exc:
                raise SnakeshapeError(f"{mpath}: not readable JSON ({exc})") from None
        self.scenario = self._scenario(scenario)
        nj = sum(1 for c in self.columns if re.fullmatch(r"psi\d+", c))
        if nj != self.scenario.robot.n_joints:
            raise SnakeshapeError(
                f"{path}: {nj} joints logged, but scenario {self.scenario.name} has "
                f"{self.scenario.robot.n_joints}; pass the run's scenario"
            )
        self.parts = self._parts()

    def _scenario(self, name: str | None) -> Scenario:
        if name is not None:
            return load_scenario(name)
        sc_name = self.metrics.get("scenario")
        if not sc_name:
            raise SnakeshapeError(
                f"--replay {self.folder}: no metrics.json naming the scenario; pass SCENARIO"
            )
        sc = load_scenario(str(sc_name))
        seed = self.metrics.get("seed")
        if seed is not None and sc.autonomy is not None:
            from snakeshape.experiments.seeding import field_scenario

            sc = field_scenario(sc, int(seed))
        return sc

    def _parts(self) -> list[tuple[float, float, DeformingPart]]:
        """(start, end, part) of each stretch of local control in the run."""
        robot = self.scenario.robot
        out: list[tuple[float, float, DeformingPart]] = []
        local = {p.name: p for p in self.scenario.phases if p.mode == "local"}
        for ph in self.metrics.get("phases", []):
            p = local.get(ph.get("name"))
            if p is not None:
                out.append((ph["start_s"], ph["end_s"], DeformingPart(robot, p.front_wheel,
                                                                      p.rear_wheel)))  # fmt: skip
        for ev in self.metrics.get("events", []):
            m = re.fullmatch(r"recover (\d+)-(\d+)", str(ev.get("what", "")))
            if m and ev.get("kind") == "recover":
                out.append((ev["t"], math.inf, DeformingPart(robot, int(m[1]), int(m[2]))))
        return sorted(out, key=lambda x: x[0])

    @property
    def t(self) -> np.ndarray:
        return self.data[:, self.index["t"]]

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.index[name]]

    def row_at(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.data) - 1))

    def reading(self, row: int) -> Reading:
        """The logged signals of ``row`` as a reading (what the scene needs)."""
        d, i = self.data[row], self.index
        r = self.scenario.robot
        nj, n = r.n_joints, r.n_wheels
        z = np.zeros((n, 2))
        # the logged belly forces: a reading's or, without belly sensors, the twin's
        # label (a replay is evaluation); NaN (hardware without them): none
        belly = d[i["belly1"] : i["belly1"] + 2 * n]
        return Reading(
            time=float(d[i["t"]]), joint_angles=np.nan_to_num(d[i["psi1"] : i["psi1"] + nj]),
            joint_speeds=np.zeros(nj), wheel_speeds=z, wheel_torques=z, wheel_torque_limit=1.0,
            belly_forces=np.nan_to_num(belly) if np.isfinite(belly).any() else None,
            imu_acc=np.zeros(3), imu_gyro=np.zeros(3), joint_currents=np.zeros(nj),
            wheel_currents=z,
        )  # fmt: skip

    def head_pose(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """The logged head pose of ``row``: the true one where logged, else the estimate
        (position and heading), else the origin, level."""
        d, i = self.data[row], self.index
        hp = d[i["head_x"] : i["head_x"] + 3]
        q = d[i["head_qw"] : i["head_qw"] + 4]
        if np.all(np.isfinite(hp)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5:
            return hp.copy(), matrix_from_quat(q / np.linalg.norm(q))
        if "est_x" in i and "est_yaw" in i:
            ep, yaw = d[i["est_x"] : i["est_x"] + 3], d[i["est_yaw"]]
            if np.all(np.isfinite(ep)) and math.isfinite(yaw):
                c, s = math.cos(yaw), math.sin(yaw)
                return ep.copy(), np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.zeros(3), np.eye(3)

    def body(self, row: int) -> BodyPose:
        """The body of ``row``: FK of the logged joint angles at :meth:`head_pose`."""
        r = self.scenario.robot
        psi = np.clip(self.reading(row).joint_angles, -r.joint_limits, r.joint_limits)
        p, R = self.head_pose(row)
        return forward_kinematics(r, psi, p, R)

    def part_at(self, row: int) -> DeformingPart | None:
        if self.data[row, self.index["mode"]] != 1.0:
            return None
        t = self.t[row]
        hit = None
        for a, b, p in self.parts:
            if a - 1e-6 <= t <= b + 1e-6:
                hit = p
        return hit


def _num(v: str) -> float:
    try:
        return float(v)
    except ValueError:
        return math.nan


class ReplayApp:
    """A page replaying ``folder``'s log: scene, time slider, play/pause, plots."""

    def __init__(self, folder: Path, host: str = "127.0.0.1", port: int = 8080,
                 scenario: str | None = None):  # fmt: skip
        import viser.uplot as up

        from snakeshape.console.plots import scales
        from snakeshape.console.scene import TwinScene
        from snakeshape.remote.serve import open_viser

        self.record = rec = RunRecord(folder, scenario)
        sc = rec.scenario
        self.server, self.served = open_viser(host, port, "snakeshape replay")
        self.host, self.port = host, self.served.port
        rule_force = sc.autonomy.rule.belly_force if sc.autonomy is not None else 4.0
        self.scene = TwinScene(self.server.scene, sc.robot, sc.terrain, sc.sim, rule_force,
                               target=False)  # fmt: skip
        hx, hy, _ = sc.head_position
        self.server.initial_camera.position = (hx - 0.3, hy - 1.6, 0.8)
        self.server.initial_camera.look_at = (hx - 0.7, hy, 0.05)
        gui: Any = self.server.gui
        gui.configure_theme(control_width="large", show_logo=False, show_share_button=False)
        t = rec.t
        self.info = gui.add_markdown(
            f"**Replay** of `{rec.folder}` · scenario {sc.name} · "
            f"{rec.metrics.get('kind', '?')} run, outcome {rec.metrics.get('outcome', '?')}"
        )
        self.status = gui.add_markdown("")
        self.slider = gui.add_slider("Time [s]", float(t[0]), float(t[-1]), sc.period, float(t[0]))
        self.play = gui.add_button_group("Playback", ("Play", "Pause"))
        self.speed = gui.add_dropdown("Speed", ("0.5", "1", "2", "5", "10"), initial_value="1")
        belly = rec.column("belly_force_N")
        self.plot_b = gui.add_uplot((t, belly), (up.Series(label="t [s]"),
                                    up.Series(label="belly force [N]", stroke="red")),
                                    title="belly contact force", height=140,
                                    scales=scales(y=belly))  # fmt: skip
        dc = rec.column("d_c_m")
        self.plot_d = gui.add_uplot((t, dc), (up.Series(label="t [s]"),
                                    up.Series(label="d_c [m]", stroke="orange")),
                                    title="d_c (local control)", height=140,
                                    scales=scales(y=dc))  # fmt: skip
        self.playing = False
        self.slider.on_update(self._on_slider)
        self.play.on_click(self._on_play)
        self._stop = threading.Event()
        self.show(float(t[0]))
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address (with the access token behind the gate)."""
        return self.served.url

    def _on_slider(self, event: Any) -> None:
        t = self.record.t
        v = float(self.slider.value)
        clamped = min(max(v, float(t[0])), float(t[-1])) if math.isfinite(v) else float(t[0])
        if clamped != v:  # a typed time outside the log: back to its edge
            self.slider.value = clamped
            return  # the slider's own callback draws that frame
        self.show(clamped)

    def _on_play(self, event: Any) -> None:
        self.playing = event.target.value == "Play"
        if self.playing and self.slider.value >= self.record.t[-1] - 1e-9:
            self.slider.value = float(self.record.t[0])

    def show(self, t: float) -> int:
        """Draw the logged state at time ``t``; returns the row."""
        rec = self.record
        row = rec.row_at(t)
        reading = rec.reading(row)
        with self.server.atomic():
            self.scene.update(rec.body(row), reading.belly_forces, rec.part_at(row))
        d = rec.data[row]
        mode = MODE_NAME.get(int(d[rec.index["mode"]]), "?")
        dc = d[rec.index["d_c_m"]]
        self.status.content = (
            f"**t = {d[rec.index['t']]:.2f} s** · mode {mode} · belly force "
            f"{d[rec.index['belly_force_N']]:.1f} N"
            + (f" · d_c {dc:.3f} m" if math.isfinite(dc) else "")
            + f" · head travel {d[rec.index['head_distance_m']]:.3f} m"
            + self._pose_error_text(d)
        )
        return row

    def _pose_error_text(self, d: np.ndarray) -> str:
        j = self.record.index.get("pose_error_m")
        if j is None or not math.isfinite(d[j]):
            return ""
        return f" · pose error {1e3 * d[j]:.0f} mm (ground truth)"

    def _loop(self) -> None:
        dt = 0.05
        while not self._stop.wait(dt):
            if not self.playing:
                continue
            try:
                t = float(self.slider.value) + dt * float(self.speed.value)
                if t >= self.record.t[-1]:
                    t, self.playing = float(self.record.t[-1]), False
                self.slider.value = t  # its callback draws the frame
            except Exception:  # a page glitch must not end the replay
                time.sleep(0.2)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.server.stop()
        self.served.close()
