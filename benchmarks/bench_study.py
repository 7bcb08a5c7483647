"""Study throughput: trials per minute on Ray against the local process pool, same run.

Both backends run the same trials (``--trials`` seeded fields × ``--methods``) with
``--workers`` workers into fresh folders, one after the other (never at once), in
``--rounds`` alternating rounds; every trial JSON is checked to be identical across
backends (apart from wall-clock fields). Ray is timed twice: the run on a Ray that is
already up (as on a cluster), and end to end including ``ray.init`` (a laptop's first
study); the process pool's time always includes spawning its workers.
Run: ``python benchmarks/bench_study.py [--scenario step-field --trials 8 --workers 2]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from snakeshape.experiments.study import comparable, run_study


def _trials(out: Path) -> dict[str, dict]:
    return {p.name: comparable(json.loads(p.read_text())) for p in (out / "trials").glob("*.json")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="step-field")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--methods", default="auto")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    import ray

    methods = tuple(a.methods.split(","))
    n = a.trials * len(methods)
    rates: dict[str, list[float]] = {"process": [], "ray (warm)": [], "ray (with init)": []}
    ref = None
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for backend in ("process", "ray"):
                out = Path(tmp) / f"{backend}-{r}"
                init = 0.0
                if backend == "ray":
                    t0 = time.perf_counter()
                    ray.init(num_cpus=a.workers, include_dashboard=False, log_to_driver=False,
                             configure_logging=False)  # fmt: skip
                    init = time.perf_counter() - t0
                t0 = time.perf_counter()
                run_study(a.scenario, a.trials, 0, a.workers, out, methods, progress=False,
                          backend=backend)  # fmt: skip
                wall = time.perf_counter() - t0
                if backend == "ray":
                    ray.shutdown()
                    rates["ray (warm)"].append(n / wall * 60)
                    rates["ray (with init)"].append(n / (wall + init) * 60)
                    print(f"round {r}: ray     {wall:6.1f} s + init {init:4.1f} s")
                else:
                    rates["process"].append(n / wall * 60)
                    print(f"round {r}: process {wall:6.1f} s")
                got = _trials(out)
                assert len(got) == n, f"{backend}: {len(got)} of {n} trials"
                ref = ref or got
                bad = sorted(k for k in ref if got.get(k) != ref[k])
                same = same and not bad
                if bad:  # e.g. the code changed on disk between the two runs
                    print(f"  {backend}: trial JSON differs from the first run in {bad}")
    best = {k: max(v) for k, v in rates.items()}
    print(f"\n{a.scenario}, {n} trials ({a.trials} fields × {list(methods)}), "
          f"{a.workers} workers; best of {a.rounds} round(s); trial JSON "
          f"{'identical' if same else 'NOT identical'}\n")  # fmt: skip
    print("| backend | trials/min | vs process pool |")
    print("| --- | --- | --- |")
    for k, v in best.items():
        print(f"| {k} | {v:.1f} | {v / best['process']:.2f} |")


if __name__ == "__main__":
    main()
