"""Terrains as lists of boxes on a floor (boxes, not height fields: docs/simulation.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_positive


@dataclass(frozen=True)
class Box:
    """An axis-aligned box resting on the floor: centre (x, y) and full sizes [m]."""

    x: float
    y: float
    length: float  # along x
    width: float  # along y
    height: float
    name: str = ""

    def __post_init__(self) -> None:
        for f in ("length", "width", "height"):
            require_positive(f"box {f}", getattr(self, f))
        if not (np.isfinite(self.x) and np.isfinite(self.y)):
            raise SnakeshapeError(f"box position must be finite, got ({self.x}, {self.y})")


@dataclass(frozen=True)
class Terrain:
    """Floor plus boxes; ``kind`` names the generator for reports."""

    boxes: tuple[Box, ...] = field(default_factory=tuple)
    kind: str = "flat"
    friction: float = 1.0

    @cached_property
    def _box_array(self) -> np.ndarray:
        """(m, 5) rows x, y, half length, half width, height."""
        return np.array(
            [(b.x, b.y, b.length / 2, b.width / 2, b.height) for b in self.boxes], dtype=float
        ).reshape(-1, 5)

    def heights(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Terrain height at points ``(x, y)`` (arrays of one shape; 0 on the floor)."""
        xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        b = self._box_array
        if not len(b):
            return np.zeros(np.broadcast(xa, ya).shape)
        inside = (np.abs(xa[..., None] - b[:, 0]) <= b[:, 2]) & (
            np.abs(ya[..., None] - b[:, 1]) <= b[:, 3]
        )
        return np.max(np.where(inside, b[:, 4], 0.0), axis=-1)

    def known(self, x: ArrayLike, y: ArrayLike) -> np.ndarray:
        """Everywhere: the twin's terrain is exact (the oracle's :class:`HeightMap`)."""
        return np.ones(np.broadcast(np.asarray(x), np.asarray(y)).shape, dtype=bool)

    def height_at(self, x: float, y: float = 0.0) -> float:
        h = 0.0
        for b in self.boxes:
            if abs(x - b.x) <= b.length / 2 and abs(y - b.y) <= b.width / 2:
                h = max(h, b.height)
        return h


def flat() -> Terrain:
    return Terrain((), "flat")


def single_step(x: float = 0.5, height: float = 0.09, depth: float = 2.0,
                width: float = 2.0) -> Terrain:  # fmt: skip
    """A step of ``height`` whose edge is at ``x`` (the robot drives along +x)."""
    return Terrain((Box(x + depth / 2, 0.0, depth, width, height, "step"),), "step")


def belly_box(x: float = 0.0, length: float = 0.06, width: float = 0.30,
              height: float = 0.06) -> Terrain:  # fmt: skip
    """An obstacle under the belly (Exp. 4.1)."""
    return Terrain((Box(x, 0.0, length, width, height, "obstacle"),), "belly-box")


def _prisms(levels: np.ndarray, x0: float, cell: float, unit: float) -> tuple[Box, ...]:
    """Square prisms of side ``cell`` from a (rows, cols) grid of height levels (× ``unit``):
    rows along x from ``x0``, columns centred on y = 0; level 0 is the floor (no box)."""
    rows, cols = levels.shape
    y0 = -(cols - 1) / 2 * cell
    return tuple(
        Box(x0 + (i + 0.5) * cell, y0 + j * cell, cell, cell, levels[i, j] * unit, f"p{i}_{j}")
        for i in range(rows)
        for j in range(cols)
        if levels[i, j] > 0
    )


