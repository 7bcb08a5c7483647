"""Scenarios: a robot, a world, a start and a sequence of phases, read from TOML.

Built-in scenarios live in ``snakeshape/data/scenarios/*.toml``; a path to any
TOML file with the same schema (README) works too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from snakeshape.config.specs import (
    _number,
    check_keys,
    joint_vector_from_spec,
    local_settings_from_table,
    part_from_table,
)
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.kinematics.robot import RobotParams, load_toml_file, robot_from_spec
from snakeshape.sim.model import SimParams
from snakeshape.sim.terrain import (
    Box,
    Terrain,
    belly_box,
    flat,
    random_belly_obstacles,
    random_step_field,
    single_step,
)

MODES = ("shape_shift", "local")


@dataclass(frozen=True)
class Phase:
    """One phase of a scenario.

    ``shape_shift``: the operator drives the head at ``v_c`` with head curvature
    ``kappa_y``, ``kappa_p``. ``local``: local body shape control of the part
    between ``front_wheel`` and ``rear_wheel`` with ``local`` settings; at its end
    the curve is rebuilt (Eq. 17) and the next phase resumes shape shift.
    """

    name: str
    mode: str
    duration: float
    v_c: float = 0.0
    kappa_y: float = 0.0
    kappa_p: float = 0.0
    front_wheel: int = 0
    rear_wheel: int = 0
    local: LocalSettings | None = None


@dataclass(frozen=True)
class Success:
    """When a run counts as recovered: the last phase moves at ≥ ``resume_ratio`` of
    its commanded distance and the tail passes ``clear_x`` (if given); a phase
    moving less than ``stuck_ratio`` of its command counts as stuck."""

    resume_ratio: float = 0.8
    stuck_ratio: float = 0.2
    clear_x: float | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    robot: RobotParams
    sim: SimParams
    terrain: Terrain
    head_position: tuple[float, float, float]
    head_yaw: float
    initial_joint_angles: Any
    settle: float
    period: float
    phases: tuple[Phase, ...]
    success: Success = field(default_factory=Success)
    terrain_params: dict[str, Any] = field(default_factory=dict)
    autonomy: dict[str, Any] | None = None

    def without_recovery(self) -> Scenario:
        """Local phases replaced by shape shift at the previous phase's command."""
        phases: list[Phase] = []
        last = Phase("drive", "shape_shift", 0.0)
        for p in self.phases:
            if p.mode == "local":
                phases.append(replace(last, name=f"{p.name} (no recovery)", duration=p.duration))
            else:
                phases.append(p)
                last = p
        return replace(self, phases=tuple(phases))

    @property
    def duration(self) -> float:
        return self.settle + sum(p.duration for p in self.phases)


INT_KEYS = ("seed", "rows", "cols", "max_level", "first_joint", "last_joint")
GENERATORS: dict[str, Callable[..., Terrain]] = {
    "step-field": random_step_field,
    "belly-random": random_belly_obstacles,
}


def _terrain_params(table: Any) -> dict[str, Any]:
    """The keyword arguments of a seeded terrain generator (to reseed it later)."""
    if not isinstance(table, dict) or table.get("kind") not in GENERATORS:
        return {}
    out: dict[str, Any] = {}
    for k, v in table.items():
        if k in ("kind", "boxes"):
            continue
        out[k] = int(v) if k in INT_KEYS else float(v)
    return out


def _terrain(table: Any) -> Terrain:
    if table is None:
        return flat()
    if not isinstance(table, dict):
        raise ConfigError("[terrain] must be a table")
    kind = table.get("kind", "flat")
    t = {k: v for k, v in table.items() if k not in ("kind", "boxes")}
    try:
        if kind == "flat":
            check_keys(t, set(), "[terrain] (flat)")
            base = flat()
        elif kind == "belly-box":
            check_keys(t, {"x", "length", "width", "height"}, "[terrain] (belly-box)")
            base = belly_box(**{k: _number(t, k, "terrain") for k in t})
        elif kind == "step":
            check_keys(t, {"x", "height", "depth", "width"}, "[terrain] (step)")
            base = single_step(**{k: _number(t, k, "terrain") for k in t})
        elif kind == "step-field":
            check_keys(t, {"seed", "x0", "rows", "cols", "cell", "step", "max_difference",
                           "max_level"}, "[terrain] (step-field)")  # fmt: skip
            base = random_step_field(**_terrain_params(table))
        elif kind == "belly-random":
            check_keys(t, {"seed", "link_length", "first_joint", "last_joint", "two_probability",
                           "min_height", "max_height", "min_length", "max_length", "width"},
                       "[terrain] (belly-random)")  # fmt: skip
            base = random_belly_obstacles(**_terrain_params(table))
        else:
            raise ConfigError(
                "[terrain].kind must be one of flat, belly-box, step, step-field, belly-random; "
                f"got {kind!r}"
            )
        extra = []
        for i, b in enumerate(table.get("boxes", [])):
            if not isinstance(b, dict):
                raise ConfigError(f"terrain.boxes[{i}] must be a table")
            check_keys(b, {"x", "y", "length", "width", "height", "name"}, f"terrain.boxes[{i}]")
            kw: dict[str, Any] = {
                k: (v if k == "name" else _number(b, k, f"terrain.boxes[{i}]"))
                for k, v in b.items()
            }
            extra.append(Box(**kw))
    except SnakeshapeError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"[terrain]: {exc}") from None
    return Terrain(base.boxes + tuple(extra), base.kind)


