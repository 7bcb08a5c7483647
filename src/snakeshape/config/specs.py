"""TOML spec files: curve specs for ``snakeshape curve``, preview specs for ``snakeshape
preview``, and the tables they share with scenarios (robot, ``[local]``, deforming part).

Every table goes through :func:`snakeshape.config.reader.read_dataclass`; the
file-format dataclasses below (``CurveFile``, ``ConstantSegment``, ...) hold the
defaults of keys that are not fields of a model class. Keys, types, defaults and
ranges: docs/configuration.md.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.autonomy.planner import PlannerSettings
from snakeshape.config.bounds import BOUNDS, check_estimate, estimate_preview_seconds
from snakeshape.config.reader import (
    Custom,
    in_file,
    join,
    read_dataclass,
    read_value,
    register,
    show,
)
from snakeshape.config.toml import load_toml_file
from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.kinematics.curve import Constant, Curve, Helix, Piece, roll_curvature
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import PRESETS, RobotParams

DEFAULT_PRESET = "t2-snake-3.1"


# ------------------------------------------------------------------ robot
def robot_from_spec(value: Any) -> RobotParams:
    """A spec's ``robot`` entry: a preset name or a table (optionally with ``preset``)."""
    return read_robot(value)


def load_robot_toml(path: str | Path) -> RobotParams:
    """Read a robot TOML file (a robot table at the top level); errors name the file."""
    data = load_toml_file(path)
    return in_file(str(path), lambda: read_robot(data, ""))


def save_robot_toml(robot: RobotParams, path: str | Path) -> None:
    """Write ``robot`` as a robot TOML file (:func:`load_robot_toml` reads it back)."""
    import tomli_w

    Path(path).write_text(tomli_w.dumps(robot.to_dict()))


def read_robot(value: Any, where: str = "robot") -> RobotParams:
    """A ``robot`` entry: absent (the T² Snake-3.1), a preset name, or a table.

    A table with ``preset = "..."`` changes that preset's keys; a table without one
    must give every key but ``name`` (nothing is assumed silently).
    """
    if value is None:
        return PRESETS[DEFAULT_PRESET]
    if isinstance(value, str):
        if value not in PRESETS:
            raise ConfigError(
                f"{where}: unknown robot preset {show(value)}; known presets: {sorted(PRESETS)}"
            )
        return PRESETS[value]
    if not isinstance(value, dict):
        raise ConfigError(f"{where} must be a preset name or a table, got {show(value)}")
    table = dict(value)
    preset = table.pop("preset", None)
    if preset is None:
        required = [f.name for f in fields(RobotParams) if f.name != "name"]
        try:
            return read_dataclass(
                RobotParams, table, where, required=required, extra_keys=("preset",)
            )
        except ConfigError as exc:
            if ": missing key" in str(exc):
                raise ConfigError(
                    f"{exc} (or add preset = {DEFAULT_PRESET!r} to take the others from it)"
                ) from None
            raise
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ConfigError(f"{where}.preset must be one of {sorted(PRESETS)}, got {show(preset)}")
    return read_dataclass(RobotParams, table, where, base=PRESETS[preset], extra_keys=("preset",))


# ------------------------------------------------------------------ curve spec
@dataclass(frozen=True)
class CurveFile:
    """Top-level keys of a curve spec (besides ``robot`` and ``[[segments]]``)."""

    roll: float = 0.0
    s_head: float | None = None  # None: the curve's end


@dataclass(frozen=True)
class SegmentType:
    type: str = "constant"


@dataclass(frozen=True)
class ConstantSegment:
    """A ``[[segments]]`` entry of constant curvature (rolled by ``roll``, Eq. 2)."""

    length: float
    kappa_y: float = 0.0
    kappa_p: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class HelixSegment:
    """A ``[[segments]]`` entry with ``type = "helix"``."""

    length: float
    curvature: float
    torsion: float
    phase: float = 0.0
    roll: float = 0.0


