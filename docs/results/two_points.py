"""What a belly-double study's trials say beyond its summary (docs/stepfield.md, "Two stuck
points at once"): per method, the fields crossed, the failures whose tail was truly past
the goal at the end (the twin's truth, for evaluation only), the runs with a recovery of
several parts, the runs with an episode of two located stuck points, the "stopped short"
failures that met "no feasible plan", the median recovery (``recover`` to ``resume``);
then every pair of methods on the same seeds (exact
McNemar test, Newcombe interval of the difference).

    python docs/results/two_points.py out/belly-double-heldout
    python docs/results/two_points.py out/br-0.6 --against docs/results/stuck-heldout/trials.csv

``--against``: a study's ``trials.csv`` run earlier on the same seeds; each method that
both hold is compared across the two.
"""

from __future__ import annotations

import argparse
import csv
import json
from itertools import combinations
from pathlib import Path
from statistics import median

from snakeshape.experiments.stats import paired_comparison


def load_trials(study: Path) -> dict[tuple[str, int], dict]:
    """(method, seed) → the trial's JSON, from ``STUDY/trials/*.json``."""
    out = {}
    for f in sorted((study / "trials").glob("*.json")):
        d = json.loads(f.read_text())
        out[(d["method"], int(d["seed"]))] = d
    if not out:
        raise SystemExit(f"{study}: no trials/*.json")
    return out


def _line(a: str, b: str, r: dict) -> str:
    return (f"{a} vs {b}: {r['first']} against {r['second']} of {r['seeds']}, "
            f"{100 * r['difference']:+.0f} points ({100 * r['difference_low']:+.0f} to "
            f"{100 * r['difference_high']:+.0f}), only first / only second "
            f"{r['only_first']} / {r['only_second']}, McNemar p = {r['p_value']:.2g}")  # fmt: skip


def recovery_seconds(trial: dict) -> list[float]:
    """How long each recovery of a trial lasted: its ``recover`` event to the next
    ``resume`` [s]."""
    out, began = [], None
    for e in trial["events"]:
        if e.get("kind") == "recover":
            began = e["t"]
        elif e.get("kind") == "resume" and began is not None:
            out.append(e["t"] - began)
            began = None
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("--against", type=Path, help="an earlier study's trials.csv, same seeds")
    a = ap.parse_args()
    trials = load_trials(a.study)
    methods = sorted({m for m, _ in trials})
    crossed: dict[str, dict[int, bool]] = {}
    for m in methods:
        runs = [d for (mm, _), d in trials.items() if mm == m]
        crossed[m] = {int(d["seed"]): bool(d["crossed"]) for d in runs}
        failed = [d for d in runs if not d["crossed"]]
        past = sum(1 for d in failed if d["tail_x_final_m"] > d["goal_x_m"])
        multi = sum(1 for d in runs if any("+" in e["what"] for e in d["events"]))
        two = sum(1 for d in runs if any(len(e["points"]) > 1 for e in d["episodes"]))
        short = [d for d in failed if "stopped short" in (d["failure_cause"] or "")]
        unplanned = sum(1 for d in short if any("no feasible" in e["what"] for e in d["events"]))
        plans = f"{len(short)} stopped short, {unplanned} of them after 'no feasible plan'"
        print(f"{m}: crossed {sum(crossed[m].values())}/{len(runs)}; of {len(failed)} failures "
              f"{past} with the tail truly past the goal; {multi} runs with a recovery of "
              f"several parts; {two} with an episode of two located stuck points; "
              f"{plans}")  # fmt: skip
        durations = [t for d in runs for t in recovery_seconds(d)]
        if durations:
            print(f"  {len(durations)} recoveries, a median {median(durations):.1f} s")
    for x, y in combinations(methods, 2):
        print(_line(x, y, paired_comparison(crossed[x], crossed[y])))
    if a.against is not None:
        with a.against.open() as f:
            rows = list(csv.DictReader(f))
        for m in methods:
            old = {int(r["seed"]): r["crossed"] == "True" for r in rows if r["method"] == m}
            if old:
                print(
                    _line(f"{m} (this)", f"{m} ({a.against})", paired_comparison(crossed[m], old))
                )


if __name__ == "__main__":
    main()
