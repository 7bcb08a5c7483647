"""Side-by-side timing helper: interleaved repeats, median per call."""

from __future__ import annotations

import time
from collections.abc import Callable


def per_call_us(fns: dict[str, Callable[[], object]], number: int = 200, repeat: int = 15):
    """Median µs per call for each function, timed in interleaved rounds."""
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():
        for _ in range(10):
            f()
    for _ in range(repeat):
        for name, f in fns.items():
            t0 = time.perf_counter()
            for _ in range(number):
                f()
            samples[name].append((time.perf_counter() - t0) / number * 1e6)
    return {k: sorted(v)[len(v) // 2] for k, v in samples.items()}


def environment_line() -> str:
    """The control backend and versions the timings were measured with."""
    from snakeshape.results import environment

    return ", ".join(f"{k} {v}" for k, v in environment().items())


def report(title: str, results: dict[str, float], baseline: str) -> None:
    print(f"environment: {environment_line()}")
    print(title)
    base = results[baseline]
    for name, us in results.items():
        print(f"  {name:<40s} {us:9.1f} µs   ×{base / us:6.2f} vs {baseline}")
