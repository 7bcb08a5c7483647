"""One self-contained HTML page per run (``report.html``) and per study (``index.html``).

The pages need no network: the style is inline, figures are relative links to files
next to the page (or embedded as base64 with ``embed=True``) and the video a
``<video src="run.mp4">`` when the run made one. Every link points at a file that
exists when the page is written.

The layout is in the Jinja2 templates ``run.html.j2`` and ``study.html.j2``
(:mod:`snakeshape.report.render`); the functions here prepare what they show as
plain text and numbers.
"""

from __future__ import annotations

import base64
import datetime as _dt
import enum
import json
import math
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from snakeshape.experiments.runner import RunResult
from snakeshape.experiments.scenario import Scenario, builtin_scenarios
from snakeshape.io import to_plain
from snakeshape.report.figures import METHOD_COLORS, METHOD_NAMES, event_markers
from snakeshape.report.render import render, write_text_atomic
from snakeshape.report.run_report import RUN_FIGURES, run_title
from snakeshape.results import EpisodeRecord, RunMetrics

__all__ = [
    "default_command",
    "scenario_toml",
    "wilson_interval",
    "write_run_page",
    "write_study_page",
    "write_text_atomic",
]

Row = tuple[str, ...]


class Link(NamedTuple):
    href: str
    text: str


class Figure(NamedTuple):
    """A figure on a page: ``src`` a file name beside the page or a ``data:`` URI."""

    id: str
    src: str
    alt: str
    caption: str
    lazy: bool
    links: tuple[Link, ...]


class Badge(NamedTuple):
    css: str  # "ok", "bad" or "err"
    text: str


class Video(NamedTuple):
    src: str
    poster: str  # "" for none


class Source(NamedTuple):
    name: str
    text: str


class FileItem(NamedTuple):
    name: str
    kib: str


class MethodRow(NamedTuple):
    """One method's line of the study's success table (numbers already formatted)."""

    name: str
    color: str
    trials: int
    crossed: int
    rate: str
    interval: str
    stuck_events: str
    recoveries: str
    extra: tuple[str, ...]


class Trial(NamedTuple):
    label: str
    href: str
    extra: tuple[Link, ...]


def _fmt(v: Any, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, enum.Enum):
        return str(v.value)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        s = f"{v:.{digits}g}" if abs(v) >= 1e4 or (v != 0 and abs(v) < 1e-3) else f"{v:.{digits}f}"
        return f"{s} {unit}".strip()
    return f"{v} {unit}".strip()


def _vector_links(out: Path, stem: str) -> tuple[Link, ...]:
    """Links to the SVG and PDF versions of figure ``stem`` that exist in ``out``."""
    return tuple(
        Link(f"{stem}.{f}", f.upper()) for f in ("svg", "pdf") if (out / f"{stem}.{f}").is_file()
    )


def _badge(m: RunMetrics) -> Badge:
    css = "ok" if m.success else ("err" if m.outcome.value == "error" else "bad")
    cause = f" ({m.failure_cause.value})" if m.failure_cause is not None else ""
    return Badge(css, m.outcome.value + cause)


def default_command(m: RunMetrics, out: Path) -> str:
    """The ``snakeshape run`` line that reproduces the run (best effort)."""
    name, _, seed = m.scenario.partition("@")
    parts = ["snakeshape", "run", name, "--out", str(out)]
    if seed or m.seed is not None:
        parts += ["--seed", seed or str(m.seed)]
    if m.method:
        parts += ["--method", m.method]
    return shlex.join(parts)


