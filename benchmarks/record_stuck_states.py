"""Record the stuck states the field supervisor planned for, for ``bench_planner.py``.

Runs belly-random tuning seeds (no belly sensors, onboard knowledge, automatic
planning) and writes, for every planning call, what the planner was given: the
commanded shape, the stuck points, world-up in the head frame, the contacts of
the support check and the plans already tried, to ``benchmarks/data/stuck_states.json``.
Run: ``python benchmarks/record_stuck_states.py`` (about a minute).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from snakeshape.drivers import field
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.experiments.seeding import field_scenario

SEEDS = (3, 7, 11, 12)  # tuning seeds (the held-out ones start at 1000)
OUT = Path(__file__).parent / "data" / "stuck_states.json"


def _plain(x):
    if x is None:
        return None
    return np.asarray(x).tolist()


def main() -> None:
    states: list[dict] = []
    choose = field.FieldSupervisor.choose_plan

    def recording(self, psi, report, up, support=None):  # the supervisor's call, recorded
        states.append({
            "psi": _plain(psi),
            "points": [[p.front_wheel, p.rear_wheel, list(p.links), p.force]
                       for p in report.points],
            "up": _plain(up),
            "tried": [list(k) for k in sorted(self.tried)],
            "support": None if support is None else {
                "wheel_contact": _plain(support.wheel_contact),
                "link_contact": _plain(support.link_contact),
                "head_quat": _plain(support.head_quat),
                "end_reach": _plain(support.end_reach),
            },
        })  # fmt: skip
        return choose(self, psi, report, up, support)

    field.FieldSupervisor.choose_plan = recording  # type: ignore[method-assign]
    try:
        for seed in SEEDS:
            sc = field_scenario(load_scenario("belly-random"), seed)
            sc = replace(sc, robot=replace(sc.robot, belly_sensors=False))
            run_scenario(sc, None, video=False, method="auto")
    finally:
        field.FieldSupervisor.choose_plan = choose  # type: ignore[method-assign]
    OUT.write_text(json.dumps({"scenario": "belly-random", "seeds": SEEDS, "states": states}))
    print(f"{len(states)} stuck states -> {OUT}")


if __name__ == "__main__":
    main()
