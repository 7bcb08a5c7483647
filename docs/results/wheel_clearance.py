"""How well the load estimate's lift test knows which wheel pairs touch (tuning seeds only).

Runs a field family without belly sensors (onboard knowledge, automatic planning) on
tuning seeds 0..N-1; every 4th shape-shift period, for each active wheel pair, it
compares the twin's contacts (evaluation only) with what the robot believes:

* the default lift test's verdict (``LoadEstimate.grounded``): touching pairs read as
  grounded, and pairs in the air read as grounded;
* the clearance of each wheel over the believed height map (the lower of the pair's
  two wheels, where the map knows the ground), measured two ways: from the wheel's
  lowest point to the map under it, and over the wheel's footprint (the wheel circle
  against the map at 9 points within ±r along the rolling direction, the least gap);
  for each, its quantiles for touching pairs and for pairs in the air, and the share
  within the lift tolerance (6 mm) and within 15 mm.

A test that reads the map can only be as good as the believed map under the wheels:
the spread of the touching pairs' clearance is that error (the pose estimate's and
the map's together).

``--trace SEED:T0:T1`` instead runs that one seed and prints, every 0.1 s from T0 to
T1 s (the run's time), the active pairs (1..n) that truly touch and those the lift
test reads as grounded, the estimated belly share and the estimated
load on each link [N] (belly-random seed 11 from 3 to 4.6 s: pair 3 stands on the
obstacle, is read as lifted, and links 6-7 take the load).

Run: ``python docs/results/wheel_clearance.py [--family valley-field] [--seeds 6]
[--workers 2] [--trace SEED:T0:T1]`` (6 seeds of valley-field: about 1 min on two cores).
"""

from __future__ import annotations

import numpy as np
from _runs import field_arguments, pooled, seeded_field

_FOOTPRINT = np.linspace(-1.0, 1.0, 9)  # offsets along the rolling direction, in radii


class _Clearance:
    """Observer: (touches, lowest-point clearance, footprint clearance, read as
    grounded) per pair; NaN where the map knows nothing there."""

    def __init__(self, robot, trace: tuple[float, float] | None = None) -> None:  # type: ignore[no-untyped-def]
        self.robot = robot
        self.trace = trace
        self.rows: list[tuple[float, float, float, float]] = []

    def start(self, robot, controller, reading) -> None:  # type: ignore[no-untyped-def]
        self._twin = robot

    def close(self, error: str | None) -> None: ...

    def record(self, k, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        b = getattr(driver, "belief", None)
        if k % 2 or b is None or b.loads is None:
            return
        touch = self._twin.contact_masks()[0][1:].any(axis=1)
        if self.trace is not None:
            t = k * driver.period
            if self.trace[0] <= t <= self.trace[1]:
                L = b.loads
                links = np.round(L.belly).astype(int)
                print(f"{t:6.2f} s  touch {''.join('1' if x else '0' for x in touch)}  "
                      f"grounded {''.join('1' if x else '0' for x in L.grounded[1:])}  "
                      f"share {L.belly_share:.2f}  links {links}")  # fmt: skip
            return
        if k % 4 or b.ground is None or cmd.mode.name != "SHAPE_SHIFT":
            return
        low, foot = self._clearances(b)
        grounded = np.asarray(b.loads.grounded[1:], dtype=bool)
        for j in range(len(touch)):
            self.rows.append((float(touch[j]), _least(low[j]), _least(foot[j]),
                              float(grounded[j])))  # fmt: skip

    def _clearances(self, b) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
        """(n, 2) lowest-point and footprint clearances of the active pairs' wheels."""
        from snakeshape.kinematics.robot import wheel_disc_centres, wheel_ground_points

        r = self.robot.wheel_radius
        low = wheel_ground_points(self.robot, b.body)[1:]  # (n, 2, 3) left, right
        low_c = low[..., 2] - np.asarray(b.ground.heights(low[..., 0], low[..., 1]), dtype=float)
        centre = wheel_disc_centres(self.robot, b.body).reshape(-1, 2, 3)[1:]
        n = len(centre)
        roll = b.body.link_rotations[2 * np.arange(1, n + 1) - 1][:, :, 0].copy()
        roll[:, 2] = 0.0  # pair j rolls along link 2j's x, horizontal
        roll /= np.maximum(np.linalg.norm(roll, axis=1), 1e-9)[:, None]
        foot = np.full((n, 2), np.inf)
        for u in _FOOTPRINT * r:
            p = centre + u * roll[:, None, :]
            h = np.asarray(b.ground.heights(p[..., 0], p[..., 1]), dtype=float)
            foot = np.fmin(foot, centre[..., 2] - np.sqrt(r * r - u * u) - h)
        foot[~np.isfinite(foot)] = np.nan
        return low_c, foot


def _least(c: np.ndarray) -> float:
    c = c[np.isfinite(c)]
    return float(c.min()) if c.size else np.nan


def run(job: tuple[str, int, tuple[float, float] | None]) -> list[tuple[float, ...]]:
    from snakeshape.experiments.runner import run_scenario

    family, seed, trace = job
    sc = seeded_field(family, seed, False)
    obs = _Clearance(sc.robot, trace)
    run_scenario(sc, None, video=False, method="auto", knowledge="onboard",
                 extra_observers=(obs,))  # fmt: skip
    return obs.rows


def main() -> None:
    ap = field_arguments(__doc__, seeds=6, family="valley-field")
    ap.add_argument("--trace", help="SEED:T0:T1, one seed's lift test over time")
    a = ap.parse_args()
    if a.trace:
        seed, t0, t1 = a.trace.split(":")
        print(f"{a.family}, seed {seed}, no belly sensors, automatic planning")
        run((a.family, int(seed), (float(t0), float(t1))))
        return
    jobs = [(a.family, s, None) for s in range(a.seeds)]
    r = np.array([x for rs in pooled(run, jobs, a.workers) for x in rs], dtype=float)
    touch = r[:, 0] == 1.0
    print(f"{a.family}, no belly sensors, tuning seeds 0-{a.seeds - 1}, automatic planning: "
          f"{len(r)} pair-periods, {int(touch.sum())} touching")  # fmt: skip
    print(f"  default lift test: touching pairs read as grounded {r[touch, 3].mean():.1%}, "
          f"pairs in the air read as grounded {r[~touch, 3].mean():.1%}")  # fmt: skip
    for col, test in ((1, "lowest point"), (2, "footprint")):
        known = np.isfinite(r[:, col])
        print(f"  {test}: the map knows the ground under a wheel in {known.mean():.0%} "
              "of pair-periods")  # fmt: skip
        for name, sel in (("touching", touch & known), ("in the air", ~touch & known)):
            c = r[sel, col] * 1e3
            q = np.quantile(c, [0.1, 0.5, 0.9])
            print(f"    {name:10s} clearance over the map: 10 % {q[0]:4.0f}, median "
                  f"{q[1]:4.0f}, 90 % {q[2]:4.0f} mm; within 6 mm {np.mean(c <= 6):.0%}, "
                  f"within 15 mm {np.mean(c <= 15):.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
