"""Parameter sweeps with tuning and held-out seeds kept apart.

A sweep file names a base scenario, a grid (or a seeded random sample) of values
for scenario keys given by dotted path (``autonomy.operator.lookahead``), the
methods, and two disjoint seed sets, ``tune`` and ``test``. Every variant runs on
the tune seeds; per method the best one there (highest success rate, then the
shortest mean time to cross, the default winning full ties) is chosen, and the
chosen variant and the default then run on the test seeds, the numbers to quote:
a variant picked on the tune seeds looks better there than it is. Overrides are
applied to the base scenario's TOML document and parsed by the scenario loader,
so every value is checked like one written in a scenario file. Trials are files
``trials/<variant>/<method>-<seed>.json`` (resumable, as in a study).

File format (docs/studies.md)::

    base = "step-field"            # built-in name, or a path relative to this file
    methods = ["auto"]
    tune = { first = 0, count = 20 }   # or a list of seeds
    test = { first = 100, count = 20 }

    [grid]                         # every combination (or [random]: samples, seed)
    autonomy.operator.lookahead = [0.15, 0.2, 0.25]
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.experiments.stats import paired_comparison, wilson
from snakeshape.experiments.study import (
    EXIT_HOOK_ENV,
    TrialSpec,
    check_methods,
    check_plan,
    digest,
    run_trial_set,
    scenario_source,
    trial_key,
)
from snakeshape.io import check_out, prepare_out, write_json

TOP_KEYS = ("base", "methods", "tune", "test", "grid", "random", "description")
#: Keys a sweep may not vary: the seed sets and the method list own them.
FIXED_PATHS = {"terrain.seed": "the seeds are the sweep's tune and test sets",
               "autonomy.method": "list the methods in `methods`",
               "name": "the variants are named by the sweep"}  # fmt: skip
MAX_VARIANTS = 1000
MAX_SEEDS = 100_000


@dataclass(frozen=True)
class Variant:
    """One point of the sweep: its id, overrides (path → value) and scenario document."""

    id: str
    overrides: tuple[tuple[str, Any], ...]
    data: dict[str, Any]
    note: str = ""  # the default's values of the swept keys

    @property
    def label(self) -> str:
        if not self.overrides:
            return f"default ({self.note})" if self.note else "default"
        return ", ".join(f"{p.rsplit('.', 1)[-1]}={v}" for p, v in self.overrides)

    @property
    def describe(self) -> str:
        return "; ".join(f"{p} = {v!r}" for p, v in self.overrides) or "(base scenario)"


@dataclass(frozen=True)
class Sweep:
    file: str
    base: str
    name: str
    data: dict[str, Any]
    methods: tuple[str, ...]
    tune: tuple[int, ...]
    test: tuple[int, ...]
    variants: tuple[Variant, ...]  # variants[0] is the default

    @property
    def digest(self) -> str:
        return digest({"base": self.data, "variants": [v.overrides for v in self.variants]})


# ------------------------------------------------------------------ reading
def _seeds(file: str, key: str, spec: Any) -> tuple[int, ...]:
    where = f"{file}: {key}"
    if isinstance(spec, dict):
        unknown = sorted(set(spec) - {"first", "count"})
        if unknown or "count" not in spec:
            raise ConfigError(f"{where} must be a list of seeds or {{ first = F, count = N }}"
                              f"{f'; unknown keys {unknown}' if unknown else ''}")  # fmt: skip
        first, count = spec.get("first", 0), spec["count"]
        for k, v in (("first", first), ("count", count)):
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if k == "first" else 1):
                raise ConfigError(f"{where}.{k} must be an integer ≥ {0 if k == 'first' else 1}"
                                  f", got {v!r}")  # fmt: skip
        if count > MAX_SEEDS:
            raise ConfigError(f"{where}.count must be ≤ {MAX_SEEDS}, got {count}")
        return tuple(range(first, first + count))
    if not isinstance(spec, list) or not spec:
        raise ConfigError(f"{where} must be a non-empty list of seeds or {{ first, count }}, "
                          f"got {spec!r}")  # fmt: skip
    for s in spec:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError(f"{where}: seeds must be integers ≥ 0, got {s!r}")
    if len(set(spec)) != len(spec):
        raise ConfigError(f"{where}: a seed is listed twice")
    if len(spec) > MAX_SEEDS:
        raise ConfigError(f"{where}: at most {MAX_SEEDS} seeds")
    return tuple(spec)


def _is_range(v: Any) -> bool:
    return isinstance(v, dict) and "low" in v and "high" in v


def _leaves(file: str, table: str, t: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{dotted.path: spec}`` from a table written with dotted or nested keys."""
    out: dict[str, Any] = {}
    for k, v in t.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict) and not _is_range(v):
            if not v:
                raise ConfigError(f"{file}: [{table}] key {path!r} is an empty table")
            out.update(_leaves(file, table, v, f"{path}."))
        else:
            out[path] = v
    return out


