"""The field operator on a flat floor: does the head bob, does the lane wander?

Runs the scenario ``flat-field`` (the field supervisor on a flat floor for 40 s,
automatic method, onboard knowledge, the robot's sensors) once per operator variant
and sensor seed:

* ``default``: pursuit on the measured pitch, lanes compared with no tolerance
  (as in 0.10);
* ``lane tolerance``: ``lane_tolerance = 0.02``;
* ``predictor + lane tolerance``: also the pitch predictor (``pitch_delay_links = 1``).

and prints, over the periods after the first 8 s (calibration and start-up): the
largest true head pitch, the head's height range, the head's lateral range and the
share of periods with κ_p or κ_y at the operator's clip. It also identifies the
delay the predictor compensates from the ``default`` run (whose oscillation excites the
loop): the lag at which the head's true pitch rate best matches ``-κ_p v_c``, in
metres of travel and in link lengths, with the regression gain.

Run: ``python docs/results/operator_pitch.py [--seeds 3]`` (sensor seeds 0..N-1;
about 10 s per run on one core).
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


def run(variant: dict, seed: int):  # type: ignore[no-untyped-def]
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario

    sc = load_scenario("flat-field")
    sc = replace(sc, sensors=replace(sc.sensors, seed=seed))
    a = sc.autonomy
    sc = replace(sc, autonomy=replace(a, operator=replace(a.operator, **variant)))
    return sc, run_scenario(sc, None, video=False).log


def pitch_of(log) -> np.ndarray:  # type: ignore[no-untyped-def]
    w, x, y, z = (log.column(c) for c in ("head_qw", "head_qx", "head_qy", "head_qz"))
    return -np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))  # nose up positive


def identify(log, period: float) -> tuple[float, float, float]:  # type: ignore[no-untyped-def]
    """(lag [m], gain, correlation) of the pitch rate against -κ_p v_c."""
    t, kp, v = log.column("t"), log.column("kappa_p"), log.column("v_c")
    rate = np.gradient(pitch_of(log), t)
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
    ap.add_argument("--seeds", type=int, default=3)
    a = ap.parse_args()
    print(
        "| variant | seed | max pitch [rad] | head z [m] | head y [m] | κ_p clipped | κ_y clipped |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    ident = []
    for name, var in VARIANTS.items():
        for seed in range(a.seeds):
            sc, log = run(var, seed)
            t = log.column("t")
            m = t > 8.0
            p, hz, hy = pitch_of(log)[m], log.column("head_z")[m], log.column("head_y")[m]
            kp, ky = log.column("kappa_p")[m], log.column("kappa_y")[m]
            op = sc.autonomy.operator
            robot = sc.robot
            kp_max = op.max_curvature_fraction * robot.max_pitch_curvature
            ky_max = op.max_curvature_fraction * robot.max_yaw_curvature
            print(f"| {name} | {seed} | {np.max(np.abs(p)):.3f} | {hz.min():.3f}-{hz.max():.3f} "
                  f"| {hy.min():+.3f} to {hy.max():+.3f} "
                  f"| {np.mean(np.abs(kp) >= kp_max - 1e-9):.0%} "
                  f"| {np.mean(np.abs(ky) >= ky_max - 1e-9):.0%} |")  # fmt: skip
            if name == "default":
                ident.append((*identify(log, sc.period), robot.link_length))
    for seed, (lag, gain, c, link) in enumerate(ident):
        print(
            f"seed {seed}: the pitch rate follows -κ_p v_c {lag:.4f} m later "
            f"({lag / link:.2f} link lengths), gain {gain:.2f}, correlation {c:.2f}"
        )


if __name__ == "__main__":
    main()
