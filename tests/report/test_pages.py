"""Run and study pages: valid HTML, links to files that exist, render in Chromium."""

from __future__ import annotations

import contextlib
import dataclasses
import html
import json
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.report.figures import check_formats, event_markers, moving_joints
from snakeshape.report.html import wilson_interval, write_run_page, write_study_page
from snakeshape.report.run_report import write_report

VOID = {"meta", "img", "br", "hr", "link", "input", "source", "col", "wbr"}
CHROMIUM = "/usr/bin/chromium"


class Checker(HTMLParser):
    """Tag balance, ids, and every href/src."""

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.links: list[str] = []
        self.tags: dict[str, int] = {}
        self.doctype = False

    def handle_decl(self, decl: str) -> None:
        self.doctype = decl.lower() == "doctype html"

    def handle_starttag(self, tag, attrs) -> None:
        self.tags[tag] = self.tags.get(tag, 0) + 1
        for k, v in attrs:
            if k in ("href", "src", "poster") and v is not None:
                self.links.append(v)
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag) -> None:
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()


def check_page(page: Path) -> Checker:
    c = Checker()
    c.feed(page.read_text(encoding="utf-8"))
    c.close()
    assert c.doctype
    assert not c.errors, c.errors
    assert not c.stack, f"unclosed {c.stack}"
    for link in c.links:
        assert not link.startswith(("http:", "https:", "//")), f"{link}: needs the network"
        if link.startswith(("data:", "#")):
            continue
        assert (page.parent / link).is_file(), f"{page.name} links to missing {link}"
    return c


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stuck")
    sc = load_scenario("stuck-initial")
    res = run_scenario(sc, out, video=False)
    files = write_report(res, sc, out, formats=("png", "svg"))
    assert {f.name for f in files} >= {"progress.png", "progress.svg", "fig9b_error.png",
                                       "body_shapes.png", "joint_angles.svg"}  # fmt: skip
    # the same run as if it had made a video (a stand-in file)
    (out / "run.mp4").write_bytes(b"\0" * 64)
    res = dataclasses.replace(res, metrics=dataclasses.replace(res.metrics, video="run.mp4"))
    write_run_page(res, sc, out, ["snakeshape", "run", "stuck-initial", "--out", str(out)])
    return out


def test_run_page_structure_and_links(run_dir: Path) -> None:
    page = run_dir / "report.html"
    c = check_page(page)
    text = html.unescape(page.read_text())
    assert c.tags.get("img", 0) == 5 and c.tags.get("video") == 1
    for s in ("Outcome and key metrics", "Events", "Figures", "Settings", "Phases",
              "snakeshape run stuck-initial", 'name = "stuck-initial"', "[[phases]]"):  # fmt: skip
        assert s in text, s
    assert "succeeded" in text
    assert 'href="progress.svg"' in text


def test_run_page_without_files_links_nothing_missing(run_dir: Path, tmp_path: Path) -> None:
    for f in ("metrics.json", "progress.png"):
        shutil.copy(run_dir / f, tmp_path / f)
    from snakeshape.results import RunMetrics

    m = RunMetrics.from_json(json.loads((run_dir / "metrics.json").read_text()))
    res = type("R", (), {"metrics": m})()
    page = write_run_page(res, load_scenario("stuck-initial"), tmp_path, embed=True)  # type: ignore[arg-type]
    c = check_page(page)
    assert c.tags.get("img") == 1 and "video" not in c.tags
    assert "data:image/png;base64," in page.read_text()