def random_step_field(
    seed: int,
    x0: float = 0.3,
    rows: int = 12,
    cols: int = 7,
    cell: float = 0.09,
    step: float = 0.045,
    max_difference: float = 0.18,
    max_level: int = 4,
) -> Terrain:
    """Random step field of square prisms (paper Sect. 4.2).

    ``rows`` prisms along x starting at ``x0``, ``cols`` across, centred on y = 0;
    heights are multiples of ``step`` (45 mm), neighbouring differences at most
    ``max_difference`` (180 mm); not symmetric. Deterministic per ``seed``.
    """
    require_positive("cell", cell)
    require_positive("step", step)
    if rows < 1 or cols < 1:
        raise SnakeshapeError(f"rows and cols must be ≥ 1, got {rows}, {cols}")
    rng = np.random.default_rng(seed)
    max_jump = int(round(max_difference / step))
    h = np.zeros((rows, cols), dtype=int)
    for i in range(rows):
        for j in range(cols):
            nbr = [h[i - 1, j]] if i else [0]
            if j:
                nbr.append(h[i, j - 1])
            lo = max(0, max(nbr) - max_jump)
            hi = min(max_level, min(nbr) + max_jump)
            h[i, j] = rng.integers(lo, hi + 1) if hi >= lo else lo
    return Terrain(_prisms(h, x0, cell, step), f"step-field-{seed}")


def random_valley_field(
    seed: int,
    x0: float = 0.3,
    rows: int = 12,
    cols: int = 7,
    cell: float = 0.09,
    unit: float = 0.09,
    max_level: int = 2,
    valley_probability: float = 0.35,
    post_probability: float = 0.15,
) -> Terrain:
    """Step field of whole-prism height units with valleys and isolated posts.

    As standard (NIST-style) stepfields, heights are whole units (``unit`` = the
    prism's side, 90 mm: 0, 90 or 180 mm). Along x, rows form a random walk of levels
    (±1 unit per row); with probability ``valley_probability`` a row becomes a
    **valley** (the whole row 2 units below its neighbours, at least 0): the robot
    bridges it between high steps and a link's underside catches on the far edge
    ("crossing valleys via high steps"). Each cell is then raised or lowered by one
    unit with probability ``post_probability``: **small footholds** (a lone post a
    link can come to rest on, wheels off its sides). Neighbouring differences stay
    within 2 units. Deterministic per ``seed``.
    """
    require_positive("cell", cell)
    require_positive("unit", unit)
    if rows < 1 or cols < 1 or max_level < 1:
        raise SnakeshapeError(
            f"rows, cols and max_level must be ≥ 1, got {rows}, {cols}, {max_level}"
        )
    rng = np.random.default_rng(seed)
    level = np.zeros(rows, dtype=int)
    cur = int(rng.integers(0, max_level + 1))
    i = 0
    while i < rows:
        if 0 < i < rows - 1 and rng.random() < valley_probability and cur >= 1:
            level[i] = max(0, cur - 2)  # a valley row between two rows at `cur`
            level[i + 1] = cur
            i += 2
            continue
        cur = int(np.clip(cur + rng.integers(-1, 2), 0, max_level))
        level[i] = cur
        i += 1
    h = np.repeat(level[:, None], cols, axis=1)
    posts = rng.random((rows, cols)) < post_probability
    h = np.where(posts, np.clip(h + rng.choice([-1, 1], size=(rows, cols)), 0, max_level), h)
    return Terrain(_prisms(h, x0, cell, unit), f"valley-field-{seed}")


def random_belly_obstacles(
    seed: int,
    link_length: float = 0.0905,
    first_joint: int = 5,
    last_joint: int = 13,
    two_probability: float = 0.35,
    min_height: float = 0.045,
    max_height: float = 0.08,
    min_length: float = 0.05,
    max_length: float = 0.07,
    width: float = 0.30,
) -> Terrain:
    """Exp. 4.1 at random: one or two boxes under the belly of a straight robot.

    The robot's head starts at x = 0 facing +x, so joint k lies at x = -k l. Each
    box is centred under a joint drawn from ``first_joint..last_joint`` (two boxes at
    least 4 joints apart, with probability ``two_probability``), with a random
    height and length (shorter than ~70 mm so neighbouring wheels cannot reach the
    corner: a genuine stuck state, docs/simulation.md). Deterministic per ``seed``.
    """
    require_positive("link_length", link_length)
    if not 1 <= first_joint <= last_joint:
        raise SnakeshapeError(f"need 1 ≤ first_joint ≤ last_joint, got {first_joint}, {last_joint}")
    rng = np.random.default_rng(seed)
    joints = [int(rng.integers(first_joint, last_joint + 1))]
    if rng.random() < two_probability:
        far = [j for j in range(first_joint, last_joint + 1) if abs(j - joints[0]) >= 4]
        if far:
            joints.append(int(rng.choice(far)))
    boxes = _random_belly_boxes(rng, sorted(joints), link_length, (min_height, max_height),
                                (min_length, max_length), width)  # fmt: skip
    return Terrain(boxes, f"belly-random-{seed}")


