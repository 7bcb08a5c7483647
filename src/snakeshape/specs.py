"""TOML spec files: curve specs for ``snakeshape curve`` (schema in the README)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .curve import Constant, Curve, Helix, Piece, roll_curvature
from .errors import ConfigError, SnakeshapeError
from .robot import RobotParams, load_toml_file, robot_from_spec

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


def load_curve_spec(path: str | Path) -> CurveSpec:
    """Read a curve spec TOML file (errors name the file and the field)."""
    data = load_toml_file(path)
    try:
        return curve_spec_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