def _set_path(data: dict[str, Any], path: str, value: Any) -> None:
    parts = path.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise SnakeshapeError(f"{'.'.join(parts[: i + 1])} is not a table in the base scenario")
        node = nxt
    node[parts[-1]] = value


def _get_path(data: dict[str, Any], path: str) -> Any:
    node: Any = data
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return "(unset)"
        node = node[part]
    return node


def _variant_data(base: dict[str, Any], overrides: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    data = copy.deepcopy(base)
    for path, value in overrides:
        _set_path(data, path, value)
    return data


def _grid(file: str, t: Any) -> list[tuple[tuple[str, Any], ...]]:
    if not isinstance(t, dict) or not t:
        raise ConfigError(f"{file}: [grid] is empty: give at least one key = [values]")
    leaves = _leaves(file, "grid", t)
    for path, vals in leaves.items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"{file}: grid key {path!r} needs a non-empty list of values, "
                              f"got {vals!r}")  # fmt: skip
    n = math.prod(len(v) for v in leaves.values())
    if n > MAX_VARIANTS:
        raise ConfigError(f"{file}: [grid] has {n} combinations; at most {MAX_VARIANTS}")
    keys = list(leaves)
    return [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*leaves.values())]


def _random(file: str, t: Any) -> list[tuple[tuple[str, Any], ...]]:
    if not isinstance(t, dict):
        raise ConfigError(f"{file}: [random] must be a table")
    t = dict(t)
    samples, seed = t.pop("samples", None), t.pop("seed", 0)
    if (
        isinstance(samples, bool)
        or not isinstance(samples, int)
        or not 1 <= samples <= MAX_VARIANTS
    ):
        raise ConfigError(f"{file}: random.samples must be an integer in [1, {MAX_VARIANTS}], "
                          f"got {samples!r}")  # fmt: skip
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{file}: random.seed must be an integer ≥ 0, got {seed!r}")
    leaves = _leaves(file, "random", t)
    if not leaves:
        raise ConfigError(f"{file}: [random] is empty: give at least one key to sample")
    for path, spec in leaves.items():
        if isinstance(spec, list):
            if not spec:
                raise ConfigError(f"{file}: random key {path!r} has an empty list of values")
        elif _is_range(spec):
            extra = sorted(set(spec) - {"low", "high"})
            lo, hi = spec["low"], spec["high"]
            ok = all(isinstance(x, int | float) and not isinstance(x, bool) for x in (lo, hi))
            if extra or not ok or not math.isfinite(lo) or not math.isfinite(hi) or lo > hi:
                raise ConfigError(f"{file}: random key {path!r} needs {{ low, high }} numbers "
                                  f"with low ≤ high, got {spec!r}")  # fmt: skip
        else:
            raise ConfigError(f"{file}: random key {path!r} needs a list of values or "
                              f"{{ low, high }}, got {spec!r}")  # fmt: skip
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        combo = []
        for path, spec in leaves.items():
            if isinstance(spec, list):
                v = spec[int(rng.integers(len(spec)))]
            elif isinstance(spec["low"], int) and isinstance(spec["high"], int):
                v = int(rng.integers(spec["low"], spec["high"] + 1))
            else:
                v = round(float(rng.uniform(spec["low"], spec["high"])), 6)
            combo.append((path, v))
        out.append(tuple(combo))
    return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file: every variant is parsed before anything runs."""
    from snakeshape.config.toml import load_toml_file

    p = Path(path)
    file = p.name
    if p.suffix != ".toml" or not p.is_file():
        raise ConfigError(f"sweep file {str(path)!r} is not a .toml file")
    doc = load_toml_file(p)
    unknown = sorted(set(doc) - set(TOP_KEYS))
    if unknown:
        raise ConfigError(f"{file}: unknown key(s) {unknown}; allowed: {list(TOP_KEYS)}")
    for k in ("base", "methods", "tune", "test"):
        if k not in doc:
            raise ConfigError(f"{file}: missing key {k!r}")
    base = doc["base"]
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{file}: base must be a scenario name or path, got {base!r}")
    if base.endswith(".toml") and not Path(base).is_absolute():
        base = str(p.parent / base)
    try:
        data, name = scenario_source(base)
    except SnakeshapeError as exc:
        raise ConfigError(f"{file}: base: {exc}") from None
    methods = doc["methods"]
    if not isinstance(methods, list) or not all(isinstance(m, str) for m in methods):
        raise ConfigError(f"{file}: methods must be a list of method names, got {methods!r}")
    try:
        methods_t = check_methods(methods)
    except SnakeshapeError as exc:
        raise ConfigError(f"{file}: methods: {exc}".replace("--methods", "methods")) from None
    tune, test = _seeds(file, "tune", doc["tune"]), _seeds(file, "test", doc["test"])
    both = sorted(set(tune) & set(test))
    if both:
        shown = ", ".join(map(str, both[:10])) + (" …" if len(both) > 10 else "")
        raise ConfigError(f"{file}: tune and test share {len(both)} seed(s) ({shown}): "
                          "held-out seeds must not be tuned on")  # fmt: skip
    if ("grid" in doc) == ("random" in doc):
        raise ConfigError(f"{file}: give exactly one of [grid] or [random]")
    combos = _grid(file, doc["grid"]) if "grid" in doc else _random(file, doc["random"])
    paths = list(dict.fromkeys(p for combo in combos for p, _ in combo))
    variants = [
        Variant(
            "default",
            (),
            data,
            ", ".join(f"{q.rsplit('.', 1)[-1]}={_get_path(data, q)}" for q in paths),
        )
    ]
    seen = {digest(data): "default"}
    for combo in combos:
        table = "grid" if "grid" in doc else "random"
        for path, _ in combo:
            if path in FIXED_PATHS:
                raise ConfigError(f"{file}: {table} key {path!r} cannot be swept: "
                                  f"{FIXED_PATHS[path]}")  # fmt: skip
        try:
            vdata = _variant_data(data, combo)
            _parse(vdata, name)
        except SnakeshapeError as exc:
            keys = ", ".join(repr(p) for p, _ in combo)
            vals = ", ".join(f"{p} = {v!r}" for p, v in combo)
            raise ConfigError(f"{file}: {table} key(s) {keys}: {vals}: {exc}") from None
        d = digest(vdata)
        if d in seen:  # the default itself, or a duplicate sample
            continue
        seen[d] = f"v{len(variants)}"
        variants.append(Variant(seen[d], combo, vdata))
    return Sweep(str(p), base, name, data, methods_t, tune, test, tuple(variants))


def _parse(data: dict[str, Any], name: str) -> Any:
    from snakeshape.experiments.scenario import scenario_from_dict

    return scenario_from_dict(data, name)


# ------------------------------------------------------------------ running
def _stats(results: dict[str, dict[str, Any]], seeds: Sequence[int], method: str, vid: str):
    rs = [results[f"{vid}/{trial_key(method, s)}"] for s in seeds
          if f"{vid}/{trial_key(method, s)}" in results]  # fmt: skip
    k = sum(1 for r in rs if r.get("crossed"))
    ci = wilson(k, len(rs))
    times = [r["time_s"] for r in rs if r.get("crossed")]
    return {"variant": vid, "trials": len(rs), "crossed": k,
            "rate": k / len(rs) if rs else 0.0, "low": ci.low, "high": ci.high,
            "mean_time_to_cross_s": float(np.mean(times)) if times else None,
            "by_seed": {int(r["seed"]): bool(r.get("crossed")) for r in rs}}  # fmt: skip


def rank(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Best first: success rate, then shorter mean time to cross; earlier (default) on ties."""

    def key(ir: tuple[int, dict[str, Any]]) -> tuple[float, float, int]:
        i, r = ir
        t = r["mean_time_to_cross_s"]
        return (-r["rate"], t if t is not None else math.inf, i)

    return [r for _, r in sorted(enumerate(rows), key=key)]


