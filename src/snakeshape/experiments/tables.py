"""Tables of studies and sweeps: one tidy row per trial (CSV, Parquet) and summary.md."""

from __future__ import annotations

import contextlib
import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from snakeshape.errors import SnakeshapeError

#: Display names of the methods (as in the run reports).
METHOD_NAMES = {"shape-shift": "(a) shape shift only", "paper": "(b) paper's fixed setting",
                "auto": "(c) automatic planning",
                "auto-single": "(d) automatic, one part only"}  # fmt: skip
#: Columns of the tidy trial table, in order.
TRIAL_COLUMNS = ("stage", "variant", "overrides", "method", "seed", "outcome", "cause",
                 "crossed", "time_s", "sim_seconds", "wall_seconds", "stuck_events",
                 "recoveries", "error")  # fmt: skip


def trial_row(r: Mapping[str, Any], stage: str = "", variant: str = "", overrides: str = ""):
    """The tidy row of one trial's JSON."""
    return {"stage": stage, "variant": variant, "overrides": overrides,
            "method": r.get("method"), "seed": r.get("seed"), "outcome": r.get("outcome"),
            "cause": r.get("failure_cause") or "", "crossed": bool(r.get("crossed")),
            "time_s": r.get("time_s"), "sim_seconds": r.get("sim_seconds"),
            "wall_seconds": r.get("wall_seconds"), "stuck_events": r.get("stuck_events", 0),
            "recoveries": r.get("recoveries", 0), "error": r.get("error") or ""}  # fmt: skip


def study_rows(results: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    return [trial_row(r, "study") for r in results.values()]


def write_table(stem: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Write ``stem.csv`` and, when pandas and pyarrow import, ``stem.parquet``."""
    paths = [stem.with_suffix(".csv")]
    tmp = stem.with_name(f".{stem.name}.{os.getpid()}.csv")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=TRIAL_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, paths[0])
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise SnakeshapeError(f"{paths[0]}: cannot write ({exc.strerror})") from None
    try:
        import pandas as pd
        import pyarrow  # noqa: F401
    except ImportError:
        return paths
    df = pd.DataFrame(list(rows), columns=list(TRIAL_COLUMNS))
    df.to_parquet(stem.with_suffix(".parquet"), index=False)
    paths.append(stem.with_suffix(".parquet"))
    return paths


def rate_cell(k: int, n: int, ci: Sequence[float]) -> str:
    """``k/n (p %, 95 % CI lo–hi %)``."""
    if n == 0:
        return "0/0"
    return f"{k}/{n} ({k / n:.0%}; {ci[0]:.0%}–{ci[1]:.0%})"


def summary_table(summary: Mapping[str, Any]) -> str:
    """The study's summary.md: per method, crossings with 95 % Wilson intervals."""
    first = summary["first_seed"]
    lines = [
        f"Study: {summary['scenario']}, {summary['trials']} fields, seeds "
        f"{first}..{first + summary['trials'] - 1}",
        "",
        "| method | crossed (rate; 95 % CI) | tipped over / righted / ended tipped "
        "| stuck events | recoveries | recovered → crossed | failures by cause |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m, r in summary["per_method"].items():
        f = ", ".join(f"{k}: {v}" for k, v in r["failures"].items()) or "–"
        rate = rate_cell(r["crossed"], r["trials"], r["success_rate_ci95"])
        tips = f"{r.get('tipped', 0)} / {r.get('righted', 0)} / {r.get('ended_tipped', 0)}"
        lines.append(
            f"| {METHOD_NAMES.get(m, m)} | {rate} | {tips} | {r['stuck_events']} | "
            f"{r['recoveries']} | {r['recovered_then_crossed']} | {f} |"
        )
    comps = summary.get("comparisons") or {}
    if comps:
        lines += ["", "| comparison (same seeds) | difference (95 % CI) | only first / only second "
                  "| McNemar p |", "| --- | --- | --- | --- |"]  # fmt: skip
        for name, c in comps.items():
            lines.append(f"| {name} | {difference_cell(c)} | {c['only_first']} / "
                         f"{c['only_second']} | {c['p_value']:.3g} |")  # fmt: skip
    lines += error_lines(summary.get("lost") or {}, summary.get("missing") or [])
    return "\n".join(lines) + "\n"


def difference_cell(c: Mapping[str, Any]) -> str:
    if not c["seeds"]:
        return "–"
    return (f"{c['difference'] * 100:+.0f} pts ({c['difference_low'] * 100:+.0f} to "
            f"{c['difference_high'] * 100:+.0f})")  # fmt: skip


def error_lines(lost: Mapping[str, Mapping[str, Any]], missing: Sequence[str] = ()) -> list[str]:
    """Per-trial errors, grouped by reason (lost trials rerun on the next run)."""
    if not lost and not missing:
        return []
    out = ["", f"Lost trials: {len(lost)} (not counted above; the same command runs them again)"]
    by: dict[str, list[str]] = {}
    for k, r in lost.items():
        by.setdefault(str(r.get("error")), []).append(k)
    for why, keys in sorted(by.items(), key=lambda kv: -len(kv[1])):
        shown = ", ".join(sorted(keys)[:8]) + (" …" if len(keys) > 8 else "")
        out.append(f"- {len(keys)} × {why}: {shown}")
    if missing:
        out.append(f"- {len(missing)} not run (interrupted)")
    return out
