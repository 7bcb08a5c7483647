"""What delays the stop at the goal: the believed tail against the true tail (tuning seeds only).

Runs a field family (default belly-double-random, automatic planning, the scenario's
defaults) on tuning seeds 0..N-1 and, at the period the true tail first passes the
goal, compares the believed tail (FK of the measured joints at the estimated head
pose) with the true one: the error ``e``, the estimate's position σ and the distance
the robot believes it drove ``d``. The stop needs ``believed tail > goal +
goal_allowance·d + 2σ``; printed: outcomes, the quantiles of ``(e - 2σ)/d``, how
``e`` compares with σ (is the estimate's σ calibrated?) and, for each allowance
fraction, the share of crossings it covers. ``--trace SEED``: one run
second by second (true and believed head x, the estimated belly share, the wheels'
traction ratio and the statics' residual that the stuck detector reads).

Run: ``python docs/results/stop_margin.py [--family belly-double-random] [--seeds 50]
[--workers 2] [--trace SEED]``
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
from _runs import Recorder, arguments, pooled


class _Belief(Recorder):
    """Observer: per period the believed tail x, σ, the believed distance and loads."""

    def record(self, k: int, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        from snakeshape.kinematics.robot import forward_kinematics

        b = getattr(driver, "belief", None)
        if b is None:
            return
        lim = driver.robot.joint_limits
        q = np.clip(reading.joint_angles, -lim, lim)
        tail = forward_kinematics(driver.robot, q, b.pose.position, b.pose.rotation).points[-1]
        L = b.loads
        share = tr = res = math.nan
        if L is not None:
            share = L.belly_share
            tr, res = float(L.traction_ratio), float(L.residual)
        self.rows[k] = (float(tail[0]), float(b.pose.position_sigma[0]),
                        float(driver.travel.distance), float(b.pose.position[0]),
                        share, tr, res)  # fmt: skip


def run(job: tuple[str, int]) -> dict:
    from snakeshape.experiments.runner import autonomy_for, mission_goal_x, run_scenario
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    family, seed = job
    sc = field_scenario(load_scenario(family), seed)
    goal = mission_goal_x(sc, autonomy_for(sc, "auto"))
    obs = _Belief()
    r = run_scenario(sc, None, video=False, method="auto", extra_observers=(obs,))
    t, tail, hx = (r.log.column(c) for c in ("t", "tail_x", "head_x"))
    ks = sorted(obs.rows)
    n = min(len(t), len(ks))
    row = np.array([obs.rows[k] for k in ks[-n:]])
    t, tail, hx = t[-n:], tail[-n:], hx[-n:]
    m = r.metrics
    out = {"seed": seed, "outcome": m.outcome.value,
           "cause": m.failure_cause.value if m.failure_cause else "", "trace": []}  # fmt: skip
    past = np.flatnonzero(tail > goal)
    if len(past):
        i = past[0]
        out.update(e=float(row[i, 0] - tail[i]), sigma=float(row[i, 1]), d=float(row[i, 2]))
    step = max(1, int(round(1.0 / sc.period)))
    out["trace"] = [(float(t[i]), float(hx[i]), *map(float, row[i, 3:])) for i in range(0, n, step)]
    return out


def main() -> None:
    ap = arguments(__doc__, seeds=50)
    ap.add_argument("--family", default="belly-double-random")
    ap.add_argument("--trace", type=int, default=None)
    a = ap.parse_args()
    if a.trace is not None:
        r = run((a.family, a.trace))
        print(f"{a.family} seed {a.trace}: {r['outcome']} {r['cause']}")
        print("   t   true x  believed x  belly share  traction  residual")
        for t, x, ex, share, tr, res in r["trace"]:
            print(f"{t:5.1f}  {x:+.3f}  {ex:+.3f}      {share:5.2f}      {tr:5.2f}   {res:6.2f}")
        return
    runs = pooled(run, [(a.family, s) for s in range(a.seeds)], a.workers)
    print(f"{a.family}, tuning seeds 0-{a.seeds - 1}, automatic planning:")
    print(f"crossed {sum(r['outcome'] == 'crossed' for r in runs)}/{len(runs)};",
          dict(Counter(r["cause"] for r in runs if r["cause"])))  # fmt: skip
    f = np.sort([(r["e"] - 2 * r["sigma"]) / max(r["d"], 1e-3) for r in runs if "e" in r])
    if not len(f):
        return
    q = {p: float(np.quantile(f, p / 100)) for p in (50, 90, 95)}
    print(f"{len(f)} runs whose true tail crossed: (e - 2σ)/d median {q[50]:+.3f}, "
          f"90th percentile {q[90]:+.3f}, 95th {q[95]:+.3f}, max {f[-1]:+.3f}")  # fmt: skip
    two = np.array([2 * r["sigma"] for r in runs if "e" in r])
    d = np.array([r["d"] for r in runs if "e" in r])
    print(f"at the crossing: 2σ median {np.median(two):.3f} m (10-90 %: "
          f"{np.quantile(two, 0.1):.3f}-{np.quantile(two, 0.9):.3f}), believed distance "
          f"median {np.median(d):.2f} m")  # fmt: skip
    z = np.array([r["e"] / max(r["sigma"], 1e-9) for r in runs if "e" in r])
    print(f"e/σ at the crossing: median {np.median(z):+.2f}, RMS {np.sqrt(np.mean(z**2)):.2f}, "
          f"|e| ≤ 2σ in {np.mean(np.abs(z) <= 2):.0%}, e > 2σ in {np.mean(z > 2):.0%}")  # fmt: skip
    for frac in (0.0, 0.025, 0.05, 0.075, 0.1):
        print(f"goal_allowance {frac}: covers {np.mean(f <= frac):.0%} of them")


if __name__ == "__main__":
    main()
