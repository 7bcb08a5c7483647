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


from snakeshape.console.driver import Pause, Run, SetHead  # noqa: E402
from snakeshape.loop import HOLD  # noqa: E402


def _field(page, label):
    """The text input under a recovery field's label."""
    return page.get_by_text(label, exact=True).locator("xpath=following::input[1]")


def _drive(app, page):
    # generous: with both cores of a 2-core machine busy, the page's first render in
    # software WebGL took over 30 s
    take = page.get_by_role("button", name="Take control")
    take.wait_for(timeout=90_000)
    take.click(force=True, timeout=90_000)
    _wait(lambda: app.driver_id is not None, 20, "the page to drive")


def test_recovery_fields_keep_what_is_typed_and_block_bad_plans(console):
    """A typed minus sign stays; an invalid wheel pair is marked at the field with a
    sentence and blocks Preview and Execute until fixed; a target below Σ_base cannot be
    confirmed and the page says why."""
    app, session, browser = console
    page = browser.new_page(viewport={"width": 1400, "height": 860})
    page.goto(app.url)
    _drive(app, page)
    z = _field(page, "p_st z (Σ_base) [m]")
    z.fill("")
    z.press_sequentially("-0.05", delay=60)
    _wait(lambda: app.desk.target_point[2] == -0.05, 10, "p_st z = -0.05 in the desk")
    assert z.input_value() == "-0.05"
    front = _field(page, "Front-end wheel")
    front.fill("7")  # rear is 7: not a part
    page.get_by_text("front < rear", exact=False).wait_for(timeout=10_000)
    execute = page.get_by_role("button", name="Execute")
    assert execute.is_disabled() and page.get_by_role("button", name="Preview").is_disabled()
    n_events = len(session.driver.events)
    execute.click(force=True)
    time.sleep(0.5)
    assert len(session.driver.events) == n_events and session.status.mode == "shape_shift"
    front.fill("3")
    _wait(lambda: not app._problems, 10, "the fixed field")
    _wait(lambda: page.get_by_text("front < rear").count() == 0, 10, "the mark cleared")
    _wait(lambda: not execute.is_disabled(), 10, "Execute enabled")
    page.get_by_text("Confirm flagged plan").click()
    execute.click(force=True)
    page.get_by_text("target_below_base cannot be confirmed", exact=False).first.wait_for(
        timeout=10_000
    )
    assert session.status.mode == "shape_shift"
    z.fill("0.25")
    _wait(lambda: app.desk.target_point[2] == 0.25, 10, "p_st z back to 0.25")
    page.close()


def test_keys_and_status_reach_across_the_page_in_time(console):
    """Key press to the head command in the session, and the session's state to the page,
    measured while the scene streams (medians printed). The browser's own redraw in
    software WebGL (swiftshader, no GPU) holds its key events and DOM updates back: on
    a 2-core machine key to command measured 0.5-1.2 s with the scene streaming and
    0.2-0.8 s with it static, state to page 0.6-1.4 s and about 0.1 s (3.8 s with both
    cores busy with other work). The bounds here (5 s) catch a page that falls many
    seconds behind; the goals of a page with a GPU (0.2 s, 0.5 s) cannot be measured
    on this machine."""
    app, session, browser = console
    page = browser.new_page(viewport={"width": 1400, "height": 860})
    page.goto(app.url)
    _drive(app, page)
    page.mouse.click(900, 500)  # focus the page (the scene)
    delays = []
    for key in ("ArrowUp", "ArrowDown") * 3:
        v0 = session.status.head.v_c
        t0 = time.monotonic()
        page.keyboard.press(key)
        _wait(lambda v0=v0: session.status.head.v_c != v0, 5, f"{key} applied")
        delays.append(time.monotonic() - t0)
    shown = []
    for cmd, word in ((Pause(), "paused"), (Run(), "running")) * 2:
        session.send(cmd)
        _wait(lambda word=word: session.status.paused == (word == "paused"), 5, word)
        shown.append(_wait(lambda word=word: page.get_by_text(f"· {word}").count() > 0, 20,
                           f"'{word}' on the page"))  # fmt: skip
    key_ms, page_ms = 1e3 * sorted(delays)[2], 1e3 * sorted(shown)[1]
    print(f"key to command: median {key_ms:.0f} ms; state to page: median {page_ms:.0f} ms")
    assert key_ms < 5000.0 and page_ms < 5000.0
    session.send(SetHead(HOLD))
    page.close()


def test_further_parts_are_typed_previewed_and_executed_together(console):
    """The operator types a second part in *Further parts*; a bad entry is marked and
    blocks Preview; a good one is previewed with the first part and executed as two
    parts at once in one controller; Resume returns to shape shift."""
    app, session, browser = console
    page = browser.new_page(viewport={"width": 1400, "height": 860})
    page.goto(app.url)
    _drive(app, page)
    session.send(SetHead(HOLD))
    _field(page, "Front-end wheel").fill("1")
    _field(page, "Rear-end wheel").fill("4")
    _wait(lambda: (app.desk.part.front_wheel, app.desk.part.rear_wheel) == (1, 4), 10, "1-4")
    more = _field(page, "Further parts")
    more.fill("5-8")  # no target
    page.get_by_text("needs a target", exact=False).wait_for(timeout=10_000)
    assert page.get_by_role("button", name="Preview").is_disabled()
    more.fill("5-8 @ 0.09, 0, 0.25")
    _wait(lambda: not app._problems and len(app.desk.more) == 1, 10, "the second part")
    part, target = app.desk.more[0]
    assert (part.front_wheel, part.rear_wheel) == (5, 8) and target == (0.09, 0.0, 0.25)
    page.get_by_role("button", name="Preview").click(force=True)
    _wait(lambda: app.last_preview is not None and len(app.last_preview.more) == 1, 10,
          "the two-part preview")  # fmt: skip
    flags = app.last_preview.flags
    assert "target_below_base" not in flags  # the one flag that cannot be confirmed
    if bool(flags) != bool(app.confirm.value):  # an earlier test may have ticked it
        page.get_by_text("Confirm flagged plan").click()
        _wait(lambda: bool(app.confirm.value) == bool(flags), 10, "the confirmation")
    page.get_by_role("button", name="Execute").click(force=True)
    _wait(lambda: session.status.mode == "local", 10, "local control")
    parts = [(p.front_wheel, p.rear_wheel) for p in session.feed._ctl.parts]
    assert parts == [(1, 4), (5, 8)]  # one controller, both parts
    recover = [e for e in session.driver.events if e.kind.value == "recover"][-1]
    assert recover.detail == "1-4+5-8"
    page.get_by_role("button", name="Resume").click(force=True)
    _wait(lambda: session.status.mode == "shape_shift", 10, "shape shift")
    more.fill("")
    _field(page, "Front-end wheel").fill("3")
    _field(page, "Rear-end wheel").fill("7")
    _wait(lambda: not app.desk.more and app.desk.part.front_wheel == 3, 10, "one part again")
    page.close()