def segment_from_table(table: Any, where: str) -> Piece:
    """One ``[[segments]]`` entry: a constant piece (default) or a helix."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, got {show(table)}")
    kind = read_dataclass(SegmentType, {k: v for k, v in table.items() if k == "type"}, where)
    rest = {k: v for k, v in table.items() if k != "type"}
    try:
        if kind.type == "helix":
            h = read_dataclass(HelixSegment, rest, where, extra_keys=("type",))
            return Helix(h.length, h.curvature, h.torsion, h.phase + h.roll)
        c = read_dataclass(ConstantSegment, rest, where, extra_keys=("type",))
        ky, kp = roll_curvature(c.kappa_y, c.kappa_p, c.roll)
        return Constant(c.length, float(ky), float(kp))
    except ConfigError:
        raise
    except SnakeshapeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class CurveSpec:
    """A robot, a curve and where its head is (``s_head``)."""

    robot: RobotParams
    curve: Curve
    s_head: float


def curve_spec_from_dict(data: dict[str, Any]) -> CurveSpec:
    top = read_dataclass(CurveFile, data, "", extra_keys=("robot", "segments"))
    robot = read_robot(data.get("robot"))
    segs = data.get("segments")
    most = BOUNDS["CurveFile.segments"].max_items
    if not isinstance(segs, list) or not segs:
        raise ConfigError("segments: a curve spec needs at least one [[segments]] table")
    if len(segs) > most:
        raise ConfigError(f"segments: at most {most} [[segments]] tables, got {len(segs)}")
    pieces = [segment_from_table(t, f"segments[{i}]") for i, t in enumerate(segs)]
    try:
        curve = Curve(pieces, 0.0, top.roll)
    except SnakeshapeError as exc:
        raise ConfigError(f"segments: {exc}") from None
    s_head = curve.s_end if top.s_head is None else top.s_head
    return CurveSpec(robot, curve, s_head)


def load_spec(path: str | Path, parse: Any) -> Any:
    """Read a TOML spec and parse it; errors name the file and the field."""
    data = load_toml_file(path)
    return in_file(str(path), lambda: parse(data))


def load_curve_spec(path: str | Path) -> CurveSpec:
    """Read a curve spec TOML file."""
    return load_spec(path, curve_spec_from_dict)


# ------------------------------------------------------------------ shared tables
def joint_vector_from_spec(value: Any, robot: RobotParams, where: str) -> np.ndarray:
    """A full list of 2n-1 angles, or a table ``{joint number = angle}`` (others 0)."""
    bound = BOUNDS["joint_angles"]
    if isinstance(value, list):
        if len(value) != robot.n_joints:
            raise ConfigError(f"{where} must list {robot.n_joints} angles, got {len(value)}")
        arr = np.array([read_value(float, v, f"{where}[{i}]", bound) for i, v in enumerate(value)])
    elif isinstance(value, dict):
        arr = np.zeros(robot.n_joints)
        for k, v in value.items():
            if not (
                isinstance(k, str) and k.isascii() and k.isdigit() and 1 <= int(k) <= robot.n_joints
            ):
                raise ConfigError(
                    f"{where}: joint key {show(k)} must be a number in 1..{robot.n_joints}"
                )
            arr[int(k) - 1] = read_value(float, v, join(where, k), bound)
    else:
        raise ConfigError(f"{where} must be a list of angles or a table of joint = angle")
    lim = robot.joint_limits
    bad = np.flatnonzero(np.abs(arr) > lim)
    if bad.size:
        j = int(bad[0])
        raise ConfigError(
            f"{where}: joint {j + 1} = {arr[j]:.3f} rad is outside its limit ±{lim[j]:.3f}"
        )
    return arr


_WEIGHT_KEYS = ("weights", "psi_th")
register(LocalSettings, hidden={"weights", "extra_targets"})


def local_settings_from_table(table: Any, where: str = "local") -> LocalSettings:
    """A ``[local]`` table (preview spec, scenario phase, planner base) as settings.

    ``weights = [a1, a2, a3]`` and ``psi_th`` fill :class:`EvaluationWeights` (Eq. 18-22).
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, got {show(table)}")
    rest = {k: v for k, v in table.items() if k not in _WEIGHT_KEYS}
    wkw: dict[str, Any] = {}
    if "weights" in table:
        a = read_value(tuple[float, float, float], table["weights"], join(where, "weights"),
                       BOUNDS["LocalSettings.weights"])  # fmt: skip
        wkw.update(a1=a[0], a2=a[1], a3=a[2])
    if "psi_th" in table:
        wkw["psi_th"] = read_value(float, table["psi_th"], join(where, "psi_th"),
                                   BOUNDS["LocalSettings.psi_th"])  # fmt: skip
    settings = read_dataclass(LocalSettings, rest, where, extra_keys=_WEIGHT_KEYS)
    try:
        return replace(settings, weights=EvaluationWeights(**wkw)) if wkw else settings
    except SnakeshapeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