# ------------------------------------------------------------------ settings
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(round(v, 10)) if math.isfinite(v) else ("nan" if v != v else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return _toml_value(str(v))


def _toml_table(d: Mapping[str, Any], prefix: str, out: list[str], array: bool = False) -> None:
    scalars = {k: v for k, v in d.items() if not isinstance(v, Mapping) and v is not None}
    tables = {k: v for k, v in d.items() if isinstance(v, Mapping)}
    if prefix:
        out.append(f"\n[[{prefix}]]" if array else f"\n[{prefix}]")
    for k, v in scalars.items():
        out.append(f"{k} = {_toml_value(v)}")
    for k, v in tables.items():
        _toml_table(v, f"{prefix}.{k}" if prefix else k, out)


def scenario_toml(sc: Scenario) -> str:
    """The scenario as run (seed and method overrides applied), in the scenario file's
    TOML schema; a generated terrain is given by its generator's arguments."""
    out = [
        f"name = {_toml_value(sc.name)}",
        f"description = {_toml_value(' '.join(sc.description.split()))}",
        f"period = {_toml_value(float(sc.period))}",
    ]
    _toml_table(to_plain(sc.robot, json_floats=False), "robot", out)
    _toml_table(to_plain(sc.sim, json_floats=False), "sim", out)
    params = to_plain(sc.terrain_params, json_floats=False)
    terrain: dict[str, Any] = {"kind": sc.terrain.kind, **params}
    out.append("\n[terrain]")
    for k, v in terrain.items():
        out.append(f"{k} = {_toml_value(v)}")
    out.append(f"# {len(sc.terrain.boxes)} box(es)")
    for b in sc.terrain.boxes[:6]:
        out.append(
            f"#   {b.name or 'box'}: x = {b.x:.3f}, y = {b.y:.3f}, "
            f"{b.length:.3f} × {b.width:.3f} × {b.height:.3f} m"
        )
    if len(sc.terrain.boxes) > 6:
        out.append("#   …")
    start = {"head_position": list(sc.head_position), "head_yaw": sc.head_yaw, "settle": sc.settle}
    init = to_plain(sc.initial_joint_angles, json_floats=False)
    if isinstance(init, list) and any(abs(float(x)) > 0 for x in init):
        start["initial_joint_angles"] = init
    _toml_table(start, "start", out)
    for ph in sc.phases:
        _toml_table(to_plain(ph, json_floats=False), "phases", out, array=True)
    if sc.autonomy is None:
        _toml_table(to_plain(sc.success, json_floats=False), "success", out)
    else:
        _toml_table(to_plain(sc.autonomy, json_floats=False), "autonomy", out)
    return "\n".join(out) + "\n"


def _source_text(sc: Scenario, source: Path | None) -> tuple[str, str] | None:
    if source is None:
        source = builtin_scenarios().get(sc.name.split("@")[0])
    if source is None or not Path(source).is_file():
        return None
    try:
        return str(source), Path(source).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


# ------------------------------------------------------------------ run page
def _outcome_rows(m: RunMetrics) -> list[Row]:
    rows: list[Row] = [
        ("kind", m.kind),
        ("outcome", m.outcome.value),
        ("success (own criteria)", _fmt(m.success)),
    ]
    if m.failure_cause is not None:
        rows.append(("failure cause", m.failure_cause.value))
    if m.method:
        rows.append(("method", METHOD_NAMES.get(m.method, m.method)))
    rows.append(("seed", _fmt(m.seed)))
    rows.append(("loop time", _fmt(m.time_s, "s", 2)))
    sim, wall = _fmt(m.sim_seconds, "s", 1), _fmt(m.wall_seconds, "s", 1)
    rows.append(("simulated / wall time", f"{sim} / {wall} ({m.real_time_factor:.1f}× real time)"))
    return rows


def _travel_rows(m: RunMetrics) -> list[Row]:
    ratio = f" ({m.head_distance_m / m.commanded_m:.0%})" if m.commanded_m > 0 else ""
    travel = f"{_fmt(m.head_distance_m, 'm')} / {_fmt(m.commanded_m, 'm')}{ratio}"
    rows: list[Row] = [("head travel / commanded", travel)]
    if m.tail_x_final_m is not None:
        goal = f" (goal {_fmt(m.goal_x_m, 'm')})" if m.goal_x_m is not None else ""
        rows.append(("tail x at the end", _fmt(m.tail_x_final_m, "m") + goal))
    if m.tail_cleared_obstacle is not None:
        rows.append(("tail cleared the obstacle", _fmt(m.tail_cleared_obstacle)))
    if m.kind == "field" or m.stuck_events:
        rows.append(("stuck events / recoveries", f"{m.stuck_events} / {m.recoveries}"))
    if m.obstacle_force_before_N is not None:
        before = _fmt(m.obstacle_force_before_N, "N", 1)
        after = _fmt(m.obstacle_force_after_N, "N", 1)
        rows.append(("force on the obstacle before → after", f"{before} → {after}"))
    return rows


def _local_rows(m: RunMetrics) -> list[Row]:
    lm = m.local
    if lm is None:
        return []
    error = _fmt(lm.max_position_error_m * 1e3, "mm", 1)
    if lm.max_position_error_after_1s_m is not None:
        error += f"; after 1 s {_fmt(lm.max_position_error_after_1s_m * 1e3, 'mm', 1)}"
    return [
        ("max control-point position error", error),
        ("d_c first → last", f"{_fmt(lm.d_c_initial_m, 'm')} → {_fmt(lm.d_c_final_m, 'm')}"),
        ("V2 max", _fmt(lm.v2_max)),
    ]


def _limit_rows(m: RunMetrics) -> list[Row]:
    ratios = f"{m.max_joint_ratio:.2f}, {m.max_joint_ratio_measured:.2f}"
    rows: list[Row] = [("max |ψ| / limit (commanded, measured)", ratios)]
    if m.roll_max_deg is not None:
        rows.append(("max body roll", _fmt(m.roll_max_deg, "°", 1)))
    if m.rate_limited_periods:
        rows.append(("rate-limited periods", str(m.rate_limited_periods)))
    if m.extra.get("wheel_limited_periods"):
        rows.append(("wheel-limited periods", str(m.extra["wheel_limited_periods"])))
    if m.error:
        rows.append(("error", m.error))
    if m.video_error:
        rows.append(("video", f"not made: {m.video_error}"))
    return rows


def _key_metrics(m: RunMetrics) -> list[Row]:
    """(name, value) rows of the outcome and key metrics table."""
    return _outcome_rows(m) + _travel_rows(m) + _local_rows(m) + _limit_rows(m)


def _phase_rows(m: RunMetrics) -> list[Row]:
    return [
        (
            p.name,
            p.mode,
            f"{p.start_s:.2f}",
            f"{p.end_s:.2f}",
            f"{p.progress_m:.3f}",
            f"{p.commanded_m:.3f}",
            f"{p.progress_ratio:.0%}" if p.progress_ratio is not None else "–",
            "stuck" if p.stuck else "",
        )
        for p in m.phases
    ]


def _event_rows(m: RunMetrics) -> list[Row]:
    markers = event_markers((e.t, e.kind.value, e.detail) for e in m.events)
    return [(str(mk.number), f"{mk.t:.2f}", mk.text) for mk in markers]


def _episode_rows(m: RunMetrics) -> list[Row]:
    def points(e: EpisodeRecord) -> str:
        return (
            ", ".join(
                f"wheels {p.front_wheel}-{p.rear_wheel} ({p.force_N:.0f} N)" for p in e.points
            )
            or "location unknown"
        )

    return [
        (f"{e.t:.2f}", points(e), f"{e.progress_ratio:.0%}", e.plan or "no feasible plan")
        for e in m.episodes
    ]


def _video(m: RunMetrics, out: Path) -> Video | None:
    if not m.video or not (out / m.video).is_file():
        return None
    return Video(m.video, "snapshot.png" if (out / "snapshot.png").is_file() else "")


def _run_figures(out: Path, embed: bool) -> list[Figure]:
    """The run figures written in ``out``, in page order (PNG inlined with ``embed``)."""
    figs = []
    for stem, caption in RUN_FIGURES.items():
        png = out / f"{stem}.png"
        if not png.is_file():
            continue
        src = f"{stem}.png"
        if embed:
            src = "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")
        figs.append(Figure(stem, src, caption, caption, not embed, _vector_links(out, stem)))
    return figs


