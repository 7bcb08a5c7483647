"""TOML spec files: curve specs for ``snakeshape curve`` (schema in the README)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.control.evaluation import EvaluationWeights
from snakeshape.control.local_control import LocalSettings
from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.kinematics.curve import Constant, Curve, Helix, Piece, roll_curvature
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import RobotParams, load_toml_file, robot_from_spec

_SEGMENT_KEYS = {
    "constant": {"type", "length", "kappa_y", "kappa_p", "roll"},
    "helix": {"type", "length", "curvature", "torsion", "phase", "roll"},
}


def _number(table: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{where}.{key} must be a finite number, got {v!r}")
    return float(v)


def check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def segment_from_table(table: Any, where: str) -> Piece:
    """One ``[[segments]]`` entry: a constant piece (default) or a helix."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table, got {table!r}")
    kind = table.get("type", "constant")
    if kind not in _SEGMENT_KEYS:
        raise ConfigError(f"{where}.type must be one of {sorted(_SEGMENT_KEYS)}, got {kind!r}")
    check_keys(table, _SEGMENT_KEYS[kind], where)
    length = _number(table, "length", where)
    if length <= 0:
        raise ConfigError(f"{where}.length must be > 0, got {length}")
    roll = _number(table, "roll", where, 0.0)
    try:
        if kind == "helix":
            return Helix(
                length,
                _number(table, "curvature", where),
                _number(table, "torsion", where),
                _number(table, "phase", where, 0.0) + roll,
            )
        ky, kp = roll_curvature(
            _number(table, "kappa_y", where, 0.0), _number(table, "kappa_p", where, 0.0), roll
        )
        return Constant(length, float(ky), float(kp))
    except SnakeshapeError as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class CurveSpec:
    """A robot, a curve and where its head is (``s_head``)."""

    robot: RobotParams
    curve: Curve
    s_head: float


def curve_spec_from_dict(data: dict[str, Any]) -> CurveSpec:
    check_keys(data, {"robot", "roll", "s_head", "segments"}, "curve spec")
    try:
        robot = robot_from_spec(data.get("robot"))
    except SnakeshapeError as exc:
        raise ConfigError(f"robot: {exc}") from None
    segs = data.get("segments")
    if not isinstance(segs, list) or not segs:
        raise ConfigError("curve spec: needs at least one [[segments]] table")
    pieces = [segment_from_table(t, f"segments[{i}]") for i, t in enumerate(segs)]
    roll = _number(data, "roll", "curve spec", 0.0)
    curve = Curve(pieces, 0.0, roll)
    s_head = _number(data, "s_head", "curve spec", curve.s_end)
    return CurveSpec(robot, curve, s_head)


