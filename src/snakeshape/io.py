"""Writing reports: JSON with numpy values, and an output folder that must be writable."""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.errors import SnakeshapeError


def to_plain(x: Any, json_floats: bool = True) -> Any:
    """``x`` as plain values: dataclasses and mappings as dicts, tuples as lists, enums
    as their values, numpy as plain numbers; with ``json_floats`` (JSON has no NaN or
    infinity) NaN becomes ``None`` and infinities ``"inf"``/``"-inf"``."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_plain(getattr(x, f.name), json_floats) for f in dataclasses.fields(x)}
    if isinstance(x, enum.Enum):
        return to_plain(x.value, json_floats)
    if isinstance(x, Mapping):
        return {str(k): to_plain(v, json_floats) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_plain(v, json_floats) for v in x]
    if isinstance(x, np.ndarray):
        return to_plain(x.tolist(), json_floats)
    if isinstance(x, np.generic):
        return to_plain(x.item(), json_floats)
    if json_floats and isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def from_plain_float(v: Any) -> float:
    """Inverse of :func:`to_plain` for a float: ``None`` → NaN, ``"inf"`` → ∞."""
    if v is None:
        return math.nan
    if isinstance(v, str) and v in ("inf", "-inf"):
        return float(v)
    return float(v)


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON atomically: a temporary file beside ``path``, then
    :func:`os.replace`, so a reader never sees half a file and a failed write
    leaves any earlier version intact.

    Numpy values become plain numbers, NaN ``null`` and infinities ``"inf"``.
    Raises :class:`SnakeshapeError` naming ``path`` when the write fails (disk
    full, folder removed, no permission).
    """
    path = Path(path)
    text = json.dumps(to_plain(data), indent=2, allow_nan=False) + "\n"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        reason = exc.strerror or type(exc).__name__
        raise SnakeshapeError(f"{path}: cannot write ({reason})") from None


def check_out(out: str | Path) -> Path:
    """Validate an ``--out`` folder without creating anything.

    It must be an existing writable folder, or a path whose nearest existing
    ancestor is a writable folder (so :func:`prepare_out` can create it).
    Raises :class:`SnakeshapeError` naming the path otherwise.
    """
    if not str(out).strip():
        raise SnakeshapeError("--out must be a folder path, got an empty string")
    p = Path(out)
    if p.exists():
        if not p.is_dir():
            raise SnakeshapeError(f"--out {p}: exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise SnakeshapeError(f"--out {p}: folder is not writable")
        return p
    if p.is_symlink():
        raise SnakeshapeError(f"--out {p}: is a link to nothing")
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise SnakeshapeError(f"--out {p}: cannot create folder ({parent} is not a folder)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SnakeshapeError(f"--out {p}: cannot create folder ({parent} is not writable)")
    return p


def prepare_out(out: str | Path) -> Path:
    """Create the ``--out`` folder (and its parents) if needed; call after validating input."""
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SnakeshapeError(f"--out {p}: cannot create folder ({exc.strerror})") from None
    return p
