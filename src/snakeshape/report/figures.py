"""Figures for reports, drawn on matplotlib's object-oriented API.

Nothing here selects a backend or changes ``matplotlib.rcParams``: each figure is a
:class:`matplotlib.figure.Figure` on its own :class:`FigureCanvasAgg`, drawn inside
:func:`matplotlib.rc_context` with :data:`STYLE`, so importing the package leaves a
notebook's settings alone. Every figure function writes ``path`` in each of
``formats`` (``png``, ``svg``, ``pdf``: the suffix of ``path`` is replaced) and returns
the files written.

Run figures share one time axis (time since the loop started, settling excluded),
shade the phases (:data:`PHASE_COLORS`), mark each switch to local body shape control
and number the events (:func:`event_markers`), with a table of the numbers beside the
axes. :data:`METHOD_COLORS` and :data:`METHOD_NAMES` are the colours and names of the
recovery methods in every run and study figure.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, ParamSpec, TypeVar

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.ticker import MaxNLocator

from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.robot import RobotParams
from snakeshape.sim.terrain import Box, Terrain

#: One colour per recovery method, shared by every run and study figure (Okabe-Ito palette).
METHOD_COLORS: dict[str, str] = {"shape-shift": "#7f7f7f", "paper": "#0072B2", "auto": "#D55E00",
                                  "auto-single": "#009E73"}  # fmt: skip
#: Display names of the methods (legends, tables).
METHOD_NAMES: dict[str, str] = {
    "shape-shift": "(a) shape shift only",
    "paper": "(b) paper's fixed setting",
    "auto": "(c) automatic planning",
    "auto-single": "(d) automatic, one part only",
}
#: Short names for crowded axes (tick labels).
METHOD_SHORT: dict[str, str] = {"shape-shift": "shape shift", "paper": "paper", "auto": "auto",
                                 "auto-single": "auto, 1 part"}  # fmt: skip

#: Background of each control mode on time axes.
PHASE_COLORS: dict[str, str] = {"shape_shift": "#f0f0f0", "local": "#d8ecff"}
SWITCH_COLOR = "#0072B2"
EVENT_COLOR = "#6a3d9a"
#: Colours of the body shapes (before, at the highest arch, after).
SHAPE_COLORS = ("#7f7f7f", "#D55E00", "#0072B2")
FORMATS = ("png", "svg", "pdf")
TIME_LABEL = "time since start [s] (settling excluded)"

#: Applied with ``rc_context`` while a figure is drawn and saved (never globally).
STYLE: dict[str, Any] = {
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "figure.dpi": 100,
    "savefig.dpi": 150,
    "svg.fonttype": "path",
}

P = ParamSpec("P")
R = TypeVar("R")


def styled(fn: Callable[P, R]) -> Callable[P, R]:
    """Run ``fn`` inside ``rc_context(STYLE)`` (the global rcParams are restored after)."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with matplotlib.rc_context(STYLE):  # type: ignore[arg-type]
            return fn(*args, **kwargs)

    return wrapper