def load_spec(path: str | Path, parse: Any) -> Any:
    """Read a TOML spec and parse it; errors name the file and the field."""
    data = load_toml_file(path)
    try:
        return parse(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def load_curve_spec(path: str | Path) -> CurveSpec:
    """Read a curve spec TOML file."""
    return load_spec(path, curve_spec_from_dict)


# ------------------------------------------------------------------ preview
@dataclass(frozen=True)
class PreviewSpec:
    """Everything ``snakeshape preview`` needs (schema in the README)."""

    robot: RobotParams
    initial_joint_angles: np.ndarray  # (2n-1,)
    part: DeformingPart
    settings: LocalSettings
    duration: float
    period: float


def joint_vector_from_spec(value: Any, robot: RobotParams, where: str) -> np.ndarray:
    """A full list of 2n-1 angles, or a table ``{joint number = angle}`` (others 0)."""
    if isinstance(value, list):
        if len(value) != robot.n_joints:
            raise ConfigError(f"{where} must list {robot.n_joints} angles, got {len(value)}")
        arr = np.array([_number({"v": v}, "v", f"{where}[{i}]") for i, v in enumerate(value)])
    elif isinstance(value, dict):
        arr = np.zeros(robot.n_joints)
        for k in value:
            if not (isinstance(k, str) and k.isdigit() and 1 <= int(k) <= robot.n_joints):
                raise ConfigError(
                    f"{where}: joint key {k!r} must be a number in 1..{robot.n_joints}"
                )
            arr[int(k) - 1] = _number(value, k, where)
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


def local_settings_from_table(table: Any, where: str = "local") -> LocalSettings:
    """A `[local]` table (preview spec, scenario phase, planner base) as settings."""
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}] must be a table")
    allowed = {"target_point", "gain", "k_v", "weights", "psi_th", "T", "sigma_eps",
               "damping_max", "safety_band", "switch_back_after"}  # fmt: skip
    check_keys(table, allowed, f"[{where}]")
    kw: dict[str, Any] = {}
    for key in ("k_v", "T", "sigma_eps", "damping_max", "safety_band", "switch_back_after"):
        if key in table:
            kw[key] = _number(table, key, where)
    if "gain" in table:
        g = table["gain"]
        kw["gain"] = tuple(g) if isinstance(g, list) else g
    if "target_point" in table:
        tp = table["target_point"]
        if not isinstance(tp, list) or len(tp) != 3:
            raise ConfigError(f"{where}.target_point must be [x, y, z] in metres, got {tp!r}")
        kw["target_point"] = tuple(_number({"v": v}, "v", f"{where}.target_point") for v in tp)
    w = table.get("weights", [1.5, 0.0, 2.0])
    if not isinstance(w, list) or len(w) != 3:
        raise ConfigError(f"{where}.weights must be [a1, a2, a3], got {w!r}")
    try:
        kw["weights"] = EvaluationWeights(
            a1=float(w[0]), a2=float(w[1]), a3=float(w[2]),
            psi_th=_number(table, "psi_th", where, 0.5),
        )  # fmt: skip
        return LocalSettings(**kw)
    except (SnakeshapeError, TypeError, ValueError) as exc:
        raise ConfigError(f"[{where}]: {exc}") from None


def part_from_table(table: Any, robot: RobotParams, where: str = "deforming") -> DeformingPart:
    """A table with front_wheel and rear_wheel as a deforming part."""
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}] must be a table with front_wheel and rear_wheel")
    check_keys(table, {"front_wheel", "rear_wheel"}, f"[{where}]")
    for k in ("front_wheel", "rear_wheel"):
        if k not in table:
            raise ConfigError(f"[{where}]: missing key '{k}'")
        if not isinstance(table[k], int) or isinstance(table[k], bool):
            raise ConfigError(f"[{where}].{k} must be an integer wheel number")
    try:
        return DeformingPart(robot, table["front_wheel"], table["rear_wheel"])
    except SnakeshapeError as exc:
        raise ConfigError(f"[{where}]: {exc}") from None


def preview_spec_from_dict(data: dict[str, Any]) -> PreviewSpec:
    check_keys(
        data,
        {"robot", "initial_joint_angles", "deforming", "local", "duration", "period"},
        "preview spec",
    )
    try:
        robot = robot_from_spec(data.get("robot"))
    except SnakeshapeError as exc:
        raise ConfigError(f"robot: {exc}") from None
    psi0 = joint_vector_from_spec(
        data.get("initial_joint_angles", {}), robot, "initial_joint_angles"
    )
    if "deforming" not in data:
        raise ConfigError("preview spec: missing [deforming] table")
    part = part_from_table(data["deforming"], robot)
    settings = local_settings_from_table(data.get("local", {}))
    duration = _number(data, "duration", "preview spec", settings.T)
    period = _number(data, "period", "preview spec", 0.05)
    if duration <= 0 or period <= 0 or period > duration:
        raise ConfigError(
            f"preview spec: need 0 < period ≤ duration, got period={period}, duration={duration}"
        )
    return PreviewSpec(robot, psi0, part, settings, duration, period)


def load_preview_spec(path: str | Path) -> PreviewSpec:
    """Read a preview spec TOML file."""
    return load_spec(path, preview_spec_from_dict)
