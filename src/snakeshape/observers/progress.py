"""A progress bar over the periods of a run (tqdm)."""

from __future__ import annotations

from snakeshape.control.controller import Command, SnakeController
from snakeshape.interface import Reading, RobotInterface
from snakeshape.loop import Driver, HeadCommand


class ProgressBar:
    """tqdm bar: one tick per period, the driver's label as its postfix."""

    def __init__(self, total: int, desc: str, every: int = 20):
        self.total, self.desc, self.every = total, desc, max(1, every)
        self._bar = None

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        from tqdm import tqdm

        self._bar = tqdm(total=self.total, desc=self.desc, unit="step", leave=False)

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        if self._bar is not None and k % self.every == 0:
            self._bar.update(self.every)
            self._bar.set_postfix_str(driver.label, refresh=False)

    def close(self, error: str | None) -> None:
        if self._bar is not None:
            self._bar.close()
