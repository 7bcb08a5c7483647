"""Seeded scenarios: the same scenario with its random terrain drawn for another seed."""

from __future__ import annotations

from dataclasses import replace

from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.scenario import GENERATORS, Scenario


def field_scenario(base: Scenario, seed: int) -> Scenario:
    """``base`` with its seeded terrain regenerated for ``seed`` (an integer ≥ 0)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SnakeshapeError(f"seed must be an integer ≥ 0, got {seed!r}")
    kind = next((k for k in GENERATORS if base.terrain.kind.startswith(k)), None)
    if kind is None:
        raise SnakeshapeError(f"scenario {base.name} has no seeded terrain to reseed")
    kw = {**base.terrain_params, "seed": int(seed)}
    terrain = GENERATORS[kind](**kw)
    sc = replace(base, terrain=terrain, name=f"{base.name.split('@')[0]}@{seed}",
                 terrain_params=kw)  # fmt: skip
    if kind in ("belly-random", "belly-double-random"):  # the robot rests on its obstacles
        top = max(b.height for b in terrain.boxes) + sc.sim.link_height / 2 + 0.002
        sc = replace(sc, head_position=(sc.head_position[0], sc.head_position[1], top))
    return sc
