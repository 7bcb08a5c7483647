"""The recovery inputs exactly as typed: wheels and target p_st read from the page's text.

Every field keeps what the operator typed (a leading minus sign included); the page
reads them all with :func:`read_plan_inputs`, which says in a sentence what is wrong
with each field that cannot be used. While any field is wrong nothing is previewed
or executed: no last valid value is used behind the operator's back.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from snakeshape.control.multi_part import check_parts
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams

__all__ = [
    "TARGET_LIMIT",
    "PlanInputs",
    "format_metres",
    "format_more_parts",
    "read_more_parts",
    "read_plan_inputs",
]

TARGET_LIMIT = 2.0  # [m] |p_st| per coordinate
AXES = ("x", "y", "z")


class PlanInputs(NamedTuple):
    """What the fields say: the part and target when valid, and a sentence per bad field."""

    part: DeformingPart | None
    target: tuple[float, float, float] | None
    problems: dict[str, str]  # field name ("wheels", "p_st x", ...) -> sentence
    #: further deforming parts behind the first, each with its p_st in its own Σ_base
    more: tuple[tuple[DeformingPart, tuple[float, float, float]], ...] = ()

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


MORE_FIELD = "Further parts"
MORE_HELP = "wheels @ x, y, z per part, parts separated by ';', e.g. 5-8 @ 0.09, 0, 0.25"


def format_more_parts(more: tuple[tuple[DeformingPart, tuple[float, float, float]], ...]) -> str:
    """Further parts as the page writes them (:func:`read_more_parts` reads it back)."""
    return "; ".join(
        f"{p.front_wheel}-{p.rear_wheel} @ {', '.join(format_metres(v) for v in t)}"
        for p, t in more
    )


def read_more_parts(
    robot: RobotParams, text: str, first: DeformingPart | None, problems: dict[str, str]
) -> tuple[tuple[DeformingPart, tuple[float, float, float]], ...]:
    """Parse the further-parts field (``5-8 @ 0.09, 0, 0.25; ...``); empty: none.

    Each part must lie behind the one before it (the first: the front/rear fields),
    with at least one joint between them.
    """
    s = str(text).strip()
    if not s:
        return ()
    out = []
    for i, item in enumerate(s.split(";")):
        item = item.strip()
        if not item:
            continue
        where = f"{MORE_FIELD} ({i + 1})"
        wheels, at, point = item.partition("@")
        if not at:
            problems[MORE_FIELD] = f"{where}: {item!r} needs a target: {MORE_HELP}"
            return ()
        a_s, dash, b_s = wheels.strip().partition("-")
        try:
            if not dash:
                raise ValueError
            a, b = int(a_s), int(b_s)
        except ValueError:
            problems[MORE_FIELD] = f"{where}: {wheels.strip()!r} is not wheels like 5-8"
            return ()
        try:
            part = DeformingPart(robot, a, b)
        except SnakeshapeError as exc:
            problems[MORE_FIELD] = f"{where}: wheels {a}-{b}: {exc}"
            return ()
        coords = [c for c in point.replace(",", " ").split() if c]
        local: dict[str, str] = {}
        vals = [_coordinate(c, ax, local) for c, ax in zip(coords, AXES, strict=False)]
        if len(coords) != 3 or local or any(v is None for v in vals):
            why = "; ".join(local.values()) or f"{point.strip()!r} is not three numbers"
            problems[MORE_FIELD] = f"{where}: {why} ({MORE_HELP})"
            return ()
        out.append((part, (float(vals[0]), float(vals[1]), float(vals[2]))))  # type: ignore[arg-type]
    if first is not None and out:
        try:
            check_parts([first, *(p for p, _ in out)])
        except SnakeshapeError as exc:
            problems[MORE_FIELD] = f"{MORE_FIELD}: {exc}"
            return ()
    return tuple(out)


def read_plan_inputs(robot: RobotParams, front: str, rear: str, x: str, y: str,
                     z: str, more: str = "") -> PlanInputs:  # fmt: skip
    """Parse the recovery fields; each bad one gets a sentence an operator understands."""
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
    further = read_more_parts(robot, more, part, problems)
    return PlanInputs(part, target, problems, further)