def _files(out: Path, m: RunMetrics) -> list[FileItem]:
    names = ["metrics.json", "log.csv", m.video or "run.mp4", "snapshot.png"]
    names += [f"{s}.{f}" for s in RUN_FIGURES for f in ("png", "svg", "pdf")]
    return [
        FileItem(n, f"{(out / n).stat().st_size / 1024:.0f}") for n in names if (out / n).is_file()
    ]


def _command_line(m: RunMetrics, out: Path, command: str | Sequence[str] | None) -> str:
    if command is None:
        return default_command(m, out)
    if isinstance(command, str):
        return command
    return shlex.join(list(command))


def run_page_context(
    m: RunMetrics, scenario: Scenario, out: Path, command: str, embed: bool, source: Path | None
) -> dict[str, Any]:
    """What ``run.html.j2`` shows for the run with metrics ``m`` written in ``out``."""
    src = _source_text(scenario, source)
    return {
        "title": run_title(m),
        "badge": _badge(m),
        "description": " ".join(scenario.description.split()),
        "command": command,
        "stamp": _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "python": sys.version.split()[0],
        "metrics": _key_metrics(m),
        "phases": _phase_rows(m),
        "events": _event_rows(m),
        "episodes": _episode_rows(m),
        "video": _video(m, out),
        "figures": _run_figures(out, embed),
        "settings": scenario_toml(scenario),
        "source": Source(Path(src[0]).name, src[1]) if src is not None else None,
        "files": _files(out, m),
    }


