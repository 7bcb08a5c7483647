"""The page templates: autoescaped, strict about missing values, all in use and shipped."""

from __future__ import annotations

import fnmatch
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jinja2
import pytest
from markupsafe import Markup

from snakeshape.experiments.scenario import load_scenario
from snakeshape.report import render
from snakeshape.report.html import (
    run_page_context,
    study_page_context,
    write_run_page,
    write_study_page,
)
from snakeshape.results import Outcome, RunMetrics

SCRIPT = "<script>alert(1)</script>"
ESCAPED = "&lt;script&gt;alert(1)&lt;/script&gt;"
TEMPLATES = Path(render.__file__).parent / render.TEMPLATE_DIR


class _Result(NamedTuple):
    metrics: RunMetrics


def _metrics(**kw: object) -> RunMetrics:
    return RunMetrics("flat", "scripted", Outcome.FAILED, False, None, None, None, 1.0, 2.0, **kw)  # type: ignore[arg-type]


def _summary(text: str) -> dict[str, object]:
    return {
        "scenario": text,
        "methods": [text],
        "note": text,
        "per_method": {text: {"trials": 2, "crossed": 1, "failures": {text: 1}, text: 3}},
    }


class _Recording(jinja2.PackageLoader):
    """The package's loader, noting each template it loads."""

    def __init__(self) -> None:
        super().__init__("snakeshape.report", render.TEMPLATE_DIR)
        self.loaded: set[str] = set()

    def get_source(
        self, environment: jinja2.Environment, template: str
    ) -> tuple[str, str, Callable[[], bool] | None]:
        self.loaded.add(template)
        return super().get_source(environment, template)


def test_values_are_escaped(tmp_path: Path) -> None:
    run = write_run_page(
        _Result(_metrics(error=SCRIPT)),  # type: ignore[arg-type]
        load_scenario("flat"),
        tmp_path,
        command=SCRIPT,
    )
    study = write_study_page(_summary(SCRIPT), tmp_path, tmp_path, command=SCRIPT)
    for page in (run, study):
        text = page.read_text(encoding="utf-8")
        assert "<script" not in text
        assert ESCAPED in text


def test_autoescape_is_on_and_markup_is_the_way_in() -> None:
    env = render.environment()
    assert all(env.autoescape(name) for name in env.list_templates())  # type: ignore[operator]
    table = env.get_template("macros.html.j2").module.table  # type: ignore[attr-defined]
    assert ESCAPED in str(table([[SCRIPT]]))
    assert "<td><b>bold</b></td>" in str(table([[Markup("<b>bold</b>")]]))


def test_missing_value_raises(tmp_path: Path) -> None:
    ctx = study_page_context(_summary("s"), tmp_path, None, None, None)
    del ctx["facts"]
    with pytest.raises(jinja2.UndefinedError, match="facts"):
        render.render("study.html.j2", **ctx)
    ctx = run_page_context(_metrics(), load_scenario("flat"), tmp_path, "cmd", False, None)
    del ctx["badge"]
    with pytest.raises(jinja2.UndefinedError, match="badge"):
        render.render("run.html.j2", **ctx)


def test_every_template_is_used(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    loader = _Recording()
    env = render.make_environment(loader)
    monkeypatch.setattr(render, "environment", lambda: env)
    write_run_page(_Result(_metrics()), load_scenario("flat"), tmp_path)  # type: ignore[arg-type]
    write_study_page(_summary("s"), tmp_path, tmp_path)
    on_disk = {p.name for p in TEMPLATES.iterdir()}
    assert on_disk == set(env.list_templates())
    assert loader.loaded == on_disk


def test_templates_are_package_data() -> None:
    pyproject = Path(__file__).parents[2] / "pyproject.toml"
    data = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"]["setuptools"]
    patterns = data["package-data"]["snakeshape"]
    for p in TEMPLATES.iterdir():
        rel = p.relative_to(TEMPLATES.parents[1]).as_posix()
        assert any(fnmatch.fnmatch(rel, pat) for pat in patterns), rel
