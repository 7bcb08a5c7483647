"""Two studies' ``trials.csv`` on the same seeds, compared per method: fields crossed,
seeds gained and lost (exact McNemar p, Newcombe interval of the difference).

    python docs/results/paired_studies.py NEW/trials.csv OLD/trials.csv

e.g. ``docs/results/fit-gate-heldout-0.16/valley-field-2000-no-belly-sensors/trials.csv``
against ``docs/results/dwell-heldout-0.15/valley-field-2000-no-belly-sensors/trials.csv``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from two_points import _line

from snakeshape.experiments.stats import paired_comparison


def crossed(path: Path) -> dict[str, dict[int, bool]]:
    """method -> seed -> crossed, from a study's ``trials.csv`` (its study stage)."""
    out: dict[str, dict[int, bool]] = {}
    with path.open() as f:
        for r in csv.DictReader(f):
            if r.get("stage", "study") == "study":
                out.setdefault(r["method"], {})[int(r["seed"])] = r["crossed"] == "True"
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("new", type=Path)
    ap.add_argument("old", type=Path)
    a = ap.parse_args()
    new, old = crossed(a.new), crossed(a.old)
    for m in sorted(set(new) & set(old)):
        print(_line(f"{m} (new)", f"{m} (old)", paired_comparison(new[m], old[m])))


if __name__ == "__main__":
    main()
