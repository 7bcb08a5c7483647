"""Exception types of snakeshape.

Every error raised for bad user input is a :class:`SnakeshapeError` (a
``ValueError``), and its message names the parameter and the allowed range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


class SnakeshapeError(ValueError):
    """Base class for every error snakeshape raises on bad input."""


class ConfigError(SnakeshapeError):
    """A configuration or spec file is malformed, incomplete or out of range."""


class SimulationError(RuntimeError):
    """The physics simulation diverged or could not be set up."""


def require_finite(name: str, value: float | Iterable[float]) -> None:
    """Raise if ``value`` holds NaN or infinity."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise SnakeshapeError(f"{name} must be finite, got {value!r}")


def require_positive(name: str, value: float) -> float:
    """Return ``float(value)`` if it is a finite number > 0, else raise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SnakeshapeError(f"{name} must be a number > 0, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise SnakeshapeError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_number_fields(
    obj: object, bounds: dict[str, tuple[float, float, str]], table: str
) -> None:
    """Check every field of the frozen dataclass ``obj`` against ``bounds`` and store it as a
    float; ``bounds["Class.field"] = (lo, hi, unit)``; errors name ``table.field`` and the range.
    A field declared ``bool`` must be a bool (no bounds)."""
    import dataclasses
    import numbers

    cls = type(obj).__name__
    for f in dataclasses.fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        if f.type in ("bool", bool):  # a switch, not a number
            if not isinstance(v, bool):
                raise SnakeshapeError(f"{table}.{f.name} must be true or false, got {v!r}")
            continue
        lo, hi, unit = bounds[f"{cls}.{f.name}"]
        rng = f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise SnakeshapeError(f"{table}.{f.name} must be a number in {rng}, got {v!r}")
        x = float(v)
        if not (math.isfinite(x) and lo <= x <= hi):
            raise SnakeshapeError(f"{table}.{f.name} = {x:g} is outside the allowed range {rng}")
        object.__setattr__(obj, f.name, x)
