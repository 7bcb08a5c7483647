"""A driver that plays a scenario's phases: shape shift commands and local control."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from snakeshape.control.controller import Mode, SnakeController
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.loop import HOLD, HeadCommand, PhaseSpan


@dataclass(frozen=True)
class ScriptedPhase:
    """One phase: ``shape_shift`` at a head command, or ``local`` control of a part."""

    name: str
    mode: str
    steps: int
    head: HeadCommand = HOLD
    part: DeformingPart | None = None
    local: LocalSettings | None = None


class ScriptedDriver:
    """Plays ``phases`` in order; a local phase ends with Eq. 17 and shape shift resumes.

    Phase boundaries are step counts, so a phase lasts exactly ``steps`` periods.
    """

    def __init__(self, phases: Sequence[ScriptedPhase]):
        if not phases:
            raise SnakeshapeError("a scripted run needs at least one phase")
        for p in phases:
            if p.steps < 1:
                raise SnakeshapeError(f"phase {p.name!r} lasts {p.steps} periods; needs ≥ 1")
            if p.mode == "local" and (p.part is None or p.local is None):
                raise SnakeshapeError(f"local phase {p.name!r} needs a part and settings")
        self.phases = tuple(phases)
        self._ends = []
        total = 0
        for p in self.phases:
            total += p.steps
            self._ends.append(total)
        self.total_steps = total
        self.index = 0
        self._active = -1

    @property
    def label(self) -> str:
        return self.phases[min(self.index, len(self.phases) - 1)].name

    @property
    def spans(self) -> list[PhaseSpan]:
        out, start = [], 0
        for p, end in zip(self.phases, self._ends, strict=True):
            out.append(PhaseSpan(p.name, p.mode, start, end))
            start = end
        return out

    def start(self, reading: Reading, controller: SnakeController) -> None:
        self.index = 0
        self._active = -1

    def decide(
        self, k: int, t: float, reading: Reading, controller: SnakeController
    ) -> HeadCommand | None:
        while self.index < len(self.phases) and k >= self._ends[self.index]:
            self.index += 1
        if self.index >= len(self.phases):
            if controller.mode is Mode.LOCAL:
                controller.resume_shape_shift()
            return None
        ph = self.phases[self.index]
        if self._active != self.index:
            prev = self.phases[self._active] if self._active >= 0 else None
            if prev is not None and prev.mode == "local":
                controller.resume_shape_shift()
            if ph.mode == "local":
                assert ph.part is not None and ph.local is not None
                controller.start_local(ph.part, ph.local)
            self._active = self.index
        return ph.head
