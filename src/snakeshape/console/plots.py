"""The page's plot settings: time in seconds, value ranges that gaps cannot blank.

uPlot reads an x axis as dates unless told otherwise, and auto-ranges a value axis
from its data: a NaN (d_c outside local control, belly force of a robot without
belly sensors) makes that range NaN and the plot blank. :func:`scales` gives every
plot ``x`` in plain seconds and each value scale a finite range from the finite
values (the NaN points are left out of the line).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_range", "scales"]


def finite_range(y: np.ndarray, floor: float = 0.0) -> tuple[float, float]:
    """A padded (lo, hi) holding the finite values of ``y`` and ``floor`` ((0, 1) if none)."""
    v = np.asarray(y, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return (min(0.0, floor), max(1.0, floor))
    lo, hi = min(float(v.min()), floor), max(float(v.max()), floor)
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    return (lo - pad if lo < floor else lo, hi + pad)


def scales(**values: np.ndarray) -> dict[str, dict]:
    """uPlot scales: ``x`` in seconds (not dates); one fixed finite range per named value
    scale (``y`` is the default scale of a series)."""
    out: dict[str, dict] = {"x": {"time": False}}
    for key, y in values.items():
        lo, hi = finite_range(y)
        if not (math.isfinite(lo) and math.isfinite(hi)):  # pragma: no cover - guarded above
            lo, hi = 0.0, 1.0
        out[key] = {"auto": False, "range": [lo, hi]}
    return out
