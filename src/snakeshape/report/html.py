"""One self-contained HTML page per run (``report.html``) and per study (``index.html``).

The pages need no network: the style is inline, figures are relative links to files
next to the page (or embedded as base64 with ``embed=True``) and the video a
``<video src="run.mp4">`` when the run made one. Every link points at a file that
exists when the page is written.
"""

from __future__ import annotations

import base64
import contextlib
import datetime as _dt
import enum
import html
import math
import os
import shlex
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.runner import RunResult
from snakeshape.experiments.scenario import Scenario, builtin_scenarios
from snakeshape.io import to_plain
from snakeshape.report.figures import METHOD_COLORS, METHOD_NAMES, event_markers
from snakeshape.report.run_report import RUN_FIGURES, run_title
from snakeshape.results import RunMetrics

CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
main{max-width:1100px;margin:0 auto;padding:1.2em 1.5em 3em}
h1{font-size:1.6em;margin:.2em 0}h2{font-size:1.2em;margin:1.6em 0 .5em;border-bottom:1px solid
#ddd;padding-bottom:.2em}
code,pre{font:12.5px/1.4 ui-monospace,"DejaVu Sans Mono",Menlo,monospace}
pre{background:#f0f0f0;padding:.7em 1em;overflow-x:auto;border-radius:4px}
table{border-collapse:collapse;margin:.4em 0}th,td{padding:.25em .7em;border-bottom:1px solid
#e3e3e3;text-align:left;vertical-align:top}th{background:#f0f0f0;font-weight:600}
td.num{text-align:right;font-variant-numeric:tabular-nums}
.badge{display:inline-block;padding:.15em .7em;border-radius:1em;color:#fff;font-weight:600}
.ok{background:#1a7f37}.bad{background:#c62828}.err{background:#6a1b9a}
.desc{color:#555;max-width:60em}figure{margin:1em 0}figure img{max-width:100%;
border:1px solid #ddd;background:#fff}figcaption{color:#555;font-size:.92em}
video{max-width:100%;border:1px solid #ddd}.grid{display:grid;grid-template-columns:
repeat(auto-fit,minmax(16em,1fr));gap:.2em 2em}.swatch{display:inline-block;width:.9em;
height:.9em;border-radius:2px;margin-right:.4em;vertical-align:-.1em}
.muted{color:#777}
"""


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and :func:`os.replace`."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise SnakeshapeError(f"{path}: cannot write ({exc.strerror or exc})") from None


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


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


def _table(rows: Iterable[Sequence[Any]], head: Sequence[str] | None = None) -> str:
    out = ["<table>"]
    if head:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>")
    for r in rows:
        cells = []
        for c in r:
            num = isinstance(c, int | float) and not isinstance(c, bool)
            txt = _fmt(c) if not isinstance(c, str) else c
            cells.append(f'<td class="num">{_e(txt)}</td>' if num else f"<td>{_e(txt)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _page(title: str, body: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
        f"{body}\n</main>\n</body>\n</html>\n"
    )


def _img(out: Path, name: str, alt: str, embed: bool) -> str:
    p = out / name
    if embed:
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        return f'<img src="data:image/png;base64,{data}" alt="{_e(alt)}">'
    return f'<img src="{_e(name)}" alt="{_e(alt)}" loading="lazy">'


def _badge(m: RunMetrics) -> str:
    cls = "ok" if m.success else ("err" if m.outcome.value == "error" else "bad")
    cause = f" ({m.failure_cause.value})" if m.failure_cause is not None else ""
    return f'<span class="badge {cls}">{_e(m.outcome.value)}{_e(cause)}</span>'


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
def _key_metrics(m: RunMetrics) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = [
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
    ratio = f" ({m.head_distance_m / m.commanded_m:.0%})" if m.commanded_m > 0 else ""
    travel = f"{_fmt(m.head_distance_m, 'm')} / {_fmt(m.commanded_m, 'm')}{ratio}"
    rows.append(("head travel / commanded", travel))
    if m.tail_x_final_m is not None:
        goal = f" (goal {_fmt(m.goal_x_m, 'm')})" if m.goal_x_m is not None else ""
        rows.append(("tail x at the end", _fmt(m.tail_x_final_m, "m") + goal))
    if m.tail_cleared_obstacle is not None:
        rows.append(("tail cleared the obstacle", _fmt(m.tail_cleared_obstacle)))
    if m.kind == "field" or m.stuck_events:
        rows.append(("stuck events / recoveries", f"{m.stuck_events} / {m.recoveries}"))
    if m.obstacle_force_before_N is not None:
        rows.append(
            (
                "force on the obstacle before → after",
                f"{_fmt(m.obstacle_force_before_N, 'N', 1)} → "
                f"{_fmt(m.obstacle_force_after_N, 'N', 1)}",
            )
        )
    if m.local is not None:
        lm = m.local
        rows.append(
            (
                "max control-point position error",
                f"{_fmt(lm.max_position_error_m * 1e3, 'mm', 1)}"
                + (
                    f"; after 1 s {_fmt(lm.max_position_error_after_1s_m * 1e3, 'mm', 1)}"
                    if lm.max_position_error_after_1s_m is not None
                    else ""
                ),
            )
        )
        rows.append(
            ("d_c first → last", f"{_fmt(lm.d_c_initial_m, 'm')} → {_fmt(lm.d_c_final_m, 'm')}")
        )
        rows.append(("V2 max", _fmt(lm.v2_max)))
    rows.append(
        (
            "max |ψ| / limit (commanded, measured)",
            f"{m.max_joint_ratio:.2f}, {m.max_joint_ratio_measured:.2f}",
        )
    )
    if m.roll_max_deg is not None:
        rows.append(("max body roll", _fmt(m.roll_max_deg, "°", 1)))
    if m.rate_limited_periods:
        rows.append(("rate-limited periods", str(m.rate_limited_periods)))
    if m.error:
        rows.append(("error", m.error))
    if m.video_error:
        rows.append(("video", f"not made: {m.video_error}"))
    return rows


def _events_html(m: RunMetrics) -> str:
    if not m.events:
        return '<p class="muted">No events.</p>'
    markers = event_markers((e.t, e.kind.value, e.detail) for e in m.events)
    rows = [(str(mk.number), f"{mk.t:.2f}", mk.text) for mk in markers]
    html_ = _table(rows, ("#", "t [s]", "what (numbers as in the figures)"))
    if m.episodes:
        ep = [
            (
                f"{e.t:.2f}",
                ", ".join(
                    f"wheels {p.front_wheel}-{p.rear_wheel} ({p.force_N:.0f} N)" for p in e.points
                )
                or "location unknown",
                f"{e.progress_ratio:.0%}",
                e.plan or "no feasible plan",
            )
            for e in m.episodes
        ]
        html_ += "\n<h3>Stuck episodes</h3>\n" + _table(
            ep, ("t [s]", "stuck points (contact force)", "progress in the window", "plan executed")
        )
    return html_


def _files_html(out: Path, names: Iterable[str]) -> str:
    items = []
    for n in names:
        p = out / n
        if p.is_file():
            size = f'<span class="muted">({p.stat().st_size / 1024:.0f} KiB)</span>'
            items.append(f'<li><a href="{_e(n)}">{_e(n)}</a> {size}</li>')
    return "<ul>" + "".join(items) + "</ul>" if items else ""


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
    if command is None:
        cmd = default_command(m, out)
    elif isinstance(command, str):
        cmd = command
    else:
        cmd = shlex.join(list(command))
    title = run_title(m)
    b: list[str] = [f"<h1>{_e(title)} {_badge(m)}</h1>"]
    if scenario.description:
        b.append(f'<p class="desc">{_e(" ".join(scenario.description.split()))}</p>')
    b.append(f"<pre><code>{_e(cmd)}</code></pre>")
    stamp = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    b.append(
        f'<p class="muted">Written {_e(stamp)} by snakeshape (Python {sys.version.split()[0]}).</p>'
    )
    b.append("<h2>Outcome and key metrics</h2>")
    b.append(_table(_key_metrics(m)))
    if m.phases:
        b.append("<h2>Phases</h2>")
        rows = [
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
        b.append(
            _table(
                rows,
                (
                    "phase",
                    "mode",
                    "from [s]",
                    "to [s]",
                    "progress [m]",
                    "commanded [m]",
                    "ratio",
                    "",
                ),
            )
        )
        b.append(
            '<p class="muted">Progress: the head\'s travel along the path it actually '
            "drove; times from the start of the loop (settling excluded).</p>"
        )
    b.append("<h2>Events</h2>")
    b.append(_events_html(m))
    video = out / m.video if m.video else None
    if video is not None and video.is_file():
        b.append("<h2>Video</h2>")
        poster = ' poster="snapshot.png"' if (out / "snapshot.png").is_file() else ""
        b.append(f'<video src="{_e(m.video)}" controls preload="metadata"{poster}></video>')
    b.append("<h2>Figures</h2>")
    shown = 0
    for stem, caption in RUN_FIGURES.items():
        if not (out / f"{stem}.png").is_file():
            continue
        shown += 1
        alts = [f for f in ("svg", "pdf") if (out / f"{stem}.{f}").is_file()]
        links = " ".join(f'<a href="{stem}.{f}">{f.upper()}</a>' for f in alts)
        b.append(
            f'<figure id="{_e(stem)}">{_img(out, stem + ".png", caption, embed)}'
            f"<figcaption>{_e(caption)} {links}</figcaption></figure>"
        )
    if not shown:
        b.append('<p class="muted">No figures were written.</p>')
    b.append("<h2>Settings</h2>")
    b.append('<p class="muted">The scenario as run (seed and method applied):</p>')
    b.append(f"<pre><code>{_e(scenario_toml(scenario))}</code></pre>")
    src = _source_text(scenario, source)
    if src is not None:
        b.append(
            f"<details><summary>Scenario file <code>{_e(Path(src[0]).name)}</code>"
            f"</summary><pre><code>{_e(src[1])}</code></pre></details>"
        )
    b.append("<h2>Files</h2>")
    names = ["metrics.json", "log.csv", m.video or "run.mp4", "snapshot.png"]
    names += [f"{s}.{f}" for s in RUN_FIGURES for f in ("png", "svg", "pdf")]
    b.append(_files_html(out, names))
    path = out / "report.html"
    write_text_atomic(path, _page(title, "\n".join(b)))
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


def _trial_links(trials_dir: Path, page_dir: Path) -> list[tuple[str, str, list[str]]]:
    """(label, href to its data, extra hrefs) for each trial file under ``trials_dir``."""
    if not trials_dir.is_dir():
        return []
    out = []
    for p in sorted(trials_dir.rglob("*.json")):
        href = _rel(p, page_dir)
        extra = []
        for sib in ("report.html", "progress.png"):
            q = p.parent / sib
            if q.is_file() and p.name == "metrics.json":
                extra.append(_rel(q, page_dir))
        label = str(p.relative_to(trials_dir))
        out.append((label, href, extra))
    return out


def _rel(p: Path, base: Path) -> str:
    return Path(os.path.relpath(p.resolve(), base.resolve())).as_posix()


def _num(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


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
    per: Mapping[str, Any] = summary.get("per_method", {}) or {}
    scen = summary.get("scenario", "study")
    title = f"Study: {scen}"
    b = [f"<h1>{_e(title)}</h1>"]
    facts = [
        (k, _num(summary[k]))
        for k in ("trials", "first_seed", "methods", "workers")
        if k in summary
    ]
    if command:
        b.append(f"<pre><code>{_e(command)}</code></pre>")
    if facts:
        b.append(
            _table(
                [
                    (k, v if not isinstance(summary[k], list) else ", ".join(map(str, summary[k])))
                    for k, v in facts
                ]
            )
        )
    b.append("<h2>Success by method</h2>")
    causes = sorted({str(c) for r in per.values() for c in (r.get("failures") or {})})
    head = ["method", "trials", "crossed", "rate", "95 % interval", "stuck events", "recoveries"]
    known = {"trials", "crossed", "success_rate", "ci95", "stuck_events", "recoveries", "failures"}
    extra_keys = sorted(
        {
            k
            for r in per.values()
            for k, v in r.items()
            if k not in known and not isinstance(v, dict | list)
        }
    )
    head += extra_keys
    rows_html = ["<table>", "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr>"]
    for mth, r in per.items():
        n = int(r.get("trials", 0) or 0)
        k = int(r.get("crossed", 0) or 0)
        rate = r.get("success_rate", k / n if n else float("nan"))
        ci = r.get("ci95")
        lo, hi = (float(ci[0]), float(ci[1])) if ci and len(ci) == 2 else wilson_interval(k, n)
        sw = METHOD_COLORS.get(mth, "#999")
        cells = [
            f'<td><span class="swatch" style="background:{_e(sw)}"></span>'
            f"{_e(METHOD_NAMES.get(mth, mth))}</td>",
            f'<td class="num">{n}</td>',
            f'<td class="num">{k}</td>',
            f'<td class="num">{float(rate):.0%}</td>',
            f'<td class="num">{lo:.0%} – {hi:.0%}</td>',
            f'<td class="num">{_e(_num(r.get("stuck_events", "–")))}</td>',
            f'<td class="num">{_e(_num(r.get("recoveries", "–")))}</td>',
        ]
        cells += [f'<td class="num">{_e(_num(r.get(x, "–")))}</td>' for x in extra_keys]
        rows_html.append("<tr>" + "".join(cells) + "</tr>")
    rows_html.append("</table>")
    b.append("\n".join(rows_html))
    b.append(
        '<p class="muted">Interval: 95 % '
        + (
            "as given by the study"
            if any("ci95" in r for r in per.values())
            else "Wilson score interval of crossed/trials"
        )
        + ".</p>"
    )
    b.append("<h2>Failures by cause</h2>")
    if causes:
        frows = [
            [METHOD_NAMES.get(mth, mth)]
            + [str((r.get("failures") or {}).get(c, 0)) for c in causes]
            for mth, r in per.items()
        ]
        b.append(_table(frows, ["method", *causes]))
    else:
        b.append('<p class="muted">No failures.</p>')
    figs = list(figures) if figures is not None else sorted(p.name for p in out.glob("*.png"))
    figs = [f for f in figs if (out / f).is_file()]
    if figs:
        b.append("<h2>Figures</h2>")
        for f in figs:
            stem = Path(f).stem
            alts = [x for x in ("svg", "pdf") if (out / f"{stem}.{x}").is_file()]
            links = " ".join(f'<a href="{_e(stem)}.{x}">{x.upper()}</a>' for x in alts)
            b.append(
                f'<figure><img src="{_e(f)}" alt="{_e(stem)}">'
                f"<figcaption>{_e(f)} {links}</figcaption></figure>"
            )
    shown_keys = ("per_method", "scenario", "trials", "first_seed", "methods", "workers")
    rest = {k: v for k, v in summary.items() if k not in shown_keys}
    if rest:
        b.append("<h2>Other summary values</h2>")
        b.append(_table([(k, _e_json(v)) for k, v in rest.items()]))
    if (out / "summary.json").is_file():
        b.append('<p><a href="summary.json">summary.json</a></p>')
    if trials_dir is not None:
        trials = _trial_links(Path(trials_dir), out)
        b.append(f"<h2>Trials ({len(trials)})</h2>")
        if trials:
            items = []
            for label, href, extra in trials:
                more = " ".join(f'<a href="{_e(x)}">{_e(Path(x).name)}</a>' for x in extra)
                items.append(f'<li><a href="{_e(href)}">{_e(label)}</a> {more}</li>')
            b.append('<ul class="grid">' + "".join(items) + "</ul>")
        else:
            b.append('<p class="muted">No trial files found.</p>')
    path = out / name
    write_text_atomic(path, _page(title, "\n".join(b)))
    return path


def _e_json(v: Any) -> str:
    import json

    s = json.dumps(to_plain(v, json_floats=False), default=str)
    return s if len(s) <= 300 else s[:297] + "…"