def check_formats(formats: Iterable[str]) -> tuple[str, ...]:
    """The figure formats, validated (``png``, ``svg``, ``pdf``); a string is split at commas."""
    if isinstance(formats, str):
        formats = formats.split(",")
    out = tuple(dict.fromkeys(f.strip().lower().lstrip(".") for f in formats if f.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise SnakeshapeError(
            f"figure format {', '.join(bad) or '(none)'} not supported; allowed: "
            f"{', '.join(FORMATS)} (comma-separated, e.g. png,svg)"
        )
    return out


def new_figure(width: float, height: float, constrained: bool = True) -> Figure:
    """A figure on its own Agg canvas (no pyplot, no global state)."""
    fig = Figure(figsize=(width, height), layout="constrained" if constrained else None)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path, formats: Iterable[str] = ("png",)) -> list[Path]:
    """Write ``fig`` as ``path`` with each format's suffix; returns the files written."""
    files = []
    for fmt in check_formats(formats):
        p = Path(path).with_suffix("." + fmt)
        meta: dict[str, Any] = {"png": {"Software": None}, "svg": {"Date": None},
                                "pdf": {"CreationDate": None}}[fmt]  # fmt: skip
        fig.savefig(p, format=fmt, metadata=meta)
        files.append(p)
    return files


# ------------------------------------------------------------------ time axes
@dataclass(frozen=True)
class Marker:
    """A numbered event marker: number, time [s] and the text of its table row."""

    number: int
    t: float
    text: str


@dataclass(frozen=True)
class Timeline:
    """What every time axis of a run shows: phase spans and numbered event markers.

    ``spans`` are ``(name, mode, t0, t1)`` with mode ``shape_shift`` or ``local``.
    """

    spans: tuple[tuple[str, str, float, float], ...] = ()
    markers: tuple[Marker, ...] = ()

    @property
    def switches(self) -> list[float]:
        """Times of each switch from shape shift to local control."""
        out, prev = [], "shape_shift"
        for _, mode, t0, _ in self.spans:
            if mode == "local" and prev != "local":
                out.append(t0)
            prev = mode
        return out

    @property
    def local_range(self) -> tuple[float, float] | None:
        """From the first switch to local control to the end of the last local phase."""
        loc = [(t0, t1) for _, m, t0, t1 in self.spans if m == "local"]
        return (loc[0][0], loc[-1][1]) if loc else None

    def within(self, lo: float, hi: float) -> Timeline:
        """The same spans, only the markers inside ``[lo, hi]`` (their numbers kept)."""
        return Timeline(self.spans, tuple(m for m in self.markers if lo <= m.t <= hi))


def describe_event(kind: str, detail: str, recovery: int | None) -> str:
    """One event in words; recoveries carry their consecutive number."""
    if kind == "stuck":
        if not detail:
            return "stuck"
        # "4-5, 7-8"; or a robot without belly sensors: "location unknown"
        return f"stuck at wheels {detail}" if detail[0].isdigit() else f"stuck ({detail})"
    if kind == "recover":
        part = f": wheels {detail}" if detail else ""
        return f"recovery {recovery}{part}"
    return f"{kind} {detail}".strip()


def event_markers(events: Iterable[tuple[float, str, str]]) -> tuple[Marker, ...]:
    """Number ``(t, kind, detail)`` events: one marker per instant, recoveries counted
    1, 2, 3, … over the recoveries actually executed (a stuck event without a plan
    does not use up a number)."""
    grouped: dict[int, list[str]] = {}
    times: dict[int, float] = {}
    n_rec = 0
    for t, kind, detail in sorted(events, key=lambda e: e[0]):
        rec = None
        if kind == "recover":
            n_rec += 1
            rec = n_rec
        key = round(t * 1e6)
        times.setdefault(key, t)
        grouped.setdefault(key, []).append(describe_event(kind, detail, rec))
    return tuple(
        Marker(i + 1, times[k], "; ".join(grouped[k])) for i, k in enumerate(sorted(grouped))
    )


def shade_time_axes(axes: Sequence[Axes], tl: Timeline, names: bool = True) -> None:
    """Phases shaded, the switches to local control as solid lines, events dotted, and
    (on the first axes) phase names inside and event numbers above the frame."""
    if not axes:
        return
    total = max((s[3] for s in tl.spans), default=1.0) - min((s[2] for s in tl.spans), default=0.0)
    for _, mode, t0, t1 in tl.spans:
        for a in axes:
            a.axvspan(t0, t1, color=PHASE_COLORS.get(mode, "#f7f7f7"), lw=0, zorder=0)
    for ts in tl.switches:
        for a in axes:
            a.axvline(ts, color=SWITCH_COLOR, lw=1.2, zorder=1)
    for m in tl.markers:
        for a in axes:
            a.axvline(m.t, color=EVENT_COLOR, lw=0.8, ls=":", zorder=1)
    top = axes[0]
    if names:
        for name, _, t0, t1 in tl.spans:
            if (t1 - t0) < 0.08 * max(total, 1e-9):  # too narrow to name
                continue
            top.text(0.5 * (t0 + t1), 0.97, name, transform=top.get_xaxis_transform(),
                     ha="center", va="top", fontsize=6.5, color="0.25", clip_on=True)  # fmt: skip
    for m in tl.markers:
        top.annotate(
            str(m.number), xy=(m.t, 1.0), xycoords=("data", "axes fraction"),
            xytext=(0, 2), textcoords="offset points", ha="center", va="bottom", fontsize=6.5,
            color="white", fontweight="bold", annotation_clip=False,
            bbox={"boxstyle": "circle,pad=0.2", "fc": EVENT_COLOR, "ec": "none"},
        )  # fmt: skip


def time_legend_handles(tl: Timeline) -> list[Any]:
    """Legend entries of the shading and the switch line."""
    h: list[Any] = []
    modes = {m for _, m, _, _ in tl.spans}
    if "shape_shift" in modes:
        h.append(Patch(color=PHASE_COLORS["shape_shift"], label="shape shift"))
    if "local" in modes:
        h.append(Patch(color=PHASE_COLORS["local"], label="local body shape control"))
    if tl.switches:
        h.append(Line2D([], [], color=SWITCH_COLOR, lw=1.2, label="switch to local control"))
    if tl.markers:
        h.append(Line2D([], [], color=EVENT_COLOR, lw=0.8, ls=":", label="event (numbered)"))
    return h


def add_event_table(fig: Figure, tl: Timeline) -> None:
    """The numbered events as a legend-like table right of the axes."""
    if not tl.markers:
        return
    handles = [Line2D([], [], ls="none") for _ in tl.markers]
    labels = [f"{m.number}   {m.t:6.2f} s   {_wrap(m.text, 46)}" for m in tl.markers]
    fig.legend(handles, labels, loc="outside right lower", title="events", handlelength=0,
               handletextpad=0, alignment="left", frameon=False)  # fmt: skip


def _wrap(s: str, width: int) -> str:
    words, lines, cur = s.split(), [], ""
    for w in words:
        if cur and len(cur) + 1 + len(w) > width:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    lines.append(cur)
    return "\n            ".join(lines)


def _legend_outside(fig: Figure, handles: list[Any]) -> None:
    fig.legend(handles=handles, loc="outside right upper", frameon=False)


def _title(ax: Axes, title: str, tl: Timeline) -> None:
    """The title over the top axes, left-aligned, above the event numbers."""
    if title:
        ax.set_title(title, loc="left", pad=15 if tl.markers else 6, fontsize=9)


# ------------------------------------------------------------------ run figures
@styled
def progress_figure(
    path: Path,
    t: np.ndarray,
    distance: np.ndarray,
    commanded: np.ndarray,
    timeline: Timeline = Timeline(),
    *,
    title: str = "",
    head_x: np.ndarray | None = None,
    tail_x: np.ndarray | None = None,
    terrain: Terrain | None = None,
    goal_x: float | None = None,
    belly_force: np.ndarray | None = None,
    obstacle_force: np.ndarray | None = None,
    color: str = "#D55E00",
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """Progress along the driven path against the command; head and tail x with the
    obstacle's extent and the goal; contact forces. One absolute time axis."""
    has_x = head_x is not None and np.isfinite(head_x).any()
    forces = [f for f in (belly_force, obstacle_force) if f is not None and np.isfinite(f).any()]
    rows = 1 + int(has_x) + int(bool(forces))
    fig = new_figure(9.0, 1.0 + 1.9 * rows)
    axes = list(fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])
    shade_time_axes(axes, timeline)
    ax = axes[0]
    handles: list[Any] = []
    handles += ax.plot(t, commanded, "k--", lw=1, label="commanded (head)")
    handles += ax.plot(t, distance, color=color, lw=1.6, label="head, along its driven path")
    ax.set_ylabel("distance [m]")
    i = 1
    if has_x:
        a = axes[i]
        i += 1
        assert head_x is not None
        handles += a.plot(t, head_x, color=color, lw=1.2, alpha=0.6, label="head x")
        if tail_x is not None and np.isfinite(tail_x).any():
            handles += a.plot(t, tail_x, color="#009E73", lw=1.4, label="tail x")
        handles += _draw_obstacle_x(a, terrain)
        if goal_x is not None and math.isfinite(goal_x):
            a.axhline(goal_x, color="#009E73", ls="--", lw=1)
            handles.append(Line2D([], [], color="#009E73", ls="--", lw=1,
                                  label=f"tail goal x = {goal_x:.2f} m"))  # fmt: skip
        a.set_ylabel("x [m]")
    if forces:
        a = axes[i]
        if belly_force is not None and np.isfinite(belly_force).any():
            handles += a.plot(t, belly_force, color="#56B4E9", lw=1, label="belly contact force")
        if obstacle_force is not None and np.isfinite(obstacle_force).any():
            handles += a.plot(t, obstacle_force, color="#CC79A7", lw=1,
                              label="force on the obstacle (ground truth)")  # fmt: skip
        a.set_ylabel("force [N]")
        a.set_ylim(bottom=0)
    axes[-1].set_xlabel(TIME_LABEL)
    axes[-1].set_xlim(t[0] - (t[1] - t[0] if len(t) > 1 else 0), t[-1])
    _legend_outside(fig, handles + time_legend_handles(timeline))
    add_event_table(fig, timeline)
    _title(axes[0], title, timeline)
    return save_figure(fig, path, formats)


def _draw_obstacle_x(ax: Axes, terrain: Terrain | None) -> list[Any]:
    """The x extent of the obstacles: each box (up to three), or the whole field."""
    if terrain is None or not terrain.boxes:
        return []
    boxes = terrain.boxes
    color = "#E69F00"
    if len(boxes) > 3:
        lo = min(b.x - b.length / 2 for b in boxes)
        hi = max(b.x + b.length / 2 for b in boxes)
        ax.axhspan(lo, hi, color=color, alpha=0.18, lw=0)
        return [Patch(color=color, alpha=0.35, label=f"{terrain.kind} x {lo:.2f}…{hi:.2f} m")]
    out: list[Any] = []
    for b in boxes:
        lo, hi = b.x - b.length / 2, b.x + b.length / 2
        name = b.name or terrain.kind
        if b.length > 1.0:  # a step: its edge is what matters
            ax.axhline(lo, color=color, lw=1.4)
            out.append(Line2D([], [], color=color, lw=1.4, label=f"{name} edge x = {lo:.2f} m"))
        else:
            ax.axhspan(lo, hi, color=color, alpha=0.3, lw=0)
            out.append(Patch(color=color, alpha=0.45, label=f"{name} x {lo:.2f}…{hi:.2f} m"))
    return out


def _local_window(t: np.ndarray, timeline: Timeline) -> tuple[float, float]:
    """The time window of the local phases (with a margin), else the whole run."""
    rng = timeline.local_range
    if rng is None:
        return float(t[0]), float(t[-1])
    pad = 0.05 * (rng[1] - rng[0])
    return rng[0] - pad, rng[1] + pad


def _local_panels(t: np.ndarray, timeline: Timeline, height: float) -> tuple:
    """Two stacked panels over the local phases' window, shaded: (fig, a1, a2, lo, hi, tl)."""
    fig = new_figure(8.0, height)
    a1, a2 = fig.subplots(2, 1, sharex=True)
    lo, hi = _local_window(t, timeline)
    timeline = timeline.within(lo, hi)
    shade_time_axes([a1, a2], timeline, names=False)
    return fig, a1, a2, lo, hi, timeline


@styled
def error_figure(
    path: Path,
    t: np.ndarray,
    error: np.ndarray,
    title: str = "",
    *,
    timeline: Timeline = Timeline(),
    time_label: str = TIME_LABEL,
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """Fig. 9(b): components of e_w = w_d - w (Eq. 12) over time, local phases shaded."""
    fig, a1, a2, lo, hi, timeline = _local_panels(t, timeline, 4.4)
    h: list[Any] = []
    colors = ("#0072B2", "#D55E00", "#009E73")
    for i, lab in enumerate(["$e_1$ (x)", "$e_2$ (y)", "$e_3$ (z)"]):
        h += a1.plot(t, error[:, i] * 1e3, color=colors[i], lw=1.1, label=lab)
    for i, lab in enumerate(["$e_4$", "$e_5$", "$e_6$"]):
        h += a2.plot(t, error[:, 3 + i] * 1e3, color=colors[i], lw=1.1, ls="--", label=lab)
    a1.set_ylabel("position error [mm]")
    a2.set_ylabel("orientation error [mrad]\n(rotation vector)")
    a2.set_xlabel(time_label)
    a2.set_xlim(lo, hi)
    _legend_outside(fig, h + time_legend_handles(timeline))
    add_event_table(fig, timeline)
    _title(a1, title, timeline)
    return save_figure(fig, path, formats)


@styled
def v2_dc_figure(
    path: Path,
    t: np.ndarray,
    v2: np.ndarray,
    d_c: np.ndarray,
    title: str = "",
    *,
    timeline: Timeline = Timeline(),
    time_label: str = TIME_LABEL,
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """Fig. 9(c): the singularity measure V2 (Eq. 20) and the target distance d_c."""
    fig, a1, a2, lo, hi, timeline = _local_panels(t, timeline, 4.0)
    h = a1.semilogy(t, v2, color="#0072B2", lw=1.2, label="$V_2 = 1/\\det(JJ^T)$")
    h += a2.plot(t, d_c, color="#D55E00", lw=1.2, label="$d_c$ (distance to the target point)")
    a1.set_ylabel("$V_2$")
    a2.set_ylabel("$d_c$ [m]")
    a2.set_ylim(bottom=0)
    a2.set_xlabel(time_label)
    a2.set_xlim(lo, hi)
    _legend_outside(fig, h + time_legend_handles(timeline))
    add_event_table(fig, timeline)
    _title(a1, title, timeline)
    return save_figure(fig, path, formats)


def moving_joints(robot: RobotParams, psi: np.ndarray, threshold: float = 0.02) -> list[int]:
    """1-based joints whose |ψ| exceeds ``threshold`` of their limit at some row."""
    ratio = np.nanmax(np.abs(psi) / robot.joint_limits, axis=0) if len(psi) else np.zeros(0)
    return [j + 1 for j in range(robot.n_joints) if ratio[j] > threshold]


def _joint_list(js: Sequence[int]) -> str:
    return ", ".join(f"ψ{j}" for j in js)


@styled
def joint_limits_figure(
    path: Path,
    robot: RobotParams,
    t: np.ndarray,
    psi: np.ndarray,
    joints: Iterable[int] | None = None,
    *,
    title: str = "",
    timeline: Timeline = Timeline(),
    time_label: str = TIME_LABEL,
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """Joint angles over time as a fraction of their limits, yaw (odd) and pitch (even)
    joints apart; joints that stay within 2 % of 0 are listed, not drawn."""
    cand = sorted(set(joints) if joints is not None else range(1, robot.n_joints + 1))
    moving = set(moving_joints(robot, psi))
    any_moves = [any(j in moving for j in cand if j % 2 == p) for p in (1, 0)]
    ratios = [1.0 if a else 0.3 for a in any_moves]
    fig = new_figure(9.0, 1.2 + 1.9 * sum(ratios))
    axes = fig.subplots(2, 1, sharex=True, height_ratios=ratios)
    shade_time_axes(list(axes), timeline, names=False)
    cmap = matplotlib.colormaps["viridis"]
    for ax, parity, kind in ((axes[0], 1, "yaw"), (axes[1], 0, "pitch")):
        js = [j for j in cand if j % 2 == parity]
        drawn = [j for j in js if j in moving]
        still = [j for j in js if j not in moving]
        for j in drawn:
            c = cmap(0.9 * (j - 1) / max(robot.n_joints - 1, 1))
            ax.plot(t, psi[:, j - 1] / robot.joint_limits[j - 1], color=c, lw=1.1, label=f"ψ{j}")
        for y in (1.0, -1.0):
            ax.axhline(y, color="k", ls="--", lw=0.8)
        ax.set_ylim(-1.15, 1.15)
        ax.set_ylabel(f"{kind}: ψ / limit" if drawn else kind)
        sub = f"{kind} joints ({'odd' if parity else 'even'}); dashed: ±limit"
        if still:
            sub += f"; within 2 % of 0, not drawn: {_joint_list(still)}"
        ax.set_title(sub, fontsize=7.5, loc="left")
        if drawn:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                      ncol=1 if len(drawn) <= 8 else 2, borderaxespad=0)  # fmt: skip
        else:
            ax.text(0.5, 0.5, f"no {kind} joint moves", transform=ax.transAxes,
                    ha="center", va="center", color="0.4")  # fmt: skip
            ax.set_yticks([-1, 0, 1])
    axes[1].set_xlabel(time_label)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, formats)


class _BodyExtent(NamedTuple):
    """The axes' limits of a body figure and the terrain boxes within them."""

    x0: float
    x1: float
    y0: float
    y1: float
    z1: float
    boxes: list[Box]


def _body_extent(pts: np.ndarray, terrain: Terrain | None) -> _BodyExtent:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = 0.08
    x0, x1 = lo[0] - margin, hi[0] + margin
    boxes = [b for b in (terrain.boxes if terrain else ()) if b.x + b.length / 2 > x0
             and b.x - b.length / 2 < x1]  # fmt: skip
    z1 = max(hi[2], max((b.height for b in boxes), default=0.0)) + 0.05
    y0 = min(lo[1], min((b.y - b.width / 2 for b in boxes), default=lo[1])) - margin
    y1 = max(hi[1], max((b.y + b.width / 2 for b in boxes), default=hi[1])) + margin
    y0, y1 = max(y0, lo[1] - 0.4), min(y1, hi[1] + 0.4)
    return _BodyExtent(x0, x1, y0, y1, max(z1, 0.25), boxes)


def _draw_boxes(a_side: Axes, a_top: Axes, boxes: Sequence[Box], kind: str) -> list[Any]:
    """The boxes in both views, darker the higher; the legend handle (none without boxes)."""
    hmax = max((b.height for b in boxes), default=1.0)
    for b in boxes:
        shade = str(0.82 - 0.45 * b.height / max(hmax, 1e-9))
        a_side.add_patch(Rectangle((b.x - b.length / 2, 0.0), b.length, b.height, fc=shade,
                                   ec="0.35", lw=0.4, alpha=0.55, zorder=1))  # fmt: skip
        a_top.add_patch(Rectangle((b.x - b.length / 2, b.y - b.width / 2), b.length, b.width,
                                  fc=shade, ec="0.35", lw=0.4, zorder=1))  # fmt: skip
    if not boxes:
        return []
    return [Patch(fc="0.6", ec="0.35", label=f"terrain ({kind}, darker = higher)")]


@styled
def body_figure(
    path: Path,
    shapes: Sequence[tuple[str, np.ndarray]],
    terrain: Terrain | None = None,
    *,
    title: str = "",
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """Body shapes (head, joints, tail points) in a side view (x–z) and a top view
    (x–y) at equal scales, with the terrain's boxes."""
    ext = _body_extent(np.vstack([p for _, p in shapes]), terrain)
    x0, x1, y0, y1, z1 = ext.x0, ext.x1, ext.y0, ext.y1, ext.z1
    w = 9.0
    ax_w = w - 0.8
    h_side = ax_w * (z1 + 0.02) / (x1 - x0)
    h_top = ax_w * (y1 - y0) / (x1 - x0)
    fig = new_figure(w, min(1.9 + h_side + h_top, 9.0))
    a_side, a_top = fig.subplots(
        2, 1, sharex=True, height_ratios=[max(h_side, 0.25), max(h_top, 0.25)]
    )
    handles = _draw_boxes(a_side, a_top, ext.boxes, terrain.kind if terrain is not None else "")
    a_side.axhline(0.0, color="0.3", lw=0.8)
    for k, (label, p) in enumerate(shapes):
        c = SHAPE_COLORS[k % len(SHAPE_COLORS)]
        handles += a_side.plot(p[:, 0], p[:, 2], "o-", color=c, ms=2.5, lw=1.3, label=label,
                               zorder=3)  # fmt: skip
        a_top.plot(p[:, 0], p[:, 1], "o-", color=c, ms=2.5, lw=1.3, zorder=3)
        a_side.plot(p[:1, 0], p[:1, 2], "^", color=c, ms=6, zorder=4)
        a_top.plot(p[:1, 0], p[:1, 1], "^", color=c, ms=6, zorder=4)
    handles.append(Line2D([], [], marker="^", color="k", ls="none", label="head"))
    a_side.set_xlim(x0, x1)
    a_side.set_ylim(-0.02, z1)
    a_top.set_ylim(y0, y1)
    for a in (a_side, a_top):
        a.set_aspect("equal", adjustable="box")
    a_side.set_ylabel("z [m]")
    a_side.set_title("side view (equal scales)", fontsize=7.5, loc="left")
    a_top.set_title("top view", fontsize=7.5, loc="left")
    a_top.set_ylabel("y [m]")
    a_top.set_xlabel("x [m]")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               frameon=False)  # fmt: skip
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, formats)


def body_before_after_figure(
    path: Path,
    before: np.ndarray,
    after: np.ndarray,
    *,
    terrain: Terrain | None = None,
    title: str = "",
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """The body before and after (side and top views, equal scales)."""
    return body_figure(path, [("before", before), ("after", after)], terrain, title=title,
                       formats=formats)  # fmt: skip


# ------------------------------------------------------------------ curve command
def plot_joint_angles(ax: Axes, robot: RobotParams, psi: np.ndarray, label: str = "ψ") -> None:
    """Bar chart of joint angles against their limits (yaw odd, pitch even)."""
    j = np.arange(1, robot.n_joints + 1)
    lim = robot.joint_limits
    colors = ["#0072B2" if k % 2 else "#E69F00" for k in j]
    ax.bar(j, psi, color=colors, label=label)
    ax.step(np.r_[j - 0.5, j[-1] + 0.5], np.r_[lim, lim[-1]], "k--", where="post", lw=0.8)
    ax.step(np.r_[j - 0.5, j[-1] + 0.5], -np.r_[lim, lim[-1]], "k--", where="post", lw=0.8)
    ax.legend(handles=[Patch(color="#0072B2", label="yaw (odd)"),
                       Patch(color="#E69F00", label="pitch (even)"),
                       Line2D([], [], color="k", ls="--", lw=0.8, label="±limit")],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)  # fmt: skip
    ax.set_xlabel("joint")
    ax.set_ylabel("angle [rad]")
    ax.set_xticks(j)


def _equal_3d(ax: Any, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, r = 0.5 * (lo + hi), 0.5 * (hi - lo) + 1e-3
    r = np.maximum(r, 0.12 * float(r.max()))  # a flat dimension keeps a readable depth
    ax.set_xlim(c[0] - r[0], c[0] + r[0])
    ax.set_ylim(c[1] - r[1], c[1] + r[1])
    ax.set_zlim(c[2] - r[2], c[2] + r[2])
    ax.set_box_aspect(tuple(2 * r), zoom=0.85)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


@styled
def curve_figure(
    path: Path,
    robot: RobotParams,
    curve_points: np.ndarray,
    body_points: np.ndarray,
    psi: np.ndarray,
    title: str = "",
    *,
    formats: Iterable[str] = ("png",),
) -> list[Path]:
    """3-D curve with the fitted body (equal axis scales), and joint angles against limits."""
    fig = new_figure(11.0, 4.2)
    grid = fig.add_gridspec(1, 2, width_ratios=[1.25, 1.0])
    ax = fig.add_subplot(grid[0, 0], projection="3d")
    ax.plot(*curve_points.T, "-", color="0.5", lw=2, label="backbone curve")
    ax.plot(*body_points.T, "o-", color="#D55E00", ms=3, lw=1, label="body (fitted)")
    ax.plot(*body_points[:1].T, "k^", ms=6, label="head")
    _equal_3d(ax, np.vstack([curve_points, body_points]))
    ax.legend(loc="upper left", frameon=False)
    ax2 = fig.add_subplot(grid[0, 1])
    plot_joint_angles(ax2, robot, psi)
    ax2.set_title("joint angles")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, formats)


def __getattr__(name: str) -> Any:
    """``plt`` for callers of the 0.1 module (pyplot, imported on first use only)."""
    if name == "plt":
        import matplotlib.pyplot as plt

        return plt
    raise AttributeError(name)