def write_run_page(
    result: RunResult,
    scenario: Scenario,
    out: Path,
    command: str | Sequence[str] | None = None,
    *,
    embed: bool = False,
    source: Path | None = None,
) -> Path:
    """Write ``out/report.html`` for a finished run and return its path.

    ``command``: the command line that made the run (a string or argv; default: the
    ``snakeshape run`` line rebuilt from the metrics). Figures are the
    :data:`~snakeshape.report.run_report.RUN_FIGURES` that exist in ``out``; with
    ``embed`` they are inlined as base64 so the page travels alone. ``source``: the
    scenario file (default: the built-in one of that name).
    """
    out = Path(out)
    m = result.metrics
    context = run_page_context(m, scenario, out, _command_line(m, out, command), embed, source)
    path = out / "report.html"
    write_text_atomic(path, render("run.html.j2", **context))
    return path


# ------------------------------------------------------------------ study page
def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (95 % by default)."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def _trial_links(trials_dir: Path, page_dir: Path) -> list[Trial]:
    """Each trial file under ``trials_dir``: its label, a link to its data and to the
    page and progress figure beside a ``metrics.json``."""
    if not trials_dir.is_dir():
        return []
    out = []
    for p in sorted(trials_dir.rglob("*.json")):
        extra = []
        for sib in ("report.html", "progress.png"):
            q = p.parent / sib
            if q.is_file() and p.name == "metrics.json":
                extra.append(Link(_rel(q, page_dir), q.name))
        out.append(Trial(str(p.relative_to(trials_dir)), _rel(p, page_dir), tuple(extra)))
    return out


def _rel(p: Path, base: Path) -> str:
    return Path(os.path.relpath(p.resolve(), base.resolve())).as_posix()


