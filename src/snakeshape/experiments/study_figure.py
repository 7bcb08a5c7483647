"""Figures of studies and sweeps (matplotlib's object-oriented API: no global state)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from snakeshape.report.figures import METHOD_COLORS, METHOD_SHORT

#: Failure causes, in a fixed order of fixed colours (so figures compare).
CAUSE_COLORS = ("#E69F00", "#56B4E9", "#CC79A7", "#F0E442", "#009E73", "#000000", "#999999")


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=150)


def method_color(m: str) -> str:
    return METHOD_COLORS.get(m, "#444444")


def study_figure(path: Path, summary: Mapping[str, Any]) -> None:
    """Crossed fields per method (method colour) stacked on failures by cause."""
    per = summary["per_method"]
    methods = list(per)
    causes = sorted({c for r in per.values() for c in r["failures"]})
    fig = Figure(figsize=(7, 3.6))
    ax = fig.add_subplot()
    x = np.arange(len(methods))
    bottom = np.array([per[m]["crossed"] for m in methods], dtype=float)
    ax.bar(x, bottom, color=[method_color(m) for m in methods], label="crossed")
    for i, c in enumerate(causes):
        v = np.array([per[m]["failures"].get(c, 0) for m in methods], dtype=float)
        ax.bar(x, v, bottom=bottom, color=CAUSE_COLORS[i % len(CAUSE_COLORS)], alpha=0.6,
               label=f"failed: {c}")  # fmt: skip
        bottom += v
    for i, m in enumerate(methods):
        lo, hi = per[m]["success_rate_ci95"]
        n = per[m]["trials"]
        ax.errorbar(i, per[m]["crossed"], yerr=[[per[m]["crossed"] - lo * n], [hi * n -
                    per[m]["crossed"]]], color="k", capsize=4, lw=1)  # fmt: skip
    ax.set_xticks(x, [METHOD_SHORT.get(m, m) for m in methods], fontsize=8)
    ax.set_ylabel("fields (bar: crossed, whisker: 95 % CI)")
    ax.set_title(f"{summary['scenario']}: {summary['trials']} seeded fields", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    _save(fig, path)


def sweep_figure(
    path: Path,
    tune: Mapping[str, Sequence[Mapping[str, Any]]],
    test: Mapping[str, Sequence[Mapping[str, Any]]],
    title: str,
) -> None:
    """Success rate with 95 % intervals: every variant on the tune seeds (left), the
    chosen variant and the default on the test seeds (right); one colour per method.

    ``tune`` / ``test``: method → rows with ``variant``, ``rate``, ``low``, ``high``.
    """
    fig = Figure(figsize=(8, 3.6))
    axes = fig.subplots(1, 2, sharey=True, width_ratios=[3, 1.4])
    for ax, data, name in ((axes[0], tune, "tune seeds"), (axes[1], test, "test seeds")):
        methods = list(data)
        width = 0.8 / max(1, len(methods))
        labels: list[str] = []
        for rows in data.values():
            for r in rows:
                if r["variant"] not in labels:
                    labels.append(r["variant"])
        for j, m in enumerate(methods):
            for r in data[m]:
                i = labels.index(r["variant"])
                xi = i + (j - (len(methods) - 1) / 2) * width
                ax.bar(xi, r["rate"], width * 0.9, color=method_color(m),
                       label=METHOD_SHORT.get(m, m) if r is data[m][0] else None)  # fmt: skip
                ax.errorbar(xi, r["rate"], yerr=[[r["rate"] - r["low"]], [r["high"] - r["rate"]]],
                            color="k", capsize=3, lw=1)  # fmt: skip
        ax.set_xticks(np.arange(len(labels)), labels, fontsize=7, rotation=30, ha="right")
        ax.set_title(name, fontsize=9)
        ax.set_ylim(0, 1.05)
    axes[0].set_ylabel("success rate (95 % CI)")
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)


def roc_points(roc: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(thresholds, true-positive rates, false-positive rates) from a detector's summed
    ROC bins (``observers.stuck_labels``): a period counts as an alarm at threshold θ
    when its statistic is at least θ (the bin's lower edge)."""
    edges = np.asarray(roc["bins"], dtype=float)[:-1]
    pos = np.asarray(roc["pos"], dtype=float)
    neg = np.asarray(roc["neg"], dtype=float)
    tp = np.cumsum(pos[::-1])[::-1]  # periods at or above each lower edge
    fp = np.cumsum(neg[::-1])[::-1]
    tpr = tp / pos.sum() if pos.sum() else np.full(len(edges), np.nan)
    fpr = fp / neg.sum() if neg.sum() else np.full(len(edges), np.nan)
    return edges, tpr, fpr


def roc_figure(path: Path, summary: Mapping[str, Any], threshold: float | None = None) -> bool:
    """The stuck detector's period-level ROC over its statistic, per arm that has one
    (True when written); ``threshold`` marks the rule's setting."""
    per = summary["per_method"]
    arms = [m for m in per if (per[m].get("stuck_detection") or {}).get("roc")]
    if not arms:
        return False
    fig = Figure(figsize=(4.6, 4.0))
    ax = fig.add_subplot()
    for m in arms:
        edges, tpr, fpr = roc_points(per[m]["stuck_detection"]["roc"])
        ax.plot(fpr, tpr, "-", color=method_color(m.split("@")[0]), label=m)
        if threshold is not None:
            i = int(np.clip(np.searchsorted(edges, threshold), 0, len(edges) - 1))
            ax.plot([fpr[i]], [tpr[i]], "o", color="k")
            ax.annotate(f"θ = {edges[i]:.2f}", (fpr[i], tpr[i]), textcoords="offset points",
                        xytext=(6, -12), fontsize=8)  # fmt: skip
    ax.plot([0, 1], [0, 1], ":", color="#999999", lw=0.8)
    ax.set_xlabel("false-positive rate (shape-shift periods not stuck)")
    ax.set_ylabel("true-positive rate (stuck periods)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_title(f"stuck detector ROC, {summary.get('scenario', '')}", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    _save(fig, path)
    return True
