"""How well the load estimate's lift test knows which wheel pairs touch (tuning seeds only).

Runs a field family without belly sensors (onboard knowledge, automatic planning) on
tuning seeds 0..N-1; every 4th shape-shift period, for each active wheel pair, it
compares the twin's contacts (evaluation only) with what the robot believes:

* the default lift test's verdict (``LoadEstimate.grounded``): touching pairs read as
  grounded, and pairs in the air read as grounded;
* the clearance of each wheel's lowest point over the believed height map under it
  (the lower of the pair's two wheels, where the map knows the ground): its quantiles
  for touching pairs and for pairs in the air, and the share within the lift
  tolerance (6 mm) and within 15 mm.

A test that reads the map can only be as good as the believed map under the wheels:
the spread of the touching pairs' clearance is that error (the pose estimate's and
the map's together).

Run: ``python docs/results/wheel_clearance.py [--family valley-field] [--seeds 6]
[--workers 2]`` (6 seeds of valley-field: about 1 min on two cores).
"""

from __future__ import annotations

import numpy as np
from _runs import field_arguments, pooled, seeded_field


class _Clearance:
    """Observer: (touches, lowest-point clearance or NaN, read as grounded) per pair."""

    def __init__(self, robot) -> None:  # type: ignore[no-untyped-def]
        self.robot = robot
        self.rows: list[tuple[float, float, float]] = []

    def start(self, robot, controller, reading) -> None:  # type: ignore[no-untyped-def]
        self._twin = robot

    def close(self, error: str | None) -> None: ...

    def record(self, k, reading, cmd, head, driver) -> None:  # type: ignore[no-untyped-def]
        from snakeshape.kinematics.robot import wheel_ground_points

        b = getattr(driver, "belief", None)
        if k % 4 or b is None or b.loads is None or b.ground is None:
            return
        if cmd.mode.name != "SHAPE_SHIFT":
            return
        touch = self._twin.contact_masks()[0][1:].any(axis=1)
        low = wheel_ground_points(self.robot, b.body)[1:]  # (n, 2, 3) left, right
        clear = low[..., 2] - np.asarray(b.ground.heights(low[..., 0], low[..., 1]), dtype=float)
        grounded = np.asarray(b.loads.grounded[1:], dtype=bool)
        for j in range(len(touch)):
            c = clear[j][np.isfinite(clear[j])]
            self.rows.append((float(touch[j]), float(c.min()) if c.size else np.nan,
                              float(grounded[j])))  # fmt: skip


def run(job: tuple[str, bool, int]) -> list[tuple[float, float, float]]:
    from snakeshape.experiments.runner import run_scenario

    family, belly, seed = job
    sc = seeded_field(family, seed, belly)
    obs = _Clearance(sc.robot)
    run_scenario(sc, None, video=False, method="auto", knowledge="onboard",
                 extra_observers=(obs,))  # fmt: skip
    return obs.rows


def main() -> None:
    a = field_arguments(__doc__, seeds=6, family="valley-field").parse_args()
    jobs = [(a.family, False, s) for s in range(a.seeds)]
    r = np.array([x for rs in pooled(run, jobs, a.workers) for x in rs], dtype=float)
    touch = r[:, 0] == 1.0
    print(f"{a.family}, no belly sensors, tuning seeds 0-{a.seeds - 1}, automatic planning: "
          f"{len(r)} pair-periods, {int(touch.sum())} touching")  # fmt: skip
    print(f"  default lift test: touching pairs read as grounded {r[touch, 2].mean():.1%}, "
          f"pairs in the air read as grounded {r[~touch, 2].mean():.1%}")  # fmt: skip
    known = np.isfinite(r[:, 1])
    print(f"  the map knows the ground under a wheel in {known.mean():.0%} of pair-periods")
    for name, sel in (("touching", touch & known), ("in the air", ~touch & known)):
        c = r[sel, 1] * 1e3
        q = np.quantile(c, [0.1, 0.5, 0.9])
        print(f"  {name:10s} lowest-point clearance over the map: 10 % {q[0]:4.0f}, median "
              f"{q[1]:4.0f}, 90 % {q[2]:4.0f} mm; within 6 mm {np.mean(c <= 6):.0%}, within "
              f"15 mm {np.mean(c <= 15):.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
