"""Why does the planner find no feasible plan? The candidates' flags at each "no
feasible plan" event (tuning seeds only).

Runs a field family (automatic planning, onboard knowledge) on tuning seeds 0..N-1.
It wraps the supervisor's planner call to see every candidate previewed when none
passes. Printed: the events, how many had two or more located stuck points, and per
preview flag (or "low lift") how many events had it on every preview, and on any
(a candidate is previewed once per trajectory duration). Each preview's deepest
whole-body intrusion is counted by where it happened (which wheel or link). Then the
outcomes of the runs with an event.

Run: ``python docs/results/no_plan.py [--family belly-random] [--belly-sensors off]
[--seeds 50] [--workers 2]`` (50 seeds of belly-random: about 6 min on two cores).
"""

from __future__ import annotations

from collections import Counter

from _runs import field_arguments, field_jobs, pooled, seeded_field


def run(job: tuple[str, bool, int]) -> dict:
    import snakeshape.autonomy.planner as planner
    import snakeshape.drivers.field as field
    from snakeshape.experiments.runner import run_scenario

    family, belly, seed = job
    events: list[dict] = []
    seen: list = []
    previews: list = []
    real_eval, real_preview, real_choose = (planner.evaluate_plan, planner.preview,
                                            field.choose_plan)  # fmt: skip

    def evaluate(*a, **k):  # type: ignore[no-untyped-def]
        p = real_eval(*a, **k)
        seen.append(p)
        return p

    def preview(*a, **k):  # type: ignore[no-untyped-def]
        r = real_preview(*a, **k)
        previews.append(r.intrusion)
        return r

    def choose(robot, psi, points, *a, **k):  # type: ignore[no-untyped-def]
        seen.clear()
        previews.clear()
        plan = real_choose(robot, psi, points, *a, **k)
        if plan is None and points:
            flags = [set(p.flags) or {"low lift"} for p in seen]
            where = [i[1] for i in previews if i is not None and i[1]]
            events.append({"points": len(points), "candidates": len(seen), "flags": flags,
                           "where": Counter(where)})  # fmt: skip
        return plan

    planner.evaluate_plan, planner.preview, field.choose_plan = evaluate, preview, choose
    sc = seeded_field(family, seed, belly)
    r = run_scenario(sc, None, video=False, method="auto", knowledge="onboard")
    m = r.metrics
    return {"seed": seed, "outcome": m.outcome.value, "events": events,
            "cause": m.failure_cause.value if m.failure_cause else ""}  # fmt: skip


def main() -> None:
    a = field_arguments(__doc__, seeds=50).parse_args()
    jobs = field_jobs(a)
    runs = pooled(run, jobs, a.workers)
    ev = [e for r in runs for e in r["events"]]
    print(f"{a.family} (belly sensors {a.belly_sensors}), tuning seeds 0-{a.seeds - 1}, "
          f"automatic planning: {len(ev)} 'no feasible plan' events in "
          f"{sum(bool(r['events']) for r in runs)} runs")  # fmt: skip
    if not ev:
        return
    print(f"  with two or more located stuck points: {sum(e['points'] > 1 for e in ev)}")
    print(f"  previews per event: median {sorted(e['candidates'] for e in ev)[len(ev) // 2]}")
    names = sorted({f for e in ev for fl in e["flags"] for f in fl})
    for f in names:
        every = sum(all(f in fl for fl in e["flags"]) for e in ev)
        some = sum(any(f in fl for fl in e["flags"]) for e in ev)
        print(f"  {f}: on every preview in {every}, on some in {some}")
    where = Counter()
    for e in ev:
        where.update(e["where"])
    print(f"  each preview's deepest whole-body intrusion at: {dict(where.most_common())}")
    out = Counter((r["outcome"], r["cause"]) for r in runs if r["events"])
    print("  outcomes of runs with an event:", {f"{o} {c}".strip(): n for (o, c), n in out.items()})


if __name__ == "__main__":
    main()