register(PlannerSettings, custom={"local": Custom("base", local_settings_from_table)})


@dataclass(frozen=True)
class PartTable:
    """``[deforming]``: the wheels at the ends of the deforming part."""

    front_wheel: int
    rear_wheel: int


def part_from_table(table: Any, robot: RobotParams, where: str = "deforming") -> DeformingPart:
    """A table with front_wheel and rear_wheel as a deforming part."""
    p = read_dataclass(PartTable, table, where)
    try:
        return DeformingPart(robot, p.front_wheel, p.rear_wheel)
    except SnakeshapeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class MorePartTable:
    """``[[more_parts]]``: a further deforming part behind ``[deforming]``, previewed with
    it (several parts at once, docs/method.md §4c); its p_st in its own Σ_base [m]."""

    front_wheel: int
    rear_wheel: int
    target_point: tuple[float, float, float]


# ------------------------------------------------------------------ preview spec
@dataclass(frozen=True)
class PreviewFile:
    """Top-level keys of a preview spec (besides its tables)."""

    duration: float | None = None  # None: the target trajectory's T
    period: float = 0.05


@dataclass(frozen=True)
class PreviewSpec:
    """Everything ``snakeshape preview`` needs (schema in docs/configuration.md)."""

    robot: RobotParams
    initial_joint_angles: np.ndarray  # (2n-1,)
    part: DeformingPart
    settings: LocalSettings
    duration: float
    period: float
    #: further parts behind ``part``, each with its p_st in its own Σ_base
    more: tuple[tuple[DeformingPart, tuple[float, float, float]], ...] = ()


def _more_parts(
    table: Any, robot: RobotParams, first: DeformingPart
) -> tuple[tuple[DeformingPart, tuple[float, float, float]], ...]:
    """``[[more_parts]]`` as (part, p_st) pairs, checked with the first part."""
    from snakeshape.control.multi_part import check_parts

    if table is None:
        return ()
    if not isinstance(table, list):
        raise ConfigError(
            f"more_parts must be an array of tables ([[more_parts]]), got {show(table)}"
        )
    out = []
    for i, t in enumerate(table):
        where = f"more_parts[{i}]"
        p = read_dataclass(MorePartTable, t, where)
        try:
            part = DeformingPart(robot, p.front_wheel, p.rear_wheel)
        except SnakeshapeError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        tp = p.target_point
        out.append((part, (float(tp[0]), float(tp[1]), float(tp[2]))))
    try:
        check_parts([first, *(q for q, _ in out)])
    except SnakeshapeError as exc:
        raise ConfigError(f"more_parts: {exc}") from None
    return tuple(out)


def preview_spec_from_dict(data: dict[str, Any]) -> PreviewSpec:
    """A preview spec; a target trajectory longer than the preview (``T > duration``)
    and a run estimated beyond the computing bound are refused."""
    tables = ("robot", "initial_joint_angles", "deforming", "local", "more_parts")
    top = read_dataclass(PreviewFile, data, "", extra_keys=tables)
    robot = read_robot(data.get("robot"))
    psi0 = joint_vector_from_spec(
        data.get("initial_joint_angles", {}), robot, "initial_joint_angles"
    )
    if "deforming" not in data:
        raise ConfigError("deforming: a preview spec needs a [deforming] table")
    part = part_from_table(data["deforming"], robot)
    more = _more_parts(data.get("more_parts"), robot, part)
    settings = local_settings_from_table(data.get("local", {}))
    duration = settings.T if top.duration is None else top.duration
    if top.period > duration:
        raise ConfigError(f"period = {top.period} s is longer than duration = {duration} s")
    if duration + 1e-9 < settings.T:
        raise ConfigError(
            f"local.T = {settings.T} s is longer than duration = {duration} s: the target "
            "trajectory would be cut off (make duration ≥ T)"
        )
    n_c = part.n_c + sum(q.n_c for q, _ in more)
    est = estimate_preview_seconds(n_c, duration, top.period)
    check_estimate(
        f"preview: {duration / top.period:.0f} steps of {n_c} deforming joints", est,
        "shorten duration or lengthen period",
    )  # fmt: skip
    return PreviewSpec(robot, psi0, part, settings, duration, top.period, more)


def load_preview_spec(path: str | Path) -> PreviewSpec:
    """Read a preview spec TOML file."""
    return load_spec(path, preview_spec_from_dict)