def _chromium_screenshot(page: Path, png: Path) -> np.ndarray:
    sync = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM}")
    args = ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
            "--disable-background-networking", "--no-first-run"]  # fmt: skip
    with sync.sync_playwright() as p:
        try:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=args)
        except Exception as exc:  # a Chromium that cannot start here
            pytest.skip(f"Chromium does not start: {exc}")
        try:
            tab = browser.new_page(viewport={"width": 1200, "height": 900})
            tab.goto(page.resolve().as_uri())
            tab.wait_for_load_state("load")
            with contextlib.suppress(Exception):  # wait on state: every image decoded
                tab.wait_for_function(
                    "[...document.images].every(i => i.complete && i.naturalWidth > 0)",
                    timeout=15_000,
                )
            broken = tab.evaluate(
                "[...document.images].filter(i => !i.complete || i.naturalWidth === 0).length"
            )
            assert broken == 0, f"{broken} image(s) did not load"
            tab.screenshot(path=str(png), full_page=False)
        finally:
            browser.close()
    from matplotlib.image import imread

    return np.asarray(imread(png))


def test_run_page_renders_in_chromium(run_dir: Path, tmp_path: Path) -> None:
    img = _chromium_screenshot(run_dir / "report.html", tmp_path / "shot.png")
    assert img.shape[0] >= 800 and img.shape[1] >= 1000
    rgb = img[..., :3]
    assert rgb.std() > 0.05, "blank screenshot"
    assert (rgb.min(axis=2) < 0.3).mean() > 0.005, "no dark text or lines"


def test_event_numbers_and_consecutive_recoveries() -> None:
    ev = [(1.0, "stuck", "4-5"), (1.0, "no feasible plan", ""), (3.0, "stuck", "6-7"),
          (3.0, "recover", "4-8"), (9.0, "resume", ""), (12.0, "recover", "2-6")]  # fmt: skip
    mk = event_markers(ev)
    assert [m.number for m in mk] == [1, 2, 3, 4]
    assert "recovery 1: wheels 4-8" in mk[1].text and "recovery 2: wheels 2-6" in mk[3].text
    assert "no feasible plan" in mk[0].text and "recovery" not in mk[0].text


def test_formats_and_still_joints(robot) -> None:
    assert check_formats("png,SVG, pdf") == ("png", "svg", "pdf")
    with pytest.raises(SnakeshapeError, match="allowed: png, svg, pdf"):
        check_formats(("png", "jpeg"))
    psi = np.zeros((10, robot.n_joints))
    psi[:, 5] = np.linspace(0, 0.5, 10)
    psi[:, 2] = 0.001
    assert moving_joints(robot, psi) == [6]


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(48, 50)
    assert lo == pytest.approx(0.8654, abs=1e-3) and hi == pytest.approx(0.9890, abs=1e-3)


def test_study_page(tmp_path: Path) -> None:
    trials = tmp_path / "trials"
    (trials / "auto-0").mkdir(parents=True)
    (trials / "auto-0" / "metrics.json").write_text("{}")
    (trials / "auto-0" / "report.html").write_text("<!DOCTYPE html><html></html>")
    (trials / "paper-0.json").write_text("{}")
    (tmp_path / "study.png").write_bytes((Path(__file__).parent / "__init__.py").read_bytes())
    summary = {
        "scenario": "belly-random", "trials": 50, "first_seed": 0,
        "methods": ["auto", "paper"], "new_key": {"x": 1},
        "per_method": {
            "auto": {"trials": 50, "crossed": 48, "success_rate": 0.96, "stuck_events": 70,
                     "recoveries": 60, "failures": {"tipped over": 2}, "median_time_s": 41.5},
            "paper": {"trials": 50, "crossed": 47, "success_rate": 0.94, "stuck_events": 80,
                      "recoveries": 66, "failures": {"recoveries exhausted": 3},
                      "ci95": [0.84, 0.98]},
        },
    }  # fmt: skip
    page = write_study_page(summary, tmp_path, trials)
    c = check_page(page)
    text = page.read_text()
    assert "87% – 99%" in text  # Wilson for auto (48/50)
    assert "84% – 98%" in text  # given for paper
    assert "tipped over" in text and "recoveries exhausted" in text and "median_time_s" in text
    assert sum(1 for x in c.links if x.startswith("trials/")) == 3
