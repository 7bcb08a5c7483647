"""Step-field evaluation: crossed / tipped over / righted / stuck / recoveries per method.

Runs ``run_scenario(field_scenario(load_scenario(scenario), seed), None, video=False,
method=m)`` for every (method, seed) in a pool of ``--workers`` processes, keeps one
JSON per trial under ``OUT/trials/`` (a rerun skips the finished ones) and writes
``OUT/summary.json`` and ``OUT/summary.md`` with 95 % Wilson intervals.

    python docs/results/field_study.py OUT --seeds 1000:1100 --workers 2
    python docs/results/field_study.py OUT --seeds 0:20 --set operator.speed=0.04

``--set a.b=value`` overrides an ``[autonomy]`` setting (value parsed as JSON) for
tuning; the held-out run uses the built-in defaults.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

Z95 = 1.959963984540054


def wilson(k: int, n: int) -> tuple[float, float]:
    if n == 0:
        return (0.0, 1.0)
    z2 = Z95 * Z95
    c = (k + z2 / 2) / (n + z2)
    h = Z95 * math.sqrt(k * (n - k) / n + z2 / 4) / (n + z2)
    return (max(0.0, c - h), min(1.0, c + h))


def _override(obj: Any, path: list[str], value: Any) -> Any:
    if len(path) == 1:
        return replace(obj, **{path[0]: value})
    return replace(obj, **{path[0]: _override(getattr(obj, path[0]), path[1:], value)})


def trial(scenario: str, method: str, seed: int, sets: list[tuple[str, Any]]) -> dict[str, Any]:
    from snakeshape.errors import SimulationError
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    sc = field_scenario(load_scenario(scenario), seed)
    a = sc.autonomy
    for key, v in sets:
        a = _override(a, key.split("."), tuple(v) if isinstance(v, list) else v)
    sc = replace(sc, autonomy=a)
    try:
        m = run_scenario(sc, None, video=False, method=method).metrics.to_json()
    except SimulationError as exc:
        m = {"method": method, "outcome": "error", "crossed": False,
             "failure_cause": "simulation error", "error": str(exc)}  # fmt: skip
    m["seed"] = seed
    return m


def _run(args: tuple) -> tuple[str, int, dict[str, Any]]:
    scenario, method, seed, sets = args
    return method, seed, trial(scenario, method, seed, sets)


def summarize(results: list[dict[str, Any]], methods: list[str]) -> dict[str, Any]:
    per: dict[str, Any] = {}
    for m in methods:
        rs = [r for r in results if r.get("method") == m]
        n = len(rs)
        crossed = sum(1 for r in rs if r.get("crossed") or r.get("outcome") == "crossed")
        tipped_any = sum(1 for r in rs if r.get("tipovers", 0) > 0)
        ended = sum(1 for r in rs if r.get("failure_cause") == "tipped over")
        righted = sum(1 for r in rs if r.get("tipovers", 0) > 0 and r.get("righted"))
        righted_crossed = sum(1 for r in rs if r.get("tipovers", 0) > 0 and r.get("righted")
                              and r.get("outcome") == "crossed")  # fmt: skip
        stuck_runs = sum(1 for r in rs if r.get("stuck_events", 0) > 0)
        mech = Counter(e.get("mechanism") for r in rs for e in r.get("tipover_events", []))
        causes = Counter(r.get("failure_cause") for r in rs if r.get("outcome") != "crossed")
        per[m] = {
            "trials": n,
            "crossed": crossed,
            "crossed_rate": crossed / n if n else None,
            "crossed_wilson95": wilson(crossed, n),
            "tipped_runs": tipped_any,
            "tipped_runs_wilson95": wilson(tipped_any, n),
            "ended_tipped": ended,
            "ended_tipped_wilson95": wilson(ended, n),
            "tipovers": int(sum(r.get("tipovers", 0) for r in rs)),
            "righted_runs": righted,
            "righted_then_crossed": righted_crossed,
            "stuck_events": int(sum(r.get("stuck_events", 0) for r in rs)),
            "runs_with_stuck_events": stuck_runs,
            "recoveries": int(sum(r.get("recoveries", 0) for r in rs)),
            "recovered_then_crossed": sum(
                1 for r in rs if r.get("recoveries", 0) > 0 and r.get("outcome") == "crossed"
            ),
            "tipover_mechanisms": dict(mech.most_common()),
            "failures": dict(causes.most_common()),
            "crossed_seeds": sorted(r["seed"] for r in rs if r.get("outcome") == "crossed"),
        }
    return per


def table(summary: dict[str, Any]) -> str:
    lines = [
        f"Step field `{summary['scenario']}`, seeds {summary['seeds']}, "
        f"{summary['wall_s']:.0f} s wall",
        "",
        "| method | crossed (95 % CI) | runs tipped | ended tipped (95 % CI) | righted runs "
        "| righted → crossed | stuck events (runs) | recoveries | recovered → crossed |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for m, r in summary["per_method"].items():
        lo, hi = r["crossed_wilson95"]
        tlo, thi = r["ended_tipped_wilson95"]
        lines.append(
            f"| {m} | {r['crossed']}/{r['trials']} ({lo:.0%}-{hi:.0%}) | {r['tipped_runs']} | "
            f"{r['ended_tipped']} ({tlo:.0%}-{thi:.0%}) | {r['righted_runs']} | "
            f"{r['righted_then_crossed']} | {r['stuck_events']} ({r['runs_with_stuck_events']}) | "
            f"{r['recoveries']} | {r['recovered_then_crossed']} |"
        )
    lines.append("")
    for m, r in summary["per_method"].items():
        lines.append(f"- {m}: failures {r['failures']}; tip-over mechanisms "
                     f"{r['tipover_mechanisms']}")  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--scenario", default="step-field")
    ap.add_argument("--seeds", default="1000:1100", help="first:stop")
    ap.add_argument("--methods", default="shape-shift,paper,auto")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    a = ap.parse_args()
    lo, hi = (int(x) for x in a.seeds.split(":"))
    methods = a.methods.split(",")
    sets = [(k, json.loads(v)) for k, v in (s.split("=", 1) for s in a.sets)]
    tdir = a.out / "trials"
    tdir.mkdir(parents=True, exist_ok=True)
    jobs = [(a.scenario, m, s, sets) for s in range(lo, hi) for m in methods]
    todo = [j for j in jobs if not (tdir / f"{j[1]}-{j[2]}.json").exists()]
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=min(2, a.workers)) as ex:
        for m, s, r in ex.map(_run, todo):
            tmp = tdir / f"{m}-{s}.tmp"
            tmp.write_text(json.dumps(r, indent=1, default=str))
            os.replace(tmp, tdir / f"{m}-{s}.json")
    results = [json.loads((tdir / f"{m}-{s}.json").read_text()) for _, m, s, _ in jobs]
    summary = {
        "scenario": a.scenario, "seeds": f"{lo}..{hi - 1}", "methods": methods,
        "overrides": dict(sets), "wall_s": time.time() - t0,
        "per_method": summarize(results, methods),
    }  # fmt: skip
    (a.out / "summary.json").write_text(json.dumps(summary, indent=1))
    (a.out / "summary.md").write_text(table(summary))
    print(table(summary))


if __name__ == "__main__":
    main()
