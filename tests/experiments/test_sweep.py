"""Sweeps: file checks, variants, tune/test stages, same trial JSON on Ray, resume."""

import json
import textwrap

import pytest

from snakeshape.cli import main
from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.experiments.study import comparable
from snakeshape.experiments.sweep import load_sweep, rank, run_sweep
from tests.experiments.conftest import TINY

GOOD = f"""
base = "{TINY}"
methods = ["shape-shift", "auto"]
tune = [0, 1]
test = {{ first = 5, count = 2 }}

[grid]
autonomy.operator.lookahead = [0.1, 0.15]
"""


def _file(tmp_path, text, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_grid_variants_are_parsed_and_the_default_is_not_run_twice(tmp_path):
    sw = load_sweep(_file(tmp_path, GOOD))
    assert [v.id for v in sw.variants] == ["default", "v1"]  # 0.15 is the base value
    assert sw.variants[1].overrides == (("autonomy.operator.lookahead", 0.1),)
    assert sw.variants[1].data["autonomy"]["operator"]["lookahead"] == 0.1
    assert sw.variants[0].label == "default (lookahead=0.15)"
    assert sw.tune == (0, 1) and sw.test == (5, 6)
    quoted = GOOD.replace("autonomy.operator.lookahead", '"autonomy.operator.lookahead"')
    assert load_sweep(_file(tmp_path, quoted, "q.toml")).digest == sw.digest


def test_random_sample_is_seeded(tmp_path):
    text = GOOD.split("[grid]")[0] + textwrap.dedent("""
        [random]
        samples = 4
        seed = 7
        autonomy.operator.lookahead = { low = 0.1, high = 0.3 }
        autonomy.rule.window = [0.5, 1.0, 2.0]
        """)  # fmt: skip
    a, b = load_sweep(_file(tmp_path, text, "a.toml")), load_sweep(_file(tmp_path, text, "b.toml"))
    assert [v.overrides for v in a.variants] == [v.overrides for v in b.variants]
    for v in a.variants[1:]:
        look = dict(v.overrides)["autonomy.operator.lookahead"]
        assert 0.1 <= look <= 0.3 and dict(v.overrides)["autonomy.rule.window"] in (0.5, 1.0, 2.0)


BAD = [
    ("autonomy.operator.lookahed = [0.1]", "lookahed"),  # unknown key path
    ("autonomy.operatr.lookahead = [0.1]", "operatr"),
    ("autonomy.operator.lookahead = []", "non-empty list"),  # empty grid key
    ("", "[grid] is empty"),  # empty grid table
    ("autonomy.operator.lookahead = [-1.0]", "lookahead"),  # out of range, by the loader
    ("autonomy.operator.lookahead = ['far']", "lookahead"),
    ("robot.n = [3]", "robot"),  # robot is a name, not a table
    ("terrain.seed = [1, 2]", "cannot be swept"),
    ("autonomy.method = ['paper']", "cannot be swept"),
]


@pytest.mark.parametrize("line, needle", BAD)
def test_invalid_grid_names_the_file_and_key(tmp_path, line, needle):
    text = GOOD.split("[grid]")[0] + "[grid]\n" + line + "\n"
    with pytest.raises(ConfigError, match=r"sweep\.toml") as e:
        load_sweep(_file(tmp_path, text))
    assert needle in str(e.value)


@pytest.mark.parametrize(
    "old, new, needle",
    [("test = { first = 5, count = 2 }", "test = [1, 2]", "share 1 seed"),  # overlap
     ("tune = [0, 1]", "tune = []", "tune"), ("tune = [0, 1]", "tune = [0, -1]", "≥ 0"),
     ("tune = [0, 1]", "tune = [0, 0]", "twice"),
     ("test = { first = 5, count = 2 }", "test = { first = 5 }", "test"),
     ('methods = ["shape-shift", "auto"]', "methods = []", "methods"),
     ('methods = ["shape-shift", "auto"]', 'methods = ["magic"]', "unknown method"),
     ('methods = ["shape-shift", "auto"]', 'methods = ["auto"]\ncolour = 1', "colour"),
     (f'base = "{TINY}"', 'base = "nowhere"', "base"),
     (f'base = "{TINY}"', 'base = "flat"', "autonomy"),
     ("[grid]", "[random]\nsamples = 0\n[grid]", "exactly one")],
)  # fmt: skip
def test_invalid_sweep_file(tmp_path, old, new, needle):
    with pytest.raises(ConfigError, match=r"sweep\.toml") as e:
        load_sweep(_file(tmp_path, GOOD.replace(old, new)))
    assert needle in str(e.value)


def test_sweep_on_ray_and_processes_gives_the_same_trials_and_resumes(tmp_path, ray_local):
    # one tune and one test seed: every stage and both variants, half the trials
    small = GOOD.replace("tune = [0, 1]", "tune = [0]").replace("count = 2", "count = 1")
    sw = _file(tmp_path, small)
    s = run_sweep(sw, tmp_path / "proc", "process", 2, progress=False)
    run_sweep(sw, tmp_path / "ray", "ray", 2, progress=False)
    files = {}
    for name in ("proc", "ray"):
        files[name] = {str(p.relative_to(tmp_path / name)): comparable(json.loads(p.read_text()))
                       for p in (tmp_path / name / "trials").rglob("*.json")}  # fmt: skip
    assert files["proc"] == files["ray"]
    n_tune = 2 * 2 * 1  # variants × methods × seeds
    n_test = sum(1 * len(s["test"][m]["rows"]) for m in s["methods"])
    assert len(files["proc"]) == n_tune + n_test
    for m in s["methods"]:
        assert [r["variant"] for r in s["tune_ranking"][m]] != []
        assert s["test"][m]["chosen"] == s["tune_ranking"][m][0]["variant"]
        assert {r["variant"] for r in s["test"][m]["rows"]} == {"default", s["test"][m]["chosen"]}
    out = tmp_path / "proc"
    rows = (out / "trials.csv").read_text().splitlines()
    assert rows[0].startswith("stage,variant,overrides,method,seed,outcome,cause")
    assert len(rows) == 1 + n_tune + n_test
    assert {r.split(",")[0] for r in rows[1:]} == {"tune", "test"}
    md = (out / "summary.md").read_text()
    assert "Tune seeds" in md and "Test seeds (held out)" in md and "95 % CI" in md
    for f in ("summary.json", "sweep.png", "sweep.json", "trials.csv"):
        assert (out / f).exists()
    # Parquet is written where pandas and pyarrow are installed (an optional extra)
    assert (out / "trials.parquet").exists() == _have("pandas", "pyarrow")
    # resume: nothing reruns; a changed grid is refused
    stamps = {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.json")}
    assert run_sweep(sw, out, "process", 1, progress=False)["test"] == s["test"]
    assert stamps == {p: p.stat().st_mtime_ns for p in (out / "trials").rglob("*.json")}
    sw.write_text(small.replace("[0.1, 0.15]", "[0.1, 0.2]"))
    with pytest.raises(SnakeshapeError, match="another sweep"):
        run_sweep(sw, out, "process", 1, progress=False)


def test_rank_prefers_rate_then_time_then_the_default():
    rows = [{"variant": "default", "rate": 0.5, "mean_time_to_cross_s": 30.0},
            {"variant": "v1", "rate": 0.5, "mean_time_to_cross_s": 30.0},
            {"variant": "v2", "rate": 0.5, "mean_time_to_cross_s": 20.0},
            {"variant": "v3", "rate": 0.25, "mean_time_to_cross_s": 10.0},
            {"variant": "v4", "rate": 0.0, "mean_time_to_cross_s": None}]  # fmt: skip
    assert [r["variant"] for r in rank(rows)] == ["v2", "default", "v1", "v3", "v4"]


def test_sweep_cli_refuses_bad_input_before_creating_anything(tmp_path, capsys):
    out = tmp_path / "never"
    bad = _file(tmp_path, GOOD.replace("test = { first = 5, count = 2 }", "test = [0]"))
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "sweep.toml" in err and "tune and test share" in err
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    assert main(["sweep", str(_file(tmp_path, GOOD)), "--workers", "0", "--out", str(out)]) == 2
    assert not out.exists()


def test_example_sweep_file_loads():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    for p in sorted((root / "examples" / "sweeps").glob("*.toml")):
        sw = load_sweep(p)
        assert len(sw.variants) >= 2 and not set(sw.tune) & set(sw.test)


def _have(*modules: str) -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in modules)