def _phase(t: Any, i: int, robot: RobotParams) -> Phase:
    where = f"phases[{i}]"
    if not isinstance(t, dict):
        raise ConfigError(f"{where} must be a table")
    check_keys(t, {"name", "mode", "duration", "v_c", "kappa_y", "kappa_p", "front_wheel",
                   "rear_wheel", "local"}, where)  # fmt: skip
    mode = t.get("mode", "shape_shift")
    if mode not in MODES:
        raise ConfigError(f"{where}.mode must be one of {MODES}, got {mode!r}")
    dur = _number(t, "duration", where)
    if dur <= 0:
        raise ConfigError(f"{where}.duration must be > 0, got {dur}")
    ph = Phase(
        str(t.get("name", f"phase {i + 1}")), mode, dur,
        _number(t, "v_c", where, 0.0), _number(t, "kappa_y", where, 0.0),
        _number(t, "kappa_p", where, 0.0),
    )  # fmt: skip
    if mode == "local":
        part = part_from_table(
            {"front_wheel": t.get("front_wheel"), "rear_wheel": t.get("rear_wheel")}, robot, where
        )
        settings = local_settings_from_table(t.get("local", {}), f"{where}.local")
        ph = replace(ph, front_wheel=part.front_wheel, rear_wheel=part.rear_wheel,
                     local=replace(settings, switch_back_after=None))  # fmt: skip
    return ph


def scenario_from_dict(data: dict[str, Any], name: str) -> Scenario:
    check_keys(data, {"name", "description", "robot", "sim", "terrain", "start", "period",
                      "phases", "success", "autonomy"}, "scenario")  # fmt: skip
    try:
        robot = robot_from_spec(data.get("robot"))
        sim = SimParams.from_dict(data.get("sim", {}))
    except SnakeshapeError as exc:
        raise ConfigError(str(exc)) from None
    terrain = _terrain(data.get("terrain"))
    start = data.get("start", {})
    check_keys(start, {"head_position", "head_yaw", "joint_angles", "settle"}, "[start]")
    hp = start.get("head_position", [0.0, 0.0, robot.wheel_radius + 0.001])
    if not (isinstance(hp, list) and len(hp) == 3):
        raise ConfigError("[start].head_position must be [x, y, z] in metres")
    hp = tuple(_number({"v": v}, "v", "[start].head_position") for v in hp)
    q0 = joint_vector_from_spec(start.get("joint_angles", {}), robot, "[start].joint_angles")
    phases = data.get("phases", [])
    autonomy = data.get("autonomy")
    if autonomy is not None and not isinstance(autonomy, dict):
        raise ConfigError("[autonomy] must be a table")
    if autonomy is None and (not isinstance(phases, list) or not phases):
        raise ConfigError("scenario needs at least one [[phases]] table (or an [autonomy] table)")
    succ = data.get("success", {})
    check_keys(succ, {"resume_ratio", "stuck_ratio", "clear_x"}, "[success]")
    success = Success(
        _number(succ, "resume_ratio", "success", 0.8),
        _number(succ, "stuck_ratio", "success", 0.2),
        _number(succ, "clear_x", "success") if "clear_x" in succ else None,
    )
    period = _number(data, "period", "scenario", 0.05)
    if period <= 0:
        raise ConfigError(f"scenario.period must be > 0, got {period}")
    return Scenario(
        str(data.get("name", name)), str(data.get("description", "")), robot, sim, terrain, hp,
        _number(start, "head_yaw", "[start]", 0.0), q0, _number(start, "settle", "[start]", 1.0),
        period, tuple(_phase(p, i, robot) for i, p in enumerate(phases)), success,
        _terrain_params(data.get("terrain")), autonomy,
    )  # fmt: skip


def builtin_scenarios() -> dict[str, Path]:
    root = resources.files("snakeshape") / "data" / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    known = builtin_scenarios()
    if name_or_path in known:
        path = known[name_or_path]
    else:
        path = Path(name_or_path)
        if path.suffix != ".toml" or not path.exists():
            raise ConfigError(
                f"unknown scenario {name_or_path!r}; built-in: {sorted(known)} "
                f"(or give the path of a scenario .toml file)"
            )
    data = load_toml_file(path)
    try:
        return scenario_from_dict(data, path.stem)
    except ConfigError as exc:
        raise ConfigError(f"{path.name}: {exc}") from None
