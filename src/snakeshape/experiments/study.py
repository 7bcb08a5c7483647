"""Success-rate study over many seeded step fields, in parallel and resumable.

Each trial (method, seed) runs :func:`~snakeshape.experiments.runner.run_scenario` without
video in a worker process and writes ``trials/<method>-<seed>.json`` when it
finishes (written to a temporary name and renamed, so a file is whole or absent).
Starting the same study again skips the trials already on disk: a crashed or
interrupted study keeps what finished and picks up where it stopped. Runs are
deterministic per seed (MuJoCo on one thread, no random state outside the field).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.drivers.settings import METHODS, check_method
from snakeshape.errors import SimulationError, SnakeshapeError
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.experiments.seeding import field_scenario
from snakeshape.io import write_json


def _trial(scenario: str, method: str, seed: int) -> dict[str, Any]:
    base = load_scenario(scenario)
    sc = field_scenario(base, seed)
    try:
        m = run_scenario(sc, None, video=False, method=method).metrics.to_json()
    except SimulationError as exc:
        m = {"method": method, "outcome": "failed", "crossed": False,
             "failure_cause": "simulation error", "error": str(exc), "stuck_events": 0,
             "recoveries": 0}  # fmt: skip
    m["seed"] = seed
    return m


def _write_atomic(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_suffix(".tmp")
    write_json(tmp, data)
    os.replace(tmp, path)


def run_study(
    scenario: str,
    trials: int,
    seed: int,
    workers: int,
    out: Path,
    methods: tuple[str, ...] = METHODS,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) the study and write ``summary.json``, ``summary.md``, ``study.png``."""
    if not isinstance(trials, int) or trials <= 0:
        raise SnakeshapeError(f"--trials must be a positive integer, got {trials}")
    if not isinstance(workers, int) or workers <= 0:
        raise SnakeshapeError(f"--workers must be a positive integer, got {workers}")
    for m in methods:
        check_method(m)
    base = load_scenario(scenario)
    if base.autonomy is None:
        raise SnakeshapeError(f"scenario {scenario!r} has no [autonomy] table: nothing to study")
    tdir = out / "trials"
    tdir.mkdir(parents=True, exist_ok=True)
    jobs = [(m, seed + i) for i in range(trials) for m in methods]
    todo = [j for j in jobs if not (tdir / f"{j[0]}-{j[1]}.json").exists()]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="study", unit="trial")
    ex = ProcessPoolExecutor(max_workers=workers)
    try:
        pending = {ex.submit(_trial, scenario, m, s): (m, s) for m, s in todo}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                m, s = pending.pop(f)
                _write_atomic(tdir / f"{m}-{s}.json", f.result())
                if bar is not None:
                    bar.update(1)
    except BaseException:
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        ex.shutdown(wait=True)
        if bar is not None:
            bar.close()
    results = [json.loads((tdir / f"{m}-{s}.json").read_text()) for m, s in jobs]
    summary = summarize(results, methods, scenario, trials, seed)
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_table(summary))
    study_figure(out / "study.png", summary)
    return summary


def summarize(results: list[dict[str, Any]], methods, scenario: str, trials: int, seed: int):
    per: dict[str, Any] = {}
    for m in methods:
        rs = [r for r in results if r.get("method") == m]
        crossed = [r for r in rs if r.get("crossed")]
        causes = Counter(r.get("failure_cause") for r in rs if not r.get("crossed"))
        per[m] = {
            "trials": len(rs),
            "crossed": len(crossed),
            "success_rate": len(crossed) / len(rs) if rs else 0.0,
            "stuck_events": int(sum(r.get("stuck_events", 0) for r in rs)),
            "recoveries": int(sum(r.get("recoveries", 0) for r in rs)),
            "recovered_then_crossed": sum(1 for r in crossed if r.get("recoveries", 0) > 0),
            "mean_time_to_cross_s": float(np.mean([r["time_s"] for r in crossed]))
            if crossed else None,
            "failures": dict(sorted(causes.items(), key=lambda kv: -kv[1])),
        }  # fmt: skip
    return {"scenario": scenario, "trials": trials, "first_seed": seed,
            "methods": list(methods), "per_method": per}  # fmt: skip


NAMES = {"shape-shift": "(a) shape shift only", "paper": "(b) paper's fixed setting",
         "auto": "(c) automatic planning"}  # fmt: skip


def summary_table(summary: dict[str, Any]) -> str:
    lines = [
        f"Study: {summary['scenario']}, {summary['trials']} fields, seeds "
        f"{summary['first_seed']}..{summary['first_seed'] + summary['trials'] - 1}",
        "",
        "| method | crossed | stuck events | recoveries | recovered → crossed "
        "| failures by cause |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for m, r in summary["per_method"].items():
        f = ", ".join(f"{k}: {v}" for k, v in r["failures"].items()) or "–"
        lines.append(
            f"| {NAMES.get(m, m)} | {r['crossed']}/{r['trials']} ({r['success_rate']:.0%}) | "
            f"{r['stuck_events']} | {r['recoveries']} | {r['recovered_then_crossed']} | {f} |"
        )
    return "\n".join(lines) + "\n"


def study_figure(path: Path, summary: dict[str, Any]) -> None:
    from snakeshape.report.figures import plt

    per = summary["per_method"]
    methods = list(per)
    causes = sorted({c for r in per.values() for c in r["failures"]})
    fig, ax = plt.subplots(figsize=(7, 3.6))
    x = np.arange(len(methods))
    bottom = np.array([per[m]["crossed"] for m in methods], dtype=float)
    ax.bar(x, bottom, color="tab:green", label="crossed")
    cmap = plt.get_cmap("tab10")
    for i, c in enumerate(causes):
        v = np.array([per[m]["failures"].get(c, 0) for m in methods], dtype=float)
        ax.bar(x, v, bottom=bottom, color=cmap((i + 3) % 10), label=f"failed: {c}")
        bottom += v
    ax.set_xticks(x, [NAMES.get(m, m) for m in methods], fontsize=8)
    ax.set_ylabel("fields")
    ax.set_title(f"{summary['scenario']}: {summary['trials']} seeded fields")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
