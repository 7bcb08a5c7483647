"""What the stuck detector's window held at each alarm, true or false (tuning seeds only).

Runs a field family (automatic planning, onboard knowledge) on tuning seeds 0..N-1 and,
at every stuck alarm, reads the high-centring test's window (the last ``share_window``
of estimated loads): the median belly share, its lowest value, the median traction
ratio (the slip gate), the median statics residual (the fit gate), the progress ratio
of the report and how many stuck points it named. Each alarm is judged against the
ground-truth labels (``observers.stuck_labels``; evaluation only), and the twin's belly
force at the alarm says whether anything pressed on the belly at all. Printed: the
features' quantiles for true and for false alarms, and how many of each a stricter slip
gate (traction ratio) or fit gate (statics residual) would have let through at that
moment (a static count: in a closed loop a stricter gate also changes what happens
next); ``--list`` prints every false alarm.

Run: ``python docs/results/alarm_features.py [--family belly-random] [--belly-sensors
off] [--seeds 50] [--workers 2] [--gates 0.5,0.6,0.7] [--fit-gates 3,2,1.5] [--list]``
(50 seeds of belly-random: about 2 min on two cores; 20 of valley-field: about 4 min).
"""

from __future__ import annotations

import numpy as np
from _runs import field_arguments, field_jobs, pooled, seeded_field

FEATURES = ("share", "share_min", "slip", "residual", "progress", "points")


def _window(d) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """The high-centring test's window of a detector (before the supervisor resets it)."""
    share = d._share[np.isfinite(d._share)]
    return {
        "share": float(np.median(share)) if share.size else np.nan,
        "share_min": float(np.min(share)) if share.size else np.nan,
        "slip": float(np.median(d._slip)),
        "residual": float(np.median(d._res)),
    }


class _Alarms:
    """Observer: the labels (a private StuckEvaluation) and, at each new stuck event,
    the window the detector held when it reported."""

    def __init__(self, period: float) -> None:
        from snakeshape.observers.stuck_labels import StuckEvaluation

        self.labels = StuckEvaluation(period)
        self.rows: list[dict[str, float]] = []
        self._n = 0

    def start(self, robot, controller, reading) -> None:  # type: ignore[no-untyped-def]
        self.labels.start(robot, controller, reading)
        self._twin = robot

    def close(self, error: str | None) -> None: ...

    def record(self, k, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        self.labels.record(k, reading, cmd, head, driver)
        events = driver.events
        for e in events[self._n :]:
            snap = getattr(driver.detector, "snapshot", None)
            if e.kind.value != "stuck" or snap is None:
                continue
            rep = driver.episodes[-1].report
            belly = float(np.sum(self._twin.true_belly_forces()))
            free = float(belly <= self.labels.label_force)
            self.rows.append({"t": e.t, **snap, "progress": float(rep.progress_ratio),
                              "points": float(len(rep.points)), "belly_free": free})  # fmt: skip
        self._n = len(events)


def run(job: tuple[str, bool, int]) -> list[dict[str, float]]:
    import snakeshape.autonomy.stuck as stuck
    from snakeshape.experiments.runner import run_scenario

    real = stuck.StuckDetector.update

    def update(self, *a, **k):  # type: ignore[no-untyped-def]
        rep = real(self, *a, **k)
        if rep is not None:
            self.snapshot = _window(self)
        return rep

    stuck.StuckDetector.update = update
    family, belly, seed = job
    sc = seeded_field(family, seed, belly)
    obs = _Alarms(sc.period)
    run_scenario(sc, None, video=False, method="auto", knowledge="onboard",
                 extra_observers=(obs,))  # fmt: skip
    truth = {round(t, 3): ok for t, ok in obs.labels.alarms}
    for r in obs.rows:
        r["true"] = float(truth.get(round(r["t"], 3), False))
        r["seed"] = float(seed)
    return obs.rows


def main() -> None:
    ap = field_arguments(__doc__, seeds=50)
    ap.add_argument("--gates", default="0.5,0.6,0.7", help="slip gates to count against")
    ap.add_argument("--fit-gates", default="3.0,2.0,1.5", help="fit gates to count against")
    ap.add_argument("--list", action="store_true", help="print every false alarm")
    a = ap.parse_args()
    rows = [r for rs in pooled(run, field_jobs(a), a.workers) for r in rs]
    print(f"{a.family} (belly sensors {a.belly_sensors}), tuning seeds 0-{a.seeds - 1}, "
          f"automatic planning: {len(rows)} alarms")  # fmt: skip
    for name, ok in (("true", 1.0), ("false", 0.0)):
        sel = [r for r in rows if r["true"] == ok]
        free = int(sum(r["belly_free"] for r in sel))
        print(f"  {name} alarms: {len(sel)} ({free} with nothing pressing on the belly)")
        for f in FEATURES:
            v = np.array([r[f] for r in sel], dtype=float)
            if v.size:
                q = np.nanquantile(v, [0.1, 0.5, 0.9])
                print(f"    {f:10s} 10 % {q[0]:6.2f}   median {q[1]:6.2f}   90 % {q[2]:6.2f}")
    for g in (float(x) for x in a.gates.split(",")):
        t = sum(r["slip"] >= g for r in rows if r["true"] == 1.0)
        f = sum(r["slip"] >= g for r in rows if r["true"] == 0.0)
        print(f"  slip gate {g:.2f}: {t} true and {f} false alarms pass")
    for g in (float(x) for x in a.fit_gates.split(",")):
        t = sum(r["residual"] <= g for r in rows if r["true"] == 1.0)
        f = sum(r["residual"] <= g for r in rows if r["true"] == 0.0)
        print(f"  fit gate {g:.2f}: {t} true and {f} false alarms pass")
    if a.list:
        print("  false alarms (seed, time [s], belly free, window features):")
        for r in rows:
            if r["true"] == 0.0:
                f = "  ".join(f"{k} {r[k]:.2f}" for k in FEATURES)
                print(f"    {int(r['seed']):3d} {r['t']:6.2f}  {int(r['belly_free'])}  {f}")


if __name__ == "__main__":
    main()
