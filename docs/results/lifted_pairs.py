"""Wheel pairs the load estimate reads as lifted while they touch (tuning seeds only).

Runs belly-random without belly sensors (onboard knowledge, automatic planning) on
tuning seeds 0..N-1 and, from the twin's contacts (evaluation only), reports:

* the measured traction torque of each active wheel pair (left + right) in shape
  shift, for pairs that truly touch the terrain and pairs in the air (quantiles, and
  the share above ``--torque``, 0.05 N·m: 1 N of traction at the 50 mm wheel);
* at every stuck alarm, true or false against the labels: the estimated belly share,
  and the pairs the estimate marked lifted that truly touched, with their torque.

``--lift-per-wheel`` runs with ``[loads] lift_per_wheel = true`` (0.13's option) and
prints the number of true and false alarms at the end.

Run: ``python docs/results/lifted_pairs.py [--seeds 12] [--workers 2] [--torque 0.05]
[--lift-per-wheel]``
"""

from __future__ import annotations

import numpy as np
from _runs import arguments, pooled, seeded_field


class _Pairs:
    """Observer: per shape-shift period each pair's torque and true contact; the loads."""

    def __init__(self) -> None:
        self.air: list[float] = []
        self.touch: list[float] = []
        self.rows: dict[int, tuple] = {}
        self._twin = None

    def start(self, robot, controller, reading) -> None:  # type: ignore[no-untyped-def]
        self._twin = robot

    def close(self, error: str | None) -> None: ...

    def record(self, k, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        b = getattr(driver, "belief", None)
        if b is None or b.loads is None or cmd.mode.name != "SHAPE_SHIFT":
            return
        wheel, _ = self._twin.contact_masks()
        touch = wheel[1:].any(axis=1)
        trq = np.asarray(reading.wheel_torques).reshape(-1, 2).sum(axis=1)
        self.air.extend(np.abs(trq[~touch]).tolist())
        self.touch.extend(np.abs(trq[touch]).tolist())
        L = b.loads
        share = L.belly_share
        missed = [
            (j + 1, float(trq[j])) for j in range(len(trq)) if touch[j] and not L.grounded[j + 1]
        ]
        self.rows[k] = (share, missed)


def run(job: tuple[int, bool]) -> dict:
    from dataclasses import replace

    from snakeshape.experiments.runner import run_scenario
    from snakeshape.observers.stuck_labels import StuckEvaluation

    seed, per_wheel = job
    sc = seeded_field("belly-random", seed, False)
    sc = replace(sc, loads=replace(sc.loads, lift_per_wheel=per_wheel))
    obs, ev = _Pairs(), StuckEvaluation(sc.period)
    run_scenario(sc, None, video=False, method="auto", extra_observers=(obs, ev))
    alarms = []
    for t, true in ev.alarms:
        ks = [k for k in range(int(round(t / sc.period)) - 2, int(round(t / sc.period)) + 1)
              if k in obs.rows]  # fmt: skip
        if ks:
            share, missed = obs.rows[ks[-1]]
            alarms.append((seed, t, true, share, missed))
    return {"air": obs.air, "touch": obs.touch, "alarms": alarms}


def main() -> None:
    ap = arguments(__doc__, seeds=12)
    ap.add_argument("--torque", type=float, default=0.05)
    ap.add_argument("--lift-per-wheel", action="store_true")
    a = ap.parse_args()
    runs = pooled(run, [(k, a.lift_per_wheel) for k in range(a.seeds)], a.workers)
    thr = a.torque
    print(f"belly-random, no belly sensors, tuning seeds 0-{a.seeds - 1}, automatic planning")
    for name in ("touch", "air"):
        x = np.concatenate([np.asarray(r[name]) for r in runs])
        q = np.quantile(x, [0.5, 0.9, 0.99])
        print(f"pairs {name:5s} {len(x):6d} periods: |torque| median {q[0]:.3f}, 90 % {q[1]:.3f}, "
              f"99 % {q[2]:.3f} N·m; above {thr:.3f} N·m: {np.mean(x > thr):.1%}")  # fmt: skip
    print("alarms (seed, t, true, estimated belly share, touching pairs read as lifted: torque):")
    for r in runs:
        for seed, t, true, share, missed in r["alarms"]:
            pairs = ", ".join(f"{j}: {v:+.2f}" for j, v in missed) or "-"
            print(f"  {seed:3d} {t:5.1f}s {'true ' if true else 'false'} {share:4.2f}  {pairs}")
    flags = [true for r in runs for _, _, true, _, _ in r["alarms"]]
    print(f"alarms: {sum(flags)} true, {len(flags) - sum(flags)} false")


if __name__ == "__main__":
    main()
