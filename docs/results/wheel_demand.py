"""How fast did the wheel rule ask the wheels to turn? Wheel commands against the
wheel speed limit (tuning seeds only).

Runs a field family (automatic planning, onboard knowledge) on tuning seeds 0..N-1
with the robot's ``wheel_speed_limit`` raised to ``--limit-off`` (default 100 rad/s:
the rule is never slowed, as before the limit existed) and reads the commanded wheel
speeds from each run's log. Printed: in how many runs, and in how many periods of
shape shift and of local control, some wheel command exceeded the default limit of
``RobotParams`` (10 rad/s), the largest command, and the outcomes. A velocity-mode
servo refuses a goal above its Velocity Limit, and the hardware robot stops the run.

Run: ``python docs/results/wheel_demand.py [--family belly-double-random]
[--belly-sensors on] [--seeds 50] [--workers 2]`` (50 seeds of belly-double-random:
about 6 min on two cores). ``--ideal`` prints instead what the planner's candidates
ask on the kinematic model (a straight body, measured equal to commanded, no physics;
a few seconds).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from _runs import field_arguments, field_jobs, pooled, seeded_field

from snakeshape.kinematics.robot import RobotParams

DEFAULT_LIMIT = RobotParams().wheel_speed_limit
LIMIT_OFF = 100.0


def run(job: tuple[str, bool, int]) -> tuple[int, str, int, int, float]:
    from snakeshape.experiments.runner import run_scenario

    family, belly, seed = job
    sc = seeded_field(family, seed, belly)
    sc = replace(sc, robot=replace(sc.robot, wheel_speed_limit=LIMIT_OFF))
    r = run_scenario(sc, None, video=False, method="auto", knowledge="onboard")
    n = sc.robot.n_wheels
    w = np.column_stack([r.log.column(f"wheel_cmd{j}{s}") for j in range(1, n + 1) for s in "lr"])
    peak = np.max(np.abs(w), axis=1)
    over = peak > DEFAULT_LIMIT
    local = np.asarray(r.log.modes) == 1.0
    return (seed, str(r.metrics.outcome), int(np.sum(over & ~local)),
            int(np.sum(over & local)), float(peak.max(initial=0.0)))  # fmt: skip


def ideal() -> None:
    """Peak wheel command of the planner's candidates for a stuck point in the middle of
    a straight body, each run on the kinematic model (measured equal to commanded)."""
    from snakeshape.autonomy.planner import PlannerSettings, plan_recovery
    from snakeshape.autonomy.stuck import StuckPoint
    from snakeshape.control.controller import SnakeController

    r = RobotParams(wheel_speed_limit=LIMIT_OFF)
    point = StuckPoint(4, 5, (9,), 20.0)
    print("kinematic model, straight start, stuck at wheels 4-5: every candidate")
    print("T [s]  candidates  peak wheel command [rad/s] (largest, median)")
    for T in (5.0, 7.5, 10.0):
        ps = PlannerSettings()
        ps = replace(ps, base=replace(ps.base, T=T))
        peaks = []
        for plan in plan_recovery(r, np.zeros(r.n_joints), [point], ps):
            c = SnakeController(r)
            plan.start(c)
            peak = 0.0
            for _ in range(int(round(1.5 * T / c.dt))):
                peak = max(peak, float(np.max(np.abs(c.step(c.psi_cmd).wheel_speeds))))
            peaks.append(peak)
        print(f"{T:5.1f}  {len(peaks):10d}  {max(peaks):6.2f}  {np.median(peaks):6.2f}")


def main() -> None:
    a = field_arguments(__doc__, seeds=50, family="belly-double-random")
    a.set_defaults(belly_sensors="on")
    a.add_argument("--ideal", action="store_true", help="the candidates on the kinematic model")
    ns = a.parse_args()
    if ns.ideal:
        ideal()
        return
    rows = pooled(run, field_jobs(ns), ns.workers)
    hit = [r for r in rows if r[2] + r[3] > 0]
    print(f"{ns.family} (belly sensors {ns.belly_sensors}), tuning seeds 0-{ns.seeds - 1}, "
          f"automatic planning, wheel_speed_limit raised to {LIMIT_OFF:g} rad/s:")  # fmt: skip
    print(f"runs with a wheel command above {DEFAULT_LIMIT:g} rad/s: {len(hit)}/{len(rows)}")
    print(
        f"periods above it: shape shift {sum(r[2] for r in rows)}, "
        f"local control {sum(r[3] for r in rows)}"
    )
    if hit:
        print(
            f"largest command: {max(r[4] for r in rows):.1f} rad/s; median over those "
            f"runs {np.median([r[4] for r in hit]):.1f} rad/s"
        )
    print(
        "crossed:",
        sum(r[1] == "crossed" for r in rows),
        "of",
        len(rows),
        "; of the runs above the limit:",
        sum(r[1] == "crossed" for r in hit),
        "of",
        len(hit),
    )
    for r in rows:
        print(
            f"  seed {r[0]:3d}  {r[1]:8s}  over: shape shift {r[2]:4d}, local {r[3]:4d}  "
            f"peak {r[4]:5.1f} rad/s"
        )


if __name__ == "__main__":
    main()