def _num(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _e_json(v: Any) -> str:
    s = json.dumps(to_plain(v, json_floats=False), default=str)
    return s if len(s) <= 300 else s[:297] + "…"


_FACTS = ("trials", "first_seed", "methods", "workers")
_KNOWN = {"trials", "crossed", "success_rate", "ci95", "stuck_events", "recoveries", "failures"}


def _facts(summary: Mapping[str, Any]) -> list[Row]:
    def show(v: Any) -> str:
        return ", ".join(map(str, v)) if isinstance(v, list) else _num(v)

    return [(k, show(summary[k])) for k in _FACTS if k in summary]


def _extra_keys(per: Mapping[str, Any]) -> list[str]:
    """Per-method scalar values the success table shows besides the known ones."""
    return sorted(
        {
            k
            for r in per.values()
            for k, v in r.items()
            if k not in _KNOWN and not isinstance(v, dict | list)
        }
    )


def _method_row(mth: str, r: Mapping[str, Any], extra_keys: Sequence[str]) -> MethodRow:
    n = int(r.get("trials", 0) or 0)
    k = int(r.get("crossed", 0) or 0)
    rate = r.get("success_rate", k / n if n else float("nan"))
    ci = r.get("ci95")
    lo, hi = (float(ci[0]), float(ci[1])) if ci and len(ci) == 2 else wilson_interval(k, n)
    return MethodRow(
        name=METHOD_NAMES.get(mth, mth),
        color=METHOD_COLORS.get(mth, "#999"),
        trials=n,
        crossed=k,
        rate=f"{float(rate):.0%}",
        interval=f"{lo:.0%} – {hi:.0%}",
        stuck_events=_num(r.get("stuck_events", "–")),
        recoveries=_num(r.get("recoveries", "–")),
        extra=tuple(_num(r.get(x, "–")) for x in extra_keys),
    )


def _failure_rows(per: Mapping[str, Any], causes: Sequence[str]) -> list[Row]:
    return [
        (METHOD_NAMES.get(mth, mth), *(str((r.get("failures") or {}).get(c, 0)) for c in causes))
        for mth, r in per.items()
    ]


def _study_figures(out: Path, figures: Sequence[str] | None) -> list[Figure]:
    figs = list(figures) if figures is not None else sorted(p.name for p in out.glob("*.png"))
    return [
        Figure("", f, Path(f).stem, f, False, _vector_links(out, Path(f).stem))
        for f in figs
        if (out / f).is_file()
    ]


def study_page_context(
    summary: Mapping[str, Any],
    out: Path,
    trials_dir: Path | None,
    figures: Sequence[str] | None,
    command: str | None,
) -> dict[str, Any]:
    """What ``study.html.j2`` shows for a study's ``summary`` written in ``out``."""
    per: Mapping[str, Any] = summary.get("per_method", {}) or {}
    extra = _extra_keys(per)
    causes = sorted({str(c) for r in per.values() for c in (r.get("failures") or {})})
    shown = ("per_method", "scenario", *_FACTS)
    return {
        "title": f"Study: {summary.get('scenario', 'study')}",
        "command": command or "",
        "facts": _facts(summary),
        "extra_keys": extra,
        "methods": [_method_row(mth, r, extra) for mth, r in per.items()],
        "interval_given": any("ci95" in r for r in per.values()),
        "causes": causes,
        "failures": _failure_rows(per, causes),
        "figures": _study_figures(out, figures),
        "other": [(k, _e_json(v)) for k, v in summary.items() if k not in shown],
        "summary_json": (out / "summary.json").is_file(),
        "trials": _trial_links(Path(trials_dir), out) if trials_dir is not None else None,
    }


def write_study_page(
    summary: Mapping[str, Any],
    out: Path,
    trials_dir: Path | None = None,
    *,
    figures: Sequence[str] | None = None,
    command: str | None = None,
    name: str = "index.html",
) -> Path:
    """Write the study page ``out/index.html`` from a study's ``summary`` and return it.

    Per method: trials, crossed with a 95 % interval (``per_method[m]["ci95"]`` when
    given, else Wilson's), stuck events, recoveries, failures by cause; the study
    figures found in ``out`` (``figures``: their file names; default every PNG there);
    links to each trial's JSON under ``trials_dir`` (and to its page when it has one).
    Unknown keys are shown, not refused.
    """
    out = Path(out)
    context = study_page_context(summary, out, trials_dir, figures, command)
    path = out / name
    write_text_atomic(path, render("study.html.j2", **context))
    return path
