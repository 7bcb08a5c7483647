"""The console in a real headless browser (Debian chromium driven by Playwright).

The session runs with the default knowledge (``onboard``: estimated pose, sensed
map): the page shows the sensed map, the believed body, the true robot as a ghost.

Set SNAKESHAPE_CONSOLE_SCREENSHOT=docs/figures/console-recovery.png to write the
README's screenshot during the recovery.
"""

import os
import shutil
import time
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("viser")
pw = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]

pytestmark = pytest.mark.skipif(
    not (os.path.exists(CHROMIUM) or shutil.which("chromium")),
    reason="Debian's chromium is not installed (/usr/bin/chromium)",
)


def _wait(cond, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return time.monotonic() - t0
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module")
def console(tmp_path_factory):
    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession
    from snakeshape.experiments.scenario import load_scenario

    out = tmp_path_factory.mktemp("console")
    sc = load_scenario("stuck-initial")
    # with belly sensors: the page colours the links on the box from them
    sc = replace(sc, robot=replace(sc.robot, belly_sensors=True))
    session = ConsoleSession(sc, out, speed=6.0, report=False)
    app = ConsoleApp(session, "127.0.0.1", 0)
    with pw.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield app, session, browser
        browser.close()
    app.close()
    session.stop()


def _listening_addresses(port: int) -> set[str]:
    addrs = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(name):
            continue
        for line in Path(name).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            host, p = local.split(":")
            if int(p, 16) == port and state == "0A":  # LISTEN
                addrs.add(host)
    return addrs


def test_listens_on_loopback_only(console):
    app, _, _ = console
    addrs = _listening_addresses(app.port)
    if not addrs:
        pytest.skip("/proc/net/tcp not readable here")
    assert addrs == {"0100007F"}  # 127.0.0.1, nothing on 0.0.0.0 or another interface


def test_preview_and_execute_through_the_page_free_the_twin(console):
    from snakeshape.console.driver import SetHead
    from snakeshape.loop import HeadCommand

    app, session, browser = console
    page = browser.new_page(viewport={"width": 1400, "height": 860})
    page.goto(app.url)
    for name in ("Preview", "Execute", "Resume", "Suggest", "Take control"):
        page.get_by_role("button", name=name).wait_for(timeout=30_000)
    _wait(lambda: app.driver_id is not None, 10, "the page to drive")
    # the status line (re-rendered 5 times a second: polled, not waited on one node)
    _wait(lambda: page.get_by_text("knowledge: onboard").count() > 0, 10, "the knowledge mode")
    _wait(lambda: page.get_by_text("ground truth (display only").count() > 0, 10, "pose error")
    _wait(lambda: app.scene.map_known > 0, 20, "the sensed map on the page")
    assert app.scene.truth is not None and app.scene.truth.visible  # the true robot, a ghost
    session.send(SetHead(HeadCommand(0.05)))  # push against the box
    # the links on the box carry the robot (the page colours them); whether the stuck
    # detector sees it depends on the pose estimate (onboard odometry counts the
    # spinning wheels as travel): the oracle's detector is tested in test_driver
    _wait(lambda: sum(session.status.reading.belly_forces) > 20.0, 20, "the belly on the box")
    t0 = time.monotonic()
    page.get_by_role("button", name="Preview").click(force=True)
    t1 = time.monotonic()
    waited = _wait(lambda: app.last_preview is not None, 5, "the preview")
    print(
        f"click {t1 - t0:.2f} s, preview shown {waited:.2f} s after it, "
        f"preview computed in {app.last_preview.seconds:.2f} s"
    )
    assert app.last_preview.seconds < 1.0
    page.get_by_text("flags: none").wait_for(timeout=5000)
    page.get_by_role("button", name="Execute").click(force=True)
    _wait(lambda: session.status.mode == "local", 5, "local control")
    _wait(lambda: sum(session.feed.frame.reading.belly_forces) < 0.5, 15, "belly force to zero")
    shot = os.environ.get("SNAKESHAPE_CONSOLE_SCREENSHOT")
    if shot:
        for b in page.locator("button.mantine-Notification-closeButton").all():
            b.click()
        time.sleep(1.5)
        page.screenshot(path=shot)
    t_exec = session.status.t
    _wait(lambda: session.status.t > t_exec + 8.0, 20, "the local motion")
    page.get_by_role("button", name="Resume").click(force=True)
    _wait(lambda: session.status.mode == "shape_shift", 5, "shape shift")
    d0 = session.driver.travel.distance
    _wait(lambda: session.driver.travel.distance > d0 + 0.1, 20, "resumed travel")
    kinds = [e.kind.value for e in session.driver.events]
    assert kinds[-2:] == ["recover", "resume"]
    page.close()


def test_closed_page_does_not_stop_the_loop(console):
    app, session, browser = console
    page = browser.new_page()
    page.goto(app.url)
    page.get_by_role("button", name="Take control").click(force=True)
    _wait(lambda: len(app.tabs) >= 1, 10, "the tab")
    k0 = session.status.k
    page.close()
    _wait(lambda: session.status.k > k0 + 20, 10, "periods after the page closed")
    assert session.alive and session.failure is None
    assert session.status.head.v_c == 0.0 or app.driver_id is not None  # deadman when it drove


def test_no_share_control_on_the_page(console):
    import re

    app, _, browser = console
    page = browser.new_page()
    page.goto(app.url)
    page.get_by_role("button", name="Take control").wait_for(timeout=30_000)
    assert page.get_by_role("button", name=re.compile("share", re.I)).count() == 0
    assert page.get_by_text(re.compile("share", re.I)).count() == 0
    page.close()


def test_remote_console_needs_the_token(console, tmp_path):
    """Beyond loopback (127.0.0.2 here, a stand-in address outside the loopback names)
    the page without the token gets nothing: no controls, no scene; with it, controls."""
    from snakeshape.console.app import ConsoleApp
    from snakeshape.console.session import ConsoleSession
    from snakeshape.experiments.scenario import load_scenario

    _, _, browser = console  # one Playwright per thread: the module's browser
    session = ConsoleSession(load_scenario("flat"), tmp_path, report=False)
    app = ConsoleApp(session, "127.0.0.2", 0)
    try:
        gate = app.served.gate
        assert gate is not None and app.url.endswith(f"/?token={gate.token}")
        assert _listening_addresses(int(app.server.get_port())) <= {"0100007F"}  # viser: loopback
        bare = browser.new_page()
        resp = bare.goto(f"http://127.0.0.2:{app.port}/")
        assert resp is not None and resp.status == 403
        assert "access token" in bare.content()
        assert bare.get_by_role("button").count() == 0
        wrong = bare.goto(f"http://127.0.0.2:{app.port}/?token=guess")
        assert wrong is not None and wrong.status == 403
        bare.close()
        assert app.tabs == {}  # nothing reached the console
        page = browser.new_page()
        page.goto(app.url)
        page.get_by_role("button", name="Take control").wait_for(timeout=30_000)
        _wait(lambda: len(app.tabs) == 1, 10, "the tab with the token")
        page.close()
        assert gate.refused >= 2
    finally:
        app.close()
        session.stop()
