"""Writing reports: JSON with numpy values, and an output folder that must be writable."""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.errors import SnakeshapeError


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return _plain(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``data`` as JSON atomically: a temporary file beside ``path``, then
    :func:`os.replace`, so a reader never sees half a file and a failed write
    leaves any earlier version intact.

    Numpy values become plain numbers, NaN ``null`` and infinities ``"inf"``.
    Raises :class:`SnakeshapeError` naming ``path`` when the write fails (disk
    full, folder removed, no permission).
    """
    path = Path(path)
    text = json.dumps(_plain(data), indent=2, allow_nan=False) + "\n"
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
