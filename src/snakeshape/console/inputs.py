"""The recovery inputs exactly as typed: wheels and target p_st read from the page's text.

Every field keeps what the operator typed (a leading minus sign included); the page
reads them all with :func:`read_plan_inputs`, which says in a sentence what is wrong
with each field that cannot be used. While any field is wrong nothing is previewed
or executed: no last valid value is used behind the operator's back.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams

__all__ = ["TARGET_LIMIT", "PlanInputs", "format_metres", "read_plan_inputs"]

TARGET_LIMIT = 2.0  # [m] |p_st| per coordinate
AXES = ("x", "y", "z")


class PlanInputs(NamedTuple):
    """What the fields say: the part and target when valid, and a sentence per bad field."""

    part: DeformingPart | None
    target: tuple[float, float, float] | None
    problems: dict[str, str]  # field name ("wheels", "p_st x", ...) -> sentence

    @property
    def ok(self) -> bool:
        return not self.problems


def format_metres(v: float) -> str:
    """A coordinate as the page writes it (mm resolution, the sign kept)."""
    return f"{float(v):.3f}"


def _wheel(text: str, name: str, problems: dict[str, str]) -> int | None:
    s = text.strip()
    try:
        return int(s)
    except ValueError:
        problems[name] = f"{name}: {s!r} is not a wheel number (a whole number)"
        return None


def _coordinate(text: str, axis: str, problems: dict[str, str]) -> float | None:
    s = text.strip().replace("−", "-")  # a typographic minus reads as a minus
    name = f"p_st {axis}"
    try:
        v = float(s)
    except ValueError:
        problems[name] = f"{name}: {s!r} is not a number (metres, e.g. -0.05)"
        return None
    if not math.isfinite(v):
        problems[name] = f"{name}: {s!r} is not a finite number"
        return None
    if abs(v) > TARGET_LIMIT:
        problems[name] = f"{name}: {v:g} m is out of reach; it must lie within ±{TARGET_LIMIT:g} m"
        return None
    return v


def read_plan_inputs(robot: RobotParams, front: str, rear: str, x: str, y: str,
                     z: str) -> PlanInputs:  # fmt: skip
    """Parse the five recovery fields; each bad one gets a sentence an operator understands."""
    problems: dict[str, str] = {}
    a = _wheel(str(front), "Front-end wheel", problems)
    b = _wheel(str(rear), "Rear-end wheel", problems)
    part = None
    if a is not None and b is not None:
        if a >= b:
            problems["wheels"] = (
                f"wheels {a}-{b}: the front-end wheel must lie ahead of the rear-end wheel "
                f"(front < rear, e.g. 3-7)"
            )
        else:
            try:
                part = DeformingPart(robot, a, b)
            except SnakeshapeError as exc:
                problems["wheels"] = f"wheels {a}-{b}: {exc}"
    coords = [_coordinate(str(t), axis, problems) for t, axis in zip((x, y, z), AXES, strict=True)]
    target = None
    if all(c is not None for c in coords):
        target = (float(coords[0]), float(coords[1]), float(coords[2]))  # type: ignore[arg-type]
    return PlanInputs(part, target, problems)
