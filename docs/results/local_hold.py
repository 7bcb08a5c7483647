"""How far the head truly moves during local body shape control (tuning seeds only).

Runs belly-random and belly-double-random on tuning seeds 0-29 (the scenarios'
defaults: onboard knowledge, automatic planning) and measures, over every local
phase, the head's true displacement from the period before the switch to the
phase's end. The onboard knowledge source's σ for a local hold
(``snakeshape.knowledge.onboard.LOCAL_HOLD_SIGMA``) comes from these figures.

Run: ``python docs/results/local_hold.py [--seeds 30] [--workers 2]``
"""

from __future__ import annotations

import numpy as np
from _runs import arguments, pooled


def phases(job: tuple[str, int]) -> list[tuple[float, float]]:
    """(x displacement, planar displacement) at the end of each local phase [m]."""
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    name, seed = job
    log = run_scenario(field_scenario(load_scenario(name), seed), None, video=False).log
    mode, hx, hy = log.column("mode"), log.column("head_x"), log.column("head_y")
    out, i, n = [], 0, len(mode)
    while i < n:
        if mode[i] != 1.0:  # not local control
            i += 1
            continue
        j = i
        while j < n and mode[j] == 1.0:
            j += 1
        a = max(i - 1, 0)
        dx, dy = hx[j - 1] - hx[a], hy[j - 1] - hy[a]
        out.append((float(dx), float(np.hypot(dx, dy))))
        i = j
    return out


def main() -> None:
    a = arguments(__doc__).parse_args()
    jobs = [(name, s) for name in ("belly-random", "belly-double-random") for s in range(a.seeds)]
    found = [p for ps in pooled(phases, jobs, a.workers) for p in ps]
    dx = np.array([p[0] for p in found])
    d = np.array([p[1] for p in found])
    print(f"{len(found)} local phases on seeds 0-{a.seeds - 1}")
    print(f"along x: RMS {np.sqrt(np.mean(dx**2)):.3f} m, mean {dx.mean():+.3f} m")
    print(f"in the plane: RMS {np.sqrt(np.mean(d**2)):.3f} m, median {np.median(d):.3f} m, "
          f"90th percentile {np.quantile(d, 0.9):.3f} m, max {d.max():.3f} m")  # fmt: skip


if __name__ == "__main__":
    main()
