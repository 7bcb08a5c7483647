"""Per-seed comparison of the variants in tuning ``trials.csv`` files against a base variant.

Each file has one row per run (``family``, ``variant``, ``seed``, ``outcome``, ``cause``,
as ``docs/results/operator-tuning/trials.csv``); the files are read together, so the
base's runs are kept once (0.10's in ``docs/results/wheel-limit-tuning/trials.csv``,
variant ``wheel_speed_limit 10 rad/s``). For every variant but the base, per
family and pooled: fields crossed, seeds gained and lost against the base (exact
McNemar p, Newcombe interval of the difference), the failures by cause, and the
verdict of the adoption rule used here since 0.9: more seeds gained than lost,
pooled, and no family more than ``--max-loss`` seeds worse.

Run: ``python docs/results/compare_variants.py docs/results/wheel-limit-tuning/trials.csv
docs/results/operator-tuning/trials.csv`` (the base's name is the default of ``--base``;
variants of other files, here 0.10's no-limit arm, are compared too).
"""

from __future__ import annotations

import argparse
import csv
from collections import Counter, defaultdict

from snakeshape.experiments.stats import paired_comparison


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trials", nargs="+")
    ap.add_argument("--base", default="wheel_speed_limit 10 rad/s")
    ap.add_argument("--max-loss", type=int, default=3)
    a = ap.parse_args()
    runs: dict[tuple[str, str], dict[int, bool]] = defaultdict(dict)
    causes: dict[tuple[str, str], Counter] = defaultdict(Counter)
    for path in a.trials:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                key = (r["variant"], r["family"])
                runs[key][int(r["seed"])] = r["outcome"] == "crossed"
                if r["outcome"] != "crossed":
                    causes[key][r["cause"] or r["outcome"]] += 1
    variants = sorted({v for v, _ in runs} - {a.base})
    for v in variants:
        print(f"## {v} against {a.base}")
        gained = lost = 0
        worst = 0
        for (var, fam), new in sorted(runs.items()):
            if var != v or (a.base, fam) not in runs:
                continue
            c = paired_comparison(new, runs[(a.base, fam)])
            gained, lost = gained + int(c["only_first"]), lost + int(c["only_second"])
            worst = max(worst, int(c["second"]) - int(c["first"]))
            print(f"- {fam}: {c['first']}/{c['seeds']} against {c['second']}/{c['seeds']}, "
                  f"{c['only_first']} gained / {c['only_second']} lost, difference "
                  f"{100 * c['difference']:+.0f} points ({100 * c['difference_low']:+.0f} to "
                  f"{100 * c['difference_high']:+.0f}), McNemar p = {c['p_value']:.3g}; "
                  f"failures: {dict(causes[(var, fam)])}")  # fmt: skip
        ok = gained > lost and worst <= a.max_loss
        print(f"- pooled: {gained} gained / {lost} lost; largest family loss {worst}: "
              f"rule {'passed' if ok else 'failed'}\n")  # fmt: skip


if __name__ == "__main__":
    main()
