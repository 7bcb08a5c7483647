"""The field operator's steering: does the head bob, does the lane wander, what does it cost?

Default: runs the scenario ``flat-field`` (the field supervisor on a flat floor until
its tail passes the goal, about 38 s; automatic method, onboard knowledge, the robot's
sensors) once per operator variant and sensor seed:

* ``default``: pursuit on the measured pitch, lanes compared with no tolerance
  (as in 0.10);
* ``lane tolerance``: ``lane_tolerance = 0.02``;
* ``predictor + lane tolerance``: also the pitch predictor (``pitch_delay_links = 1``).

and prints, over the periods after ``--after`` seconds (default 8: calibration and
start-up), a row per run: the largest true head pitch, the head's height and lateral
range, the share of periods with κ_p or κ_y at the operator's clip, the period of the
pitch oscillation (twice the median time between its zero crossings), the true travel
against the commanded (in shape shift), the estimate's x error at the end (est_x -
head_x) and its largest, and the longest stall (shape shift with the head commanded
forward, the true head x advancing less than 5 mm). It also identifies the delay the
predictor compensates from the ``default`` runs: the lag at which the head's true pitch
rate best matches ``-κ_p v_c``, in metres of travel and in link lengths.

``--scenario NAME [--seed S]``: the same rows for another scenario (a field family at
seed S), e.g. ``--scenario belly-double-random --seed 23 --after 34`` (the free drive
after the second recovery) or ``--scenario step --after 0``.

Run: ``python docs/results/operator_pitch.py [--seeds 3]`` (about 10 s per run on one
core). Everything printed is ground truth from the log: evaluation only.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

VARIANTS = {
    "default": {},
    "lane tolerance": {"lane_tolerance": 0.02},
    "predictor + lane tolerance": {"pitch_delay_links": 1.0, "lane_tolerance": 0.02},
}
STALL = 0.005  # [m] of true head travel below which a commanded drive counts as a stall


def run(name: str, seed: int | None, sensor_seed: int, variant: dict):  # type: ignore[no-untyped-def]
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    sc = load_scenario(name)
    if seed is not None:
        sc = field_scenario(sc, seed)
    else:
        sc = replace(sc, sensors=replace(sc.sensors, seed=sensor_seed))
    a = sc.autonomy
    sc = replace(sc, autonomy=replace(a, operator=replace(a.operator, **variant)))
    return sc, run_scenario(sc, None, video=False).log


def longest_stall(t: np.ndarray, x: np.ndarray, driving: np.ndarray) -> float:
    """Longest span [s] of driving periods over which x advanced less than ``STALL``."""
    best, i, n = 0.0, 0, len(t)
    for j in range(n):
        if not driving[j]:
            i = j + 1
            continue
        while i < j and x[j] - x[i] >= STALL:
            i += 1
        if i < j:
            best = max(best, float(t[j] - t[i]))
    return best


def row(sc, log, after: float) -> str:  # type: ignore[no-untyped-def]
    t = log.column("t")
    m = t > after
    p, hz, hy = log.head_pitch()[m], log.column("head_z")[m], log.column("head_y")[m]
    kp, ky, v = log.column("kappa_p")[m], log.column("kappa_y")[m], log.column("v_c")[m]
    hx, ex, tm = log.column("head_x")[m], log.column("est_x")[m], t[m]
    op, robot = sc.autonomy.operator, sc.robot
    kp_max = op.max_curvature_fraction * robot.max_pitch_curvature
    ky_max = op.max_curvature_fraction * robot.max_yaw_curvature
    shift = log.column("mode")[m] == 0.0
    crossings = tm[1:][np.diff(np.signbit(p - np.mean(p))).astype(bool)]
    period = 2.0 * float(np.median(np.diff(crossings))) if len(crossings) > 2 else np.nan
    steps = np.diff(hx, prepend=hx[0])
    travel = float(np.sum(steps[shift]))
    commanded = float(np.sum((v * sc.period)[shift]))
    err = ex - hx
    stall = longest_stall(tm, hx, shift & (v > 0.0))
    return (f"| {np.max(np.abs(p)):.3f} | {hz.min():.3f}-{hz.max():.3f} "
            f"| {hy.min():+.3f} to {hy.max():+.3f} "
            f"| {np.mean(np.abs(kp) >= kp_max - 1e-9):.0%} "
            f"| {np.mean(np.abs(ky) >= ky_max - 1e-9):.0%} | {period:.1f} "
            f"| {travel:.3f} / {commanded:.3f} | {err[-1]:+.3f} ({np.max(np.abs(err)):.3f}) "
            f"| {stall:.2f} |")  # fmt: skip


def identify(log, period: float) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """(lag [m], gain, correlation) of the pitch rate against -κ_p v_c."""
    t, kp, v = log.column("t"), log.column("kappa_p"), log.column("v_c")
    rate = np.gradient(log.head_pitch(), t)
    m = t > 8.0
    a_all, b_all = rate[m], -(kp * v)[m]
    best = (0.0, 0.0, -1.0)
    for lag in range(0, int(6.0 / period)):
        a, b = a_all[lag:], b_all[: len(a_all) - lag]
        if float(np.dot(b, b)) == 0.0:
            continue
        c = float(np.corrcoef(a, b)[0, 1])
        if c > best[2]:
            vm = float(np.mean(v[m]))
            best = (lag * period * vm, float(np.dot(a, b) / np.dot(b, b)), c)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="sensor seeds (flat-field)")
    ap.add_argument("--scenario", default="flat-field")
    ap.add_argument("--seed", type=int, default=None, help="a field family's seed")
    ap.add_argument("--after", type=float, default=8.0, help="rows over t > this [s]")
    a = ap.parse_args()
    seeds = range(a.seeds) if a.seed is None else [a.seed]
    print(
        "| variant | seed | max pitch [rad] | head z [m] | head y [m] | κ_p clipped "
        "| κ_y clipped | period [s] | travel / commanded [m] | x error end (max) [m] "
        "| longest stall [s] |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    ident = []
    for name, var in VARIANTS.items():
        for seed in seeds:
            sc, log = run(a.scenario, a.seed, seed, var)
            print(f"| {name} | {seed} {row(sc, log, a.after)}")
            if name == "default" and a.scenario == "flat-field":
                ident.append((*identify(log, sc.period), sc.robot.link_length))
    for seed, (lag, gain, c, link) in enumerate(ident):
        print(f"seed {seed}: the pitch rate follows -κ_p v_c {lag:.4f} m later "
              f"({lag / link:.2f} link lengths), gain {gain:.2f}, correlation {c:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
