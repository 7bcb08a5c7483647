"""How far a stuck robot truly moved while the travel odometry counted was taken back
(tuning seeds only).

Runs belly-random and belly-double-random on tuning seeds 0-29 (the scenarios'
defaults: onboard knowledge, automatic planning, belly sensors on) and records every
time the field supervisor took back travel at a stuck report
(``OnboardKnowledge.undo_travel``): the distance undone and the head's true
displacement over the same span. ``snakeshape.knowledge.onboard.UNDO_SIGMA_FRACTION``
(the σ added per metre undone) is checked against these figures.

Run: ``python docs/results/undo_spin.py [--seeds 30] [--workers 2]``
"""

from __future__ import annotations

import numpy as np
from _runs import arguments, pooled


def spans(job: tuple[str, int]) -> list[tuple[float, float]]:
    """(distance undone, true head displacement along it) per undo [m]."""
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario
    from snakeshape.knowledge.onboard import OnboardKnowledge

    calls: list[tuple[float, float, np.ndarray]] = []
    undo = OnboardKnowledge.undo_travel

    def record(self: OnboardKnowledge, since: float) -> np.ndarray:
        d = undo(self, since)
        calls.append((float(since), float(self._poses[-1].time), d.copy()))
        return d

    OnboardKnowledge.undo_travel = record  # type: ignore[method-assign]
    try:
        name, seed = job
        log = run_scenario(field_scenario(load_scenario(name), seed), None, video=False).log
    finally:
        OnboardKnowledge.undo_travel = undo  # type: ignore[method-assign]
    t, hx, hy = log.column("t"), log.column("head_x"), log.column("head_y")
    out = []
    for since, now, d in calls:
        dist = float(np.hypot(d[0], d[1]))
        if dist <= 0.0:
            continue
        i, j = (int(np.argmin(np.abs(t - x))) for x in (since, now))
        u = -d[:2] / dist  # the direction the odometry had counted travel in
        true = float((hx[j] - hx[i]) * u[0] + (hy[j] - hy[i]) * u[1])
        out.append((dist, true))
    return out


def main() -> None:
    a = arguments(__doc__).parse_args()
    jobs = [(name, s) for name in ("belly-random", "belly-double-random") for s in range(a.seeds)]
    found = [p for ps in pooled(spans, jobs, a.workers) for p in ps]
    if not found:
        print("no travel was undone")
        return
    d = np.array([p[0] for p in found])
    true = np.array([p[1] for p in found])
    print(f"{len(found)} undos on seeds 0-{a.seeds - 1}: {d.sum():.2f} m undone in all")
    print(f"undone per report: median {np.median(d):.3f} m, max {d.max():.3f} m")
    print(f"true displacement along it: median {np.median(true):+.3f} m, "
          f"RMS {np.sqrt(np.mean(true**2)):.3f} m")  # fmt: skip
    r = true / d
    print(f"true / undone: median {np.median(r):+.2f}, RMS {np.sqrt(np.mean(r**2)):.2f}, "
          f"90th percentile {np.quantile(r, 0.9):+.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
