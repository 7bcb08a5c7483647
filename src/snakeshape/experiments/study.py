"""Success-rate study over many seeded step fields, on local processes or Ray; resumable.

A trial (arm, seed) is ``run_scenario(field_scenario(scenario, seed), video=False,
method=method, knowledge=mode).metrics.to_json()`` plus the seed, run by a
:mod:`~snakeshape.experiments.backends` backend. The driver writes
``trials/<method>-<seed>.json`` as each trial finishes (atomically: a file is whole
or absent), so a crashed or interrupted study keeps what finished and the same
command picks up where it stopped, whatever the backend. A trial whose worker died
on every try is recorded in ``trials/<method>-<seed>.lost.json`` with the reason and
run again next time. Runs are deterministic per seed (MuJoCo on one thread, no
random state outside the field), so a trial's JSON is the same, apart from the
wall-clock fields, whichever backend and however many workers ran it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from snakeshape.autonomy.stuck import StuckRule
from snakeshape.drivers.settings import METHODS, check_knowledge, check_method
from snakeshape.errors import SimulationError, SnakeshapeError
from snakeshape.experiments.backends import Done, Progress, check_backend, make_backend, run_tasks
from snakeshape.experiments.stats import paired_comparison, wilson
from snakeshape.io import check_out, prepare_out, write_json

#: Fields of a trial's JSON that depend on the machine's speed, not on the trial.
WALL_CLOCK_FIELDS = ("wall_seconds", "real_time_factor")
#: Keys of the ``knowledge`` entry that are timings (machine speed, not the trial).
KNOWLEDGE_TIMINGS = ("estimation_ms_per_period", "mapping_ms_per_period", "max_ms_per_period",
                     "cost_ms_per_period", "loads_ms_per_period")  # fmt: skip
#: ``<method>-<seed>[:<marker file>]``: the worker running that trial exits (code 86)
#: mid-trial; with a marker file only the first time (tests of worker death).
EXIT_HOOK_ENV = "SNAKESHAPE_TEST_TRIAL_EXIT"


class TrialSpec(NamedTuple):
    """Everything a worker needs: the parsed scenario document, not a path, so a
    cluster node needs no copy of the file."""

    data: dict[str, Any]
    name: str
    method: str
    seed: int
    exit_hook: str | None = None


class _ExitMidTrial:
    """Observer that ends the worker process at step 5 (see :data:`EXIT_HOOK_ENV`)."""

    def start(self, robot: Any, ctl: Any, reading: Any) -> None:
        pass

    def record(self, k: int, *args: Any) -> None:
        if k == 5:
            os._exit(86)

    def close(self, error: str | None) -> None:
        pass


def _exit_requested(spec: TrialSpec) -> bool:
    if not spec.exit_hook:
        return False
    key, _, marker = spec.exit_hook.partition(":")
    if key != trial_key(spec.method, spec.seed):
        return False
    if not marker:
        return True
    try:
        with open(marker, "x"):
            return True
    except FileExistsError:
        return False


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """One trial's JSON: the run's metrics plus ``seed`` (a simulation error is a result)."""
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import scenario_from_dict
    from snakeshape.experiments.seeding import field_scenario

    sc = field_scenario(scenario_from_dict(spec.data, spec.name), spec.seed)
    extra = (_ExitMidTrial(),) if _exit_requested(spec) else ()
    try:
        method, knowledge = split_arm(spec.method)
        res = run_scenario(sc, None, video=False, method=method, knowledge=knowledge,
                           extra_observers=extra)  # fmt: skip
        m = res.metrics.to_json()
    except SimulationError as exc:
        m = {"scenario": sc.name, "kind": "field", "method": spec.method, "outcome": "error",
             "success": False, "crossed": False, "failure_cause": "simulation error",
             "error": str(exc), "stuck_events": 0, "recoveries": 0}  # fmt: skip
    m["seed"] = spec.seed
    m["arm"] = spec.method
    return m


def load_scenario_rule(data: dict[str, Any], name: str) -> Any:
    """The stuck rule of a field scenario document (the ROC's marked threshold)."""
    from snakeshape.experiments.scenario import scenario_from_dict

    sc = scenario_from_dict(data, name)
    return sc.autonomy.rule if sc.autonomy is not None else StuckRule()


def with_belly_sensors(data: dict[str, Any], on: bool) -> dict[str, Any]:
    """The scenario document with its robot's ``belly_sensors`` set (a preset name becomes
    ``{preset = NAME, belly_sensors = on}``)."""
    robot = data.get("robot", "t2-snake-3.1")
    table = {"preset": robot} if isinstance(robot, str) else dict(robot)
    return {**data, "robot": {**table, "belly_sensors": bool(on)}}


def with_flow_sensors(data: dict[str, Any], on: bool) -> dict[str, Any]:
    """The scenario document with ``[sensors.flow] enabled`` set (the optical flow
    sensors under the links, docs/sensing.md §5b)."""
    sensors = dict(data.get("sensors", {}))
    flow = dict(sensors.get("flow", {}))
    return {**data, "sensors": {**sensors, "flow": {**flow, "enabled": bool(on)}}}


def split_arm(arm: str) -> tuple[str, str | None]:
    """``"auto@oracle"`` → ``("auto", "oracle")``; a bare method runs the scenario's mode."""
    method, _, knowledge = arm.partition("@")
    return method, (knowledge or None)


def study_arms(methods: Sequence[str], knowledge: Sequence[str] | None) -> tuple[str, ...]:
    """Every method in every knowledge mode (``method@mode``), modes outermost."""
    if not knowledge:
        return tuple(methods)
    if len(set(knowledge)) != len(knowledge):
        raise SnakeshapeError(f"--knowledge lists a mode twice: {list(knowledge)}")
    for k in knowledge:
        check_knowledge(k)
    return tuple(f"{m}@{k}" for k in knowledge for m in methods)


def trial_key(method: str, seed: int) -> str:
    return f"{method}-{seed}"


def scenario_source(scenario: str) -> tuple[dict[str, Any], str]:
    """The TOML document and default name of a scenario (built-in name or path), validated."""
    from snakeshape.config.reader import in_file
    from snakeshape.config.toml import load_toml_file
    from snakeshape.experiments.scenario import builtin_scenarios, load_scenario, scenario_from_dict

    known = builtin_scenarios()
    path = known.get(scenario, Path(scenario))
    load_scenario(scenario)  # the loader's own messages for unknown names and bad files
    data = load_toml_file(path)
    base = in_file(path.name, lambda: scenario_from_dict(data, path.stem))
    if base.autonomy is None:
        raise SnakeshapeError(f"scenario {scenario!r} has no [autonomy] table: nothing to study")
    return data, path.stem


def digest(obj: Any) -> str:
    """A short stable hash of a JSON-able object (to tell whether a folder holds this plan)."""
    text = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_plan(out: Path, name: str, plan: dict[str, Any]) -> None:
    """Refuse to resume into ``out`` if its ``name`` file describes another plan."""
    p = out / name
    if not p.exists():
        return
    try:
        old = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    for k in plan:
        if k in old and old[k] != plan[k] and k.endswith("digest"):
            raise SnakeshapeError(
                f"--out {out} holds trials of another {name.split('.')[0]} "
                f"({k} differs in {p}); give a new --out folder"
            )


def check_seed(name: str, seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SnakeshapeError(f"{name} must be an integer ≥ 0, got {seed!r}")
    return seed


def check_methods(methods: Sequence[str]) -> tuple[str, ...]:
    if isinstance(methods, str) or not methods:
        raise SnakeshapeError(f"--methods needs at least one of {list(METHODS)}, got none")
    for m in methods:
        method, knowledge = split_arm(m)
        check_method(method)
        if knowledge is not None:
            check_knowledge(knowledge)
    if len(set(methods)) != len(methods):
        raise SnakeshapeError(f"--methods lists a method twice: {list(methods)}")
    return tuple(methods)


def run_trial_set(
    jobs: dict[str, TrialSpec],
    tdir: Path,
    backend: str = "process",
    workers: int = 1,
    retries: int = 2,
    address: str | None = None,
    label: str = "study",
    progress: bool = True,
    before_start: Callable[[], None] | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """Run the jobs (relative key → spec) missing from ``tdir``; return (results, lost).

    ``tdir / f"{key}.json"`` is written as each trial ends; a lost trial goes to
    ``{key}.lost.json`` (and is run again by the next call). ``before_start`` runs
    once the backend is up, before anything is written.
    """
    todo = [k for k in jobs if not (tdir / f"{k}.json").exists()]
    lost: dict[str, dict[str, Any]] = {}
    if todo:
        bk = make_backend(backend, workers, retries, address)
        try:
            if before_start is not None:
                before_start()
            for sub in {Path(k).parent for k in todo}:
                (tdir / sub).mkdir(parents=True, exist_ok=True)
        except BaseException:
            bk.close()
            raise

        def keep(done: Done) -> None:
            spec = jobs[done.key]
            stale = tdir / f"{done.key}.lost.json"
            if done.error is None:
                write_json(tdir / f"{done.key}.json", done.value)
                if stale.exists():
                    stale.unlink()
            else:
                rec = {"method": spec.method, "seed": spec.seed, "error": done.error,
                       "attempts": done.attempts, "backend": backend}  # fmt: skip
                write_json(stale, rec)
                lost[done.key] = rec

        bar = Progress(label, len(jobs), len(jobs) - len(todo), progress)
        run_tasks(bk, [(k, run_trial, (jobs[k],)) for k in todo], keep, bar)
    elif before_start is not None:
        before_start()
    results = {}
    for k in jobs:
        p = tdir / f"{k}.json"
        if p.exists():
            results[k] = json.loads(p.read_text(encoding="utf-8"))
    return results, lost


def run_study(
    scenario: str,
    trials: int,
    seed: int,
    workers: int,
    out: Path,
    methods: Sequence[str] = METHODS,
    progress: bool = True,
    backend: str = "process",
    address: str | None = None,
    retries: int = 2,
    knowledge: Sequence[str] | None = None,
    belly_sensors: bool | None = None,
    flow_sensors: bool | None = None,
) -> dict[str, Any]:
    """Run (or resume) the study (each method in each ``knowledge`` mode); write
    ``summary.json``, ``summary.md``, ``trials.csv``, ``study.png``. Every input is
    checked before anything is created. ``belly_sensors``: give the scenario's robot
    belly sensors (True) or take them away (False); ``flow_sensors``: likewise the
    optical flow sensors under its links; None: as the scenario says."""
    from snakeshape.experiments.study_figure import roc_figure, study_figure
    from snakeshape.experiments.tables import study_rows, summary_table, write_table

    if isinstance(trials, bool) or not isinstance(trials, int) or trials <= 0:
        raise SnakeshapeError(f"--trials must be a positive integer, got {trials!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise SnakeshapeError(f"--workers must be a positive integer, got {workers!r}")
    check_seed("--seed", seed)
    methods = check_methods(study_arms(check_methods(methods), knowledge))
    check_backend(backend, address)
    out = check_out(out)
    data, name = scenario_source(scenario)
    if belly_sensors is not None:
        data = with_belly_sensors(data, belly_sensors)
    if flow_sensors is not None:
        data = with_flow_sensors(data, flow_sensors)
    plan = {"scenario": scenario, "scenario_digest": digest(data)}
    check_plan(out, "study.json", plan)
    hook = os.environ.get(EXIT_HOOK_ENV) or None
    seeds = [seed + i for i in range(trials)]
    jobs = {trial_key(m, s): TrialSpec(data, name, m, s, hook) for s in seeds for m in methods}

    def start() -> None:
        prepare_out(out)
        write_json(out / "study.json", {**plan, "methods": list(methods), "first_seed": seed,
                                        "trials": trials})  # fmt: skip

    results, lost = run_trial_set(jobs, out / "trials", backend, workers, retries, address,
                                  "study", progress, start)  # fmt: skip
    summary = summarize(list(results.values()), methods, scenario, trials, seed)
    summary["lost"] = lost
    summary["missing"] = sorted(set(jobs) - set(results) - set(lost))
    write_json(out / "summary.json", summary)
    (out / "summary.md").write_text(summary_table(summary), encoding="utf-8")
    write_table(out / "trials", study_rows(results))
    study_figure(out / "study.png", summary)
    roc_figure(out / "roc.png", summary, threshold=load_scenario_rule(data, name).belly_share)
    from snakeshape.report.html import write_study_page

    write_study_page(summary, out, out / "trials")
    return summary


def summarize(
    results: list[dict[str, Any]], methods: Sequence[str], scenario: str, trials: int, seed: int
) -> dict[str, Any]:
    """Per-method counts with 95 % Wilson intervals, and each method against the first
    on the seeds both ran (exact McNemar test, Newcombe interval of the difference)."""
    per: dict[str, Any] = {}
    crossed_by: dict[str, dict[int, bool]] = {}
    for m in methods:
        rs = [r for r in results if r.get("arm", r.get("method")) == m]
        crossed = [r for r in rs if r.get("crossed")]
        causes = Counter(str(r.get("failure_cause")) for r in rs if not r.get("crossed"))
        ci = wilson(len(crossed), len(rs))
        crossed_by[m] = {int(r["seed"]): bool(r.get("crossed")) for r in rs}
        per[m] = {
            "trials": len(rs),
            "crossed": len(crossed),
            "success_rate": len(crossed) / len(rs) if rs else 0.0,
            "success_rate_ci95": [ci.low, ci.high],
            "stuck_events": int(sum(r.get("stuck_events", 0) for r in rs)),
            "recoveries": int(sum(r.get("recoveries", 0) for r in rs)),
            "recovered_then_crossed": sum(1 for r in crossed if r.get("recoveries", 0) > 0),
            # tip-overs (field runs report them; others count 0): trials that tipped at
            # least once, that righted themselves, and that ended lying tipped
            "tipped": sum(1 for r in rs if (r.get("tipovers") or 0) > 0),
            "righted": sum(1 for r in rs if r.get("righted")),
            "ended_tipped": sum(1 for r in rs if r.get("ended_tipped")),
            "mean_time_to_cross_s": float(np.mean([r["time_s"] for r in crossed]))
            if crossed else None,
            "failures": dict(sorted(causes.items(), key=lambda kv: -kv[1])),
            "stuck_events_per_field": float(np.mean([r.get("stuck_events", 0) for r in rs]))
            if rs else None,
            "perception": perception_summary(rs),
            "stuck_detection": detection_summary(rs),
        }  # fmt: skip
    comparisons = {
        f"{a} vs {b}": paired_comparison(crossed_by[a], crossed_by[b])
        for a, b in comparison_pairs(methods)
    }
    return {"scenario": scenario, "trials": trials, "first_seed": seed,
            "methods": list(methods), "per_method": per, "comparisons": comparisons}  # fmt: skip


def comparison_pairs(arms: Sequence[str]) -> list[tuple[str, str]]:
    """Each arm against every earlier arm of the same method or the same knowledge mode
    (bare methods: each against the first)."""
    if not any("@" in a for a in arms):
        return [(a, arms[0]) for a in arms[1:]]
    out = []
    for i, a in enumerate(arms):
        ma, ka = split_arm(a)
        for b in arms[:i]:
            mb, kb = split_arm(b)
            if ma == mb or ka == kb:
                out.append((a, b))
    return out


def _stat(values: list[float | None]) -> dict[str, float] | None:
    """Median, mean and the spread of the runs (2.5th-97.5th percentiles) of per-trial values;
    not a confidence interval of the median."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if not v.size:
        return None
    return {"median": float(np.median(v)), "mean": float(np.mean(v)),
            "p2_5": float(np.percentile(v, 2.5)), "p97_5": float(np.percentile(v, 97.5)),
            "n": int(v.size)}  # fmt: skip


def detection_summary(rs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The stuck detector against the ground-truth labels over a method's trials: recall
    and precision over all episodes and alarms (95 % Wilson intervals), the recall over
    episodes lasting at least the grace and the false alarms with a free belly, detection delay,
    location within one link, and the summed ROC bins (``observers.stuck_labels``)."""
    det: list[dict[str, Any]] = [r["stuck_detection"] for r in rs if r.get("stuck_detection")]
    if not det:
        return None
    episodes = sum(d["episodes"] for d in det)
    detected = sum(d["detected"] for d in det)
    alarms = sum(d["alarms"] for d in det)
    true_alarms = sum(d["true_alarms"] for d in det)
    long = sum(d.get("episodes_long", 0) for d in det)
    long_detected = sum(d.get("detected_long", 0) for d in det)
    belly_free = sum(d.get("false_alarms_belly_free", 0) for d in det)
    delays = [x for d in det for x in d["delays_s"]]
    loc = [x for d in det for x in d["location_errors_links"]]
    roc: list[dict[str, Any]] = [d["roc"] for d in det if d.get("roc")]

    def rate(k: int, n: int) -> dict[str, Any]:
        ci = wilson(k, n)
        return {"k": k, "n": n, "rate": k / n if n else None, "ci95": [ci.low, ci.high]}

    return {
        "recall": rate(detected, episodes),
        "precision": rate(true_alarms, alarms),
        "recall_long_episodes": rate(long_detected, long),
        "false_alarms_belly_free": rate(belly_free, alarms - true_alarms),
        "delay_s": _stat(list(delays)),
        "located_within_one_link": rate(sum(1 for e in loc if e <= 1), len(loc)),
        "roc": {"bins": roc[0]["bins"], "pos": np.sum([r["pos"] for r in roc], axis=0).tolist(),
                "neg": np.sum([r["neg"] for r in roc], axis=0).tolist()} if roc else None,
    }  # fmt: skip


def perception_summary(rs: list[dict[str, Any]]) -> dict[str, Any]:
    """Pose error, map coverage and error, and cost per period over a method's trials."""
    per = [r.get("perception") or {} for r in rs]
    kn = [r.get("knowledge") or {} for r in rs]
    seen = sum(p.get("prisms_observed") or 0 for p in per)
    off = sum(p.get("prisms_off_half_level") or 0 for p in per)
    cost = [(k.get("estimation_ms_per_period") or 0.0) + (k.get("mapping_ms_per_period") or 0.0)
            for k in kn
            if k.get("estimation_ms_per_period") is not None]  # fmt: skip
    return {
        "mode": next((p.get("mode") for p in per if p.get("mode")), None),
        "pose_error_final_pct_of_distance": _stat(
            [p.get("pose_error_final_pct_of_distance") for p in per]),
        "pose_error_max_m": _stat([p.get("pose_error_max_m") for p in per]),
        "coverage": _stat([p.get("coverage") for p in per]),
        "map_error_median_m": _stat([p.get("map_error_median_m") for p in per]),
        "map_error_p95_m": _stat([p.get("map_error_p95_m") for p in per]),
        "prisms_within_half_level": (1.0 - off / seen) if seen else None,
        "prisms_observed": seen,
        "cost_ms_per_period": _stat(cost),
    }  # fmt: skip


def comparable(trial: dict[str, Any]) -> dict[str, Any]:
    """A trial's JSON without its wall-clock fields (equal across backends and workers)."""
    out = {k: v for k, v in trial.items() if k not in WALL_CLOCK_FIELDS}
    if isinstance(out.get("knowledge"), dict):
        out["knowledge"] = {k: v for k, v in out["knowledge"].items()
                            if k not in KNOWLEDGE_TIMINGS}  # fmt: skip
    return out
