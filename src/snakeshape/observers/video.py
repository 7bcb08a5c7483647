"""Video of a run: frames streamed to ``run.mp4`` as they are rendered, plus a snapshot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.control.controller import Command, Mode, SnakeController
from snakeshape.errors import SimulationError
from snakeshape.interface import Reading, RobotInterface
from snakeshape.loop import Driver, HeadCommand


class VideoObserver:
    """Renders the twin every ``every`` periods into ``out/run.mp4``.

    The snapshot (``snapshot.png``) is the last frame of the first local-control
    episode (the arch), else the last frame. Needs the MuJoCo twin (its model and
    data); on another robot, or without offscreen GL, it records the reason in
    :attr:`error` and does nothing.
    """

    def __init__(self, out: Path, every: int = 2):
        self.out, self.every = out, every
        self.recorder: Any = None
        self.error: str | None = None
        self.path: Path | None = None
        self._robot: Any = None
        self._was_local = False
        self._marked = False

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        if not (hasattr(robot, "model") and hasattr(robot, "data")):
            self.error = "video needs the MuJoCo twin"
            return
        from snakeshape.sim.video import VideoRecorder

        try:
            self.recorder = VideoRecorder(robot.model, every=self.every)
            self.recorder.open(self.out / "run.mp4")
        except SimulationError as exc:
            self.recorder, self.error = None, str(exc)
            return
        self._robot = robot

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        rec = self.recorder
        if rec is None:
            return
        robot = self._robot
        try:
            rec.capture(robot.data, np.asarray(robot.com()))
        except SimulationError as exc:
            self.error = str(exc)
            self._stop()
            return
        local = cmd.mode == Mode.LOCAL
        if self._was_local and not local and not self._marked:
            rec.mark_snapshot()
            self._marked = True
        self._was_local = local

    def _stop(self) -> None:
        if self.recorder is not None:
            try:
                self.recorder.close()
            except SimulationError as exc:
                self.error = self.error or str(exc)
            self.recorder = None

    def close(self, error: str | None) -> None:
        rec = self.recorder
        if rec is None:
            return
        try:
            if not self._marked:
                rec.mark_snapshot()
            rec.write_snapshot(self.out / "snapshot.png")
        except SimulationError as exc:
            self.error = str(exc)
        self._stop()
        if (self.out / "run.mp4").exists():
            self.path = self.out / "run.mp4"