def _random_belly_boxes(
    rng: np.random.Generator,
    joints: list[int],
    link_length: float,
    heights: tuple[float, float],
    lengths: tuple[float, float],
    width: float,
) -> tuple[Box, ...]:
    """One box centred under each of ``joints`` (joint k at x = -k l), its height and then
    its length drawn uniformly from ``rng`` box by box (the seeded families' order)."""
    boxes = []
    for i, j in enumerate(joints):
        h = float(rng.uniform(*heights))
        length = float(rng.uniform(*lengths))
        boxes.append(Box(-j * link_length, 0.0, length, width, h, f"obstacle{i + 1}"))
    return tuple(boxes)


def belly_boxes(
    joints: tuple[int, ...] = (5, 11),
    height: float = 0.06,
    length: float = 0.06,
    width: float = 0.30,
    link_length: float = 0.0905,
) -> Terrain:
    """Boxes under the belly of a straight robot whose head is at x = 0 facing +x, one
    centred under each of ``joints`` (joint k at x = -k l): the paper's Fig. 12(a) with
    ``(5, 11)``, two stuck points under two separate parts of the body."""
    require_positive("link_length", link_length)
    if not joints or any(int(j) != j or j < 1 for j in joints):
        raise SnakeshapeError(f"joints must be integers ≥ 1, got {joints!r}")
    boxes = tuple(
        Box(-int(j) * link_length, 0.0, length, width, height, f"obstacle{i + 1}")
        for i, j in enumerate(sorted(joints))
    )
    return Terrain(boxes, "belly-boxes")


def random_double_belly(
    seed: int,
    link_length: float = 0.0905,
    front_joints: tuple[int, int] = (4, 6),
    rear_joints: tuple[int, int] = (10, 12),
    min_height: float = 0.045,
    max_height: float = 0.08,
    min_length: float = 0.05,
    max_length: float = 0.07,
    width: float = 0.30,
) -> Terrain:
    """Two stuck points at once, far apart (the paper's Fig. 12(a)), at random.

    Two boxes under the belly of a straight robot (head at x = 0 facing +x, joint k at
    x = -k l): one under a joint drawn from ``front_joints`` (inclusive), one from
    ``rear_joints``, each with a random height and length as in
    :func:`random_belly_obstacles`. The defaults put one box under each of the two
    disjoint 7-joint parts of the 9-wheel robot (wheels 1-4 and 5-8), ahead of the
    part's last two links (docs/stepfield.md, "Field families", explains the
    choice). Deterministic per ``seed``.
    """
    require_positive("link_length", link_length)
    for name, (lo, hi) in (("front_joints", front_joints), ("rear_joints", rear_joints)):
        if not 1 <= lo <= hi:
            raise SnakeshapeError(f"{name} must be (lo, hi) with 1 ≤ lo ≤ hi, got {(lo, hi)}")
    if rear_joints[0] - front_joints[1] < 4:
        raise SnakeshapeError(
            f"rear_joints must start at least 4 joints behind front_joints' end, "
            f"got {front_joints} and {rear_joints}"
        )
    rng = np.random.default_rng(seed)
    joints = [int(rng.integers(lo, hi + 1)) for lo, hi in (front_joints, rear_joints)]
    boxes = _random_belly_boxes(rng, joints, link_length, (min_height, max_height),
                                (min_length, max_length), width)  # fmt: skip
    return Terrain(boxes, f"belly-double-random-{seed}")
