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