def run_sweep(
    path: str | Path,
    out: str | Path,
    backend: str = "process",
    workers: int = 1,
    address: str | None = None,
    retries: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) a sweep; write ``trials.csv`` (and ``.parquet``), ``summary.md``,
    ``summary.json`` and ``sweep.png`` to ``out``."""
    from snakeshape.experiments.backends import check_backend
    from snakeshape.experiments.study_figure import sweep_figure
    from snakeshape.experiments.tables import trial_row, write_table

    if isinstance(workers, bool) or not isinstance(workers, int) or workers <= 0:
        raise SnakeshapeError(f"--workers must be a positive integer, got {workers!r}")
    check_backend(backend, address)
    outp = check_out(out)
    sw = load_sweep(path)
    plan = {"sweep": sw.file, "plan_digest": sw.digest}
    check_plan(outp, "sweep.json", plan)
    hook = os.environ.get(EXIT_HOOK_ENV) or None
    by_id = {v.id: v for v in sw.variants}

    def jobs_for(vids: Sequence[str], seeds: Sequence[int]) -> dict[str, TrialSpec]:
        return {f"{v}/{trial_key(m, s)}": TrialSpec(by_id[v].data, sw.name, m, s, hook)
                for v in vids for m in sw.methods for s in seeds}  # fmt: skip

    def start() -> None:
        prepare_out(outp)
        write_json(outp / "sweep.json", {**plan, "base": sw.base, "methods": list(sw.methods),
                   "tune": list(sw.tune), "test": list(sw.test),
                   "variants": {v.id: dict(v.overrides) for v in sw.variants}})  # fmt: skip

    tdir = outp / "trials"
    run = (backend, workers, retries, address)
    tune_res, lost = run_trial_set(jobs_for(list(by_id), sw.tune), tdir, *run, "sweep: tune",
                                   progress, start)  # fmt: skip
    ranking = {m: rank([_stats(tune_res, sw.tune, m, v) for v in by_id]) for m in sw.methods}
    chosen = {m: ranking[m][0]["variant"] for m in sw.methods}
    test_ids = ["default", *sorted({c for c in chosen.values() if c != "default"})]
    test_res, lost2 = run_trial_set(jobs_for(test_ids, sw.test), tdir, *run, "sweep: test",
                                    progress)  # fmt: skip
    lost.update(lost2)
    test = {}
    for m in sw.methods:
        rows = [_stats(test_res, sw.test, m, "default")]
        if chosen[m] != "default":
            rows.append(_stats(test_res, sw.test, m, chosen[m]))
        comp = paired_comparison(rows[-1]["by_seed"], rows[0]["by_seed"])
        test[m] = {"chosen": chosen[m], "rows": rows, "chosen_vs_default": comp}
    table = []
    for stage, res in (("tune", tune_res), ("test", test_res)):
        for key, r in res.items():
            v = by_id[key.split("/", 1)[0]]
            table.append(trial_row(r, stage, v.id, v.describe))
    write_table(outp / "trials", table)
    for rows in ranking.values():
        for r in rows:
            r.pop("by_seed")
    for t in test.values():
        for r in t["rows"]:
            r.pop("by_seed")
    summary = {"sweep": sw.file, "base": sw.base, "methods": list(sw.methods),
               "tune_seeds": list(sw.tune), "test_seeds": list(sw.test),
               "variants": {v.id: {"overrides": dict(v.overrides), "label": v.label}
                            for v in sw.variants},
               "tune_ranking": ranking, "test": test, "lost": lost}  # fmt: skip
    write_json(outp / "summary.json", summary)
    (outp / "summary.md").write_text(sweep_markdown(summary), encoding="utf-8")
    labels = {v.id: v.label for v in sw.variants}
    fig_tune = {
        m: [
            {**r, "variant": labels[r["variant"]]}
            for r in sorted(ranking[m], key=lambda r: list(by_id).index(r["variant"]))
        ]
        for m in sw.methods
    }
    fig_test = {m: [{**r, "variant": "default" if r["variant"] == "default" else "chosen"}
                    for r in test[m]["rows"]] for m in sw.methods}  # fmt: skip
    sweep_figure(outp / "sweep.png", fig_tune, fig_test, f"sweep {Path(sw.file).name} on {sw.name}")
    return summary


def _seed_range(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}..{s[-1]}"
    return ", ".join(map(str, s[:6])) + (" …" if len(s) > 6 else "")


def sweep_markdown(summary: dict[str, Any]) -> str:
    """summary.md of a sweep: the tune ranking and the held-out comparison."""
    from snakeshape.experiments.tables import METHOD_NAMES, difference_cell, error_lines, rate_cell

    var = summary["variants"]

    def shown(vid: str) -> str:
        return var[vid]["label"] if vid == "default" else f"{vid}: {var[vid]['label']}"

    lines = [f"Sweep {Path(summary['sweep']).name} on {summary['base']}: {len(var)} variants, "
             f"tune seeds {_seed_range(summary['tune_seeds'])}, test seeds "
             f"{_seed_range(summary['test_seeds'])}", ""]  # fmt: skip
    for m in summary["methods"]:
        t = summary["test"][m]
        lines += [f"## {METHOD_NAMES.get(m, m)}", "",
                  "Tune seeds (ranked; optimistic for the winner):", "",
                  "| rank | variant | crossed (rate; 95 % CI) | mean time to cross |",
                  "| --- | --- | --- | --- |"]  # fmt: skip
        for i, r in enumerate(summary["tune_ranking"][m], 1):
            mt = r["mean_time_to_cross_s"]
            lines.append(f"| {i} | {shown(r['variant'])} | "
                         f"{rate_cell(r['crossed'], r['trials'], (r['low'], r['high']))} | "
                         f"{'–' if mt is None else f'{mt:.1f} s'} |")  # fmt: skip
        lines += ["", "Test seeds (held out):", "",
                  "| variant | crossed (rate; 95 % CI) | mean time to cross |",
                  "| --- | --- | --- |"]  # fmt: skip
        for r in t["rows"]:
            mt = r["mean_time_to_cross_s"]
            tag = "" if r["variant"] == "default" else "chosen "
            lines.append(f"| {tag}{shown(r['variant'])} | "
                         f"{rate_cell(r['crossed'], r['trials'], (r['low'], r['high']))} | "
                         f"{'–' if mt is None else f'{mt:.1f} s'} |")  # fmt: skip
        c = t["chosen_vs_default"]
        if t["chosen"] == "default":
            lines += ["", "The default ranked first on the tune seeds: nothing to compare.", ""]
        else:
            lines += ["", f"Chosen − default on the test seeds: {difference_cell(c)} "
                      f"(95 % CI), {c['only_first']} seeds only the chosen crossed, "
                      f"{c['only_second']} only the default; exact McNemar p = "
                      f"{c['p_value']:.3g}.", ""]  # fmt: skip
    lines += error_lines(summary.get("lost") or {})
    return "\n".join(lines) + "\n"
