"""Recovery planning time per stuck event, beside one bare preview's kernel time; then
the same with the whole-body check, and one preview of two parts at once.

Replays the stuck states recorded by ``record_stuck_states.py``
(``benchmarks/data/stuck_states.json``: what the field supervisor gave the planner on
belly-random tuning seeds) through :func:`~snakeshape.autonomy.planner.choose_plan`
(the supervisor's and the console's one rule) with the default planner settings, and
prints, per state, the candidates previewed
and the wall time, then the median as ``N ms per event``. Beside it: one bare
preview's kernels (the compiled local-control rollout over T and the support margins
sampled along it) and that bound times the candidates, the floor planning could
reach. Then the ``durations`` option against the default, state by state, as a ratio.
Interleaved repeats, median of each. Run: ``python benchmarks/bench_planner.py``.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from _timing import environment_line

from snakeshape.autonomy.planner import PlannerSettings, choose_plan, plan_recovery
from snakeshape.autonomy.preview import SupportCheck, preview
from snakeshape.autonomy.stuck import StuckPoint
from snakeshape.control.controller import SnakeController
from snakeshape.kinematics.deforming import DeformingPart
from snakeshape.kinematics.robot import preset_robot

DATA = Path(__file__).parent / "data" / "stuck_states.json"
REPEAT = 7


def load_states() -> list[dict]:
    doc = json.loads(DATA.read_text())
    out = []
    for s in doc["states"]:
        sup = s["support"]
        out.append({
            "psi": np.array(s["psi"]),
            "points": tuple(StuckPoint(a, b, tuple(links), f) for a, b, links, f in s["points"]),
            "up": np.array(s["up"]),
            "tried": {tuple(k) for k in s["tried"]},
            "support": None if sup is None else SupportCheck(
                np.array(sup["wheel_contact"], dtype=bool),
                np.array(sup["link_contact"], dtype=bool), sup["head_quat"],
                None if sup["end_reach"] is None
                else np.array(sup["end_reach"], dtype=bool)),
        })  # fmt: skip
    return out


def median_seconds(f, repeat: int = REPEAT) -> float:
    f()  # compile and warm
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    robot = preset_robot("t2-snake-3.1")
    pl = PlannerSettings()
    states = load_states()
    print(f"environment: {environment_line()}")
    print(f"{len(states)} recorded stuck states ({DATA.name}), planner defaults")
    part = DeformingPart(robot, 3, 7)
    ls = pl.base
    steps = int(round(ls.T / 0.05))

    def bare_rollout():
        ctl = SnakeController.from_joint_angles(robot, states[0]["psi"], 0.05)
        ctl.start_local(part, ls, force=True)
        ctl.rollout_local(steps)

    def bare_preview():
        preview(robot, states[0]["psi"], part, ls, ls.T, 0.05, support=states[0]["support"])

    t_roll = median_seconds(bare_rollout, 21)
    t_prev = median_seconds(bare_preview, 21)
    print(f"one bare preview: rollout of {steps} periods {t_roll * 1e3:.2f} ms, "
          f"whole preview with its flags {t_prev * 1e3:.2f} ms")  # fmt: skip
    per_event = []
    for i, s in enumerate(states):
        args = (robot, s["psi"], s["points"], pl, s["tried"], s["up"], s["support"])
        n_cand = len(plan_recovery(*args))
        if not n_cand and len(s["points"]) > 1:  # choose_plan falls back to the strongest
            n_cand = len(plan_recovery(robot, s["psi"], s["points"][:1], *args[3:]))
        t = median_seconds(lambda args=args: choose_plan(*args))
        plans = range(n_cand)
        per_event.append(t)
        bound = len(plans) * t_prev
        where = ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in s["points"])
        print(f"  state {i}: stuck {where:<10s} {len(plans):2d} candidates  {t * 1e3:7.1f} ms"
              f"   (bound {bound * 1e3:6.1f} ms, ×{t / max(bound, 1e-9):.2f})")  # fmt: skip
    print(f"{np.median(per_event) * 1e3:.0f} ms per event (median; max "
          f"{np.max(per_event) * 1e3:.0f} ms)")  # fmt: skip
    # the supervisor's whole-body check: the located stuck points as obstacles under the
    # commanded shape, a level head (the recorded states hold no map or head pose)
    with_terrain = []
    for s in states:
        chk = _obstacles_only(robot, s["psi"], s["points"])
        args = (robot, s["psi"], s["points"], pl, s["tried"], s["up"], s["support"], chk)
        with_terrain.append(median_seconds(lambda args=args: choose_plan(*args)))
    print(f"{np.median(with_terrain) * 1e3:.0f} ms per event with the whole-body check "
          f"(median; max {np.max(with_terrain) * 1e3:.0f} ms)")  # fmt: skip
    # the durations option: each candidate previewed at 5, 7.5 and 10 s until one passes,
    # beside the default (10 s only), state by state
    fast = replace(pl, durations=(5.0, 7.5, 10.0))
    ratios = []
    for s in states:
        base = (robot, s["psi"], s["points"], pl, s["tried"], s["up"], s["support"])
        opt = (robot, s["psi"], s["points"], fast, s["tried"], s["up"], s["support"])
        t0 = median_seconds(lambda args=base: choose_plan(*args))
        t1 = median_seconds(lambda args=opt: choose_plan(*args))
        ratios.append(t1 / max(t0, 1e-9))
    print(f"durations 5, 7.5, 10 s against 10 s only: ×{np.median(ratios):.2f} per event "
          f"(median; range ×{np.min(ratios):.2f}-×{np.max(ratios):.2f})")  # fmt: skip
    # several parts at once: the law runs in numpy (one candidate of two parts)
    p1, p2 = DeformingPart(robot, 1, 4), DeformingPart(robot, 5, 8)
    straight = np.zeros(robot.n_joints)
    two = (StuckPoint(2, 3, (5, 6), 30.0), StuckPoint(5, 6, (11, 12), 30.0))
    chk = _obstacles_only(robot, straight, two)

    def multi_preview():
        preview(robot, straight, p1, replace(ls, target_point=(0.18, 0.0, 0.25)), ls.T, 0.05,
                more=[(p2, (0.09, 0.0, 0.25))], terrain=chk)  # fmt: skip

    t_multi = median_seconds(multi_preview, 7)
    print(f"one preview of two parts at once (wheels 1-4 and 5-8): {t_multi * 1e3:.1f} ms, "
          f"×{t_multi / t_prev:.1f} one part's")  # fmt: skip


def _obstacles_only(robot, psi, points):  # type: ignore[no-untyped-def]
    """A whole-body check holding only the stuck points as obstacles (level head)."""
    from types import SimpleNamespace

    from snakeshape.drivers.field import terrain_check
    from snakeshape.kinematics.robot import forward_kinematics

    pose = SimpleNamespace(position=np.zeros(3), rotation=np.eye(3))
    belief = SimpleNamespace(pose=pose, ground=None, body=forward_kinematics(robot, psi))
    return terrain_check(robot, belief, points, psi)  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
