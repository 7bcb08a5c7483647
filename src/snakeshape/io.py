"""Writing reports: JSON with numpy values, and an output folder that must be writable."""

from __future__ import annotations

import json
import math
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
    path.write_text(json.dumps(_plain(data), indent=2) + "\n")


def prepare_out(out: str | Path) -> Path:
    p = Path(out)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SnakeshapeError(f"--out {p}: cannot create folder ({exc.strerror})") from None
    return p
