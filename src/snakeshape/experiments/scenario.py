"""Scenarios: a robot, a world, a start and a sequence of phases, read from TOML.

Built-in scenarios live in ``snakeshape/data/scenarios/*.toml``; a path to any
TOML file with the same schema (docs/configuration.md) works too. Every table is
read by :func:`snakeshape.config.reader.read_dataclass` when the file loads, the
``[autonomy]`` table included, so a bad key anywhere fails before any run starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from snakeshape.config.bounds import (
    MAX_PRISMS,
    Bound,
    add_bounds,
    check_estimate,
    estimate_sim_seconds,
)
from snakeshape.config.reader import Custom, in_file, read_call, read_dataclass, register, show
from snakeshape.config.specs import (
    joint_vector_from_spec,
    local_settings_from_table,
    part_from_table,
    read_robot,
)
from snakeshape.config.toml import load_toml_file
from snakeshape.control.local_control import LocalSettings
from snakeshape.drivers.settings import AutonomySettings, autonomy_settings_from_table
from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.estimation.loads import LOAD_BOUNDS, LoadSettings
from snakeshape.estimation.odometry import ESTIMATOR_BOUNDS, EstimatorSettings
from snakeshape.kinematics.robot import RobotParams
from snakeshape.mapping.settings import MAPPING_BOUNDS, MapSettings
from snakeshape.sensing.spec import SensorSpec
from snakeshape.sim.model import SimParams
from snakeshape.sim.terrain import (
    Box,
    Terrain,
    belly_box,
    belly_boxes,
    flat,
    random_belly_obstacles,
    random_double_belly,
    random_step_field,
    random_valley_field,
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


register(Phase, {"local": Custom("local", local_settings_from_table)})


@dataclass(frozen=True)
class Success:
    """When a run counts as recovered: the last phase moves at ≥ ``resume_ratio`` of
    its commanded distance and the tail passes ``clear_x`` (if given); a phase
    moving less than ``stuck_ratio`` of its command counts as stuck."""

    resume_ratio: float = 0.8
    stuck_ratio: float = 0.2
    clear_x: float | None = None


# the onboard layers declare their own ranges (they cannot import config): the reader uses them
add_bounds(
    {
        k: Bound(lo, hi, unit)
        for k, (lo, hi, unit) in {**MAPPING_BOUNDS, **ESTIMATOR_BOUNDS, **LOAD_BOUNDS}.items()
    }
)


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
    autonomy: AutonomySettings | None = None
    head_roll: float = 0.0  # the head link's start roll about its x axis [rad] (π: on its back)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    mapping: MapSettings = field(default_factory=MapSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    loads: LoadSettings = field(default_factory=LoadSettings)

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


# ------------------------------------------------------------------ file schema
@dataclass(frozen=True)
class ScenarioFile:
    """Top-level keys of a scenario file (besides its tables)."""

    name: str = ""  # "": the file name without .toml
    description: str = ""
    period: float = 0.05


@dataclass(frozen=True)
class StartTable:
    """``[start]``: where the robot starts and how long it settles."""

    head_position: tuple[float, float, float] | None = None  # None: on the floor, at 0
    head_yaw: float = 0.0
    head_roll: float = 0.0  # about the head link's x axis [rad]: π/2 on its side, π on its back
    settle: float = 1.0


@dataclass(frozen=True)
class TerrainTable:
    """``[terrain]`` keys common to every kind (the others are the generator's)."""

    kind: str = "flat"
    boxes: tuple[Box, ...] = ()


TABLES = ("robot", "sim", "terrain", "start", "phases", "success", "autonomy", "sensors",
          "mapping", "estimator", "loads")  # fmt: skip
GENERATORS: dict[str, Callable[..., Terrain]] = {
    "step-field": random_step_field,
    "valley-field": random_valley_field,
    "belly-random": random_belly_obstacles,
    "belly-double-random": random_double_belly,
}
TERRAIN_KINDS: dict[str, Callable[..., Terrain]] = {
    "flat": flat,
    "belly-box": belly_box,
    "belly-boxes": belly_boxes,
    "step": single_step,
    **GENERATORS,
}


def _terrain(table: Any) -> tuple[Terrain, dict[str, Any]]:
    """The terrain and, for a seeded generator, its keyword arguments (to reseed it)."""
    if table is None:
        return flat(), {}
    if not isinstance(table, dict):
        raise ConfigError(f"terrain must be a table, got {show(table)}")
    common = read_dataclass(
        TerrainTable, {k: v for k, v in table.items() if k in ("kind", "boxes")}, "terrain"
    )
    make = TERRAIN_KINDS[common.kind]
    rest = {k: v for k, v in table.items() if k not in ("kind", "boxes")}
    kw = read_call(make, rest, "terrain", extra_keys=("kind", "boxes"))
    try:
        base = make(**kw)
    except SnakeshapeError as exc:
        raise ConfigError(f"terrain: {exc}") from None
    n_boxes = len(base.boxes) + len(common.boxes)
    if n_boxes > MAX_PRISMS:
        raise ConfigError(f"terrain: {n_boxes} boxes; at most {MAX_PRISMS}")
    params = kw if common.kind in GENERATORS else {}
    return Terrain(base.boxes + common.boxes, base.kind), params


def _phase(t: Any, i: int, robot: RobotParams, period: float) -> Phase:
    where = f"phases[{i}]"
    if not isinstance(t, dict):
        raise ConfigError(f"{where} must be a table, got {show(t)}")
    table = {"name": f"phase {i + 1}", "mode": "shape_shift", **t}
    ph = read_dataclass(Phase, table, where)
    steps = ph.duration / period
    if steps < 1.0 - 1e-9:
        raise ConfigError(
            f"{where}.duration = {ph.duration} s is shorter than the control period "
            f"({period} s): the phase would not run"
        )
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ConfigError(
            f"{where}.duration = {ph.duration} s is not a whole number of control periods "
            f"({period} s): it would run {round(steps) * period:.6g} s"
        )
    local_only = [k for k in ("front_wheel", "rear_wheel", "local") if k in t]
    if ph.mode == "shape_shift":
        if local_only:
            raise ConfigError(f"{where}: {local_only} apply to mode = 'local' only")
        return ph
    drive_only = [k for k in ("v_c", "kappa_y", "kappa_p") if k in t]
    if drive_only:
        raise ConfigError(f"{where}: {drive_only} apply to mode = 'shape_shift' only")
    part = part_from_table({k: t[k] for k in ("front_wheel", "rear_wheel") if k in t}, robot, where)
    settings = ph.local or LocalSettings()
    return replace(ph, front_wheel=part.front_wheel, rear_wheel=part.rear_wheel,
                   local=replace(settings, switch_back_after=None))  # fmt: skip


def scenario_from_dict(data: dict[str, Any], name: str) -> Scenario:
    """A scenario from a parsed TOML document; ``name`` if the file gives none."""
    top = read_dataclass(ScenarioFile, data, "", extra_keys=TABLES)
    robot = read_robot(data.get("robot"))
    sim = read_dataclass(SimParams, data.get("sim", {}), "sim")
    if top.period < sim.timestep - 1e-12:
        raise ConfigError(
            f"period = {top.period} s is shorter than sim.timestep = {sim.timestep} s"
        )
    terrain, terrain_params = _terrain(data.get("terrain"))
    start_t = data.get("start", {})
    start = read_dataclass(StartTable, start_t, "start", extra_keys=("joint_angles",))
    q0 = joint_vector_from_spec(
        start_t.get("joint_angles", {}) if isinstance(start_t, dict) else {}, robot,
        "start.joint_angles",
    )  # fmt: skip
    hp = start.head_position or (0.0, 0.0, robot.wheel_radius + 0.001)
    autonomy = None
    if "autonomy" in data:
        autonomy = autonomy_settings_from_table(data["autonomy"], "autonomy")
    phases_t = data.get("phases", [])
    if not isinstance(phases_t, list):
        raise ConfigError("phases must be an array of [[phases]] tables")
    if autonomy is None and not phases_t:
        raise ConfigError("phases: a scenario needs at least one [[phases]] table (or [autonomy])")
    if autonomy is not None and phases_t:
        raise ConfigError("phases: a field scenario ([autonomy]) takes no [[phases]]")
    if len(phases_t) > 1000:
        raise ConfigError(f"phases: at most 1000 [[phases]] tables, got {len(phases_t)}")
    phases = tuple(_phase(p, i, robot, top.period) for i, p in enumerate(phases_t))
    success = read_dataclass(Success, data.get("success", {}), "success")
    sim_s = start.settle + (
        autonomy.time_limit if autonomy is not None else sum(p.duration for p in phases)
    )
    est = estimate_sim_seconds(robot.n_wheels, sim_s, sim.timestep, top.period)
    check_estimate(
        f"scenario: {sim_s:.0f} s simulated at {sim.timestep} s steps with {robot.n_wheels} wheels",
        est, "shorten the phases (or autonomy.time_limit), raise sim.timestep or the period",
    )  # fmt: skip
    sensors = read_dataclass(SensorSpec, data.get("sensors", {}), "sensors")
    mapping = read_dataclass(MapSettings, data.get("mapping", {}), "mapping")
    estimator = read_dataclass(EstimatorSettings, data.get("estimator", {}), "estimator")
    loads = read_dataclass(LoadSettings, data.get("loads", {}), "loads")
    return Scenario(
        top.name or name, top.description, robot, sim, terrain, hp, start.head_yaw, q0,
        start.settle, top.period, phases, success, terrain_params, autonomy, start.head_roll,
        sensors, mapping, estimator, loads,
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
    return in_file(path.name, lambda: scenario_from_dict(data, path.stem))
