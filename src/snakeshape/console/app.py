"""The console's web page (viser): scene, driving, recovery, status, one driver at a time.

:class:`ConsoleApp` serves a :class:`~snakeshape.console.session.ConsoleSession`.
Its handlers only queue commands for the loop or run the kinematic preview and
the planner (milliseconds, off the loop's thread); a publisher thread takes the
session's latest frame, at most 20 times a second, and updates the scene, the
status and the live plots, so the loop never waits for a page.

The scene shows what the robot knows (the believed body, the sensed map, the
oracle's boxes, or only the floor for the blind robot) and, for the operator
only, the ground truth: the true robot as a ghost, the true terrain on request and
the pose error, labelled ground truth. Every check the page runs (Suggest,
Preview, Execute, the dragged target point) reads the driver's belief of the
period (:attr:`~snakeshape.console.driver.ConsoleStatus.belief`), never the truth.

Several tabs may watch; one drives. The first tab to connect drives; another tab
takes over with *Take control*; inputs from the others are refused and undone.
When the driving tab closes, the manual head command drops to zero (the robot
holds) and nobody drives until a tab takes control.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from functools import partial
from typing import Any

import numpy as np

from snakeshape.autonomy.planner import wheels_text
from snakeshape.console.driver import (
    ConsoleCommand,
    Pause,
    Release,
    Reset,
    Resume,
    Run,
    SetAutonomous,
    SetHead,
    SetSpeed,
    Step,
)
from snakeshape.console.inputs import (
    AXES,
    MORE_FIELD,
    format_metres,
    format_more_parts,
    read_plan_inputs,
)
from snakeshape.console.plots import scales
from snakeshape.console.recovery import PagePreview, RecoveryDesk
from snakeshape.console.scene import TwinScene, moved_body
from snakeshape.console.session import ConsoleSession
from snakeshape.errors import SnakeshapeError
from snakeshape.loop import HOLD, HeadCommand
from snakeshape.remote.serve import open_viser

SCENE_HZ = 20.0  # the publisher's rate (status and alerts at half of it)
FRAME_HZ = 10.0  # scene frames at most this often (each costs the browser a redraw)
PLOT_SECONDS = 30.0
KNOWLEDGE_TEXT = {
    "onboard": "onboard (sensed map, estimated pose)",
    "oracle": "oracle (exact terrain and pose: an upper bound)",
    "blind": "blind (flat ground assumed, estimated pose)",
}


def _initial_part(session: ConsoleSession) -> tuple[int, int, Any]:
    """The scenario's first local phase (part and settings), else wheels 3-7 (Exp. 4.1)."""
    sc = session.scenario
    for p in sc.phases:
        if p.mode == "local" and p.local is not None:
            return p.front_wheel, p.rear_wheel, p.local
    a = session.autonomy.planner.base
    n = sc.robot.n_wheels
    front = min(3, max(1, n - 5))
    return front, min(front + 4, n - 1), a


class ConsoleApp:
    """The page for one session.

    Args:
        session: the session (started here if not yet).
        host, port: where to listen (port 0: any free port).
        start_running: run the twin at once; by default it waits paused until the first
            page connects (nobody watches a robot that nobody sees).
    """

    def __init__(self, session: ConsoleSession, host: str = "127.0.0.1", port: int = 8080,
                 start_running: bool = False):  # fmt: skip
        self.session = session
        sc = session.scenario
        self.robot = sc.robot
        front, rear, base = _initial_part(session)
        self.desk = RecoveryDesk(sc.robot, base, front, rear, session.autonomy.planner)
        self.server, self.served = open_viser(host, port, "snakeshape console")
        self.host, self.port = host, self.served.port
        self.rule = session.autonomy.rule
        self.knowledge = session.knowledge
        oracle = self.knowledge == "oracle"  # the oracle knows the boxes; the others do not
        self.scene = TwinScene(self.server.scene, sc.robot, sc.terrain if oracle else None,
                               sc.sim, self.rule.belly_force,
                               truth_terrain=None if oracle or session.hardware is not None
                               else sc.terrain,
                               ghost=True)  # fmt: skip
        self.pose_error = math.nan  # ground truth, for the operator only
        hx, hy, _ = sc.head_position
        cx = hx - 0.5 * sc.robot.body_length
        self.server.initial_camera.position = (cx + 0.5, hy - 1.5, 0.75)
        self.server.initial_camera.look_at = (cx + 0.3, hy, 0.05)
        self.driver_id: int | None = None
        self.tabs: dict[int, int] = {}  # client id -> tab number
        self._lock = threading.Lock()
        self._dragging = False
        self._stop = threading.Event()
        self._preview: PagePreview | None = None
        self._messages: deque[str] = deque(maxlen=6)
        self._problems: dict[str, str] = {}  # recovery field -> what is wrong with it
        self._followed: np.ndarray | None = None  # the head position the cameras follow
        self._alerted = 0  # the last alert of this run's driver shown
        self._alert_driver: Any = None
        n = int(PLOT_SECONDS * SCENE_HZ)
        self._t: deque[float] = deque(maxlen=n)
        self._belly: deque[float] = deque(maxlen=n)
        self._dc: deque[float] = deque(maxlen=n)
        self._frames = 0
        self._build_gui()
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        # the twin holds until a page is there to see it (a real robot: see Run)
        self._hold_for_page = not start_running and session.hardware is None
        if self._hold_for_page:
            session.send(Pause())
        if not session.alive and not session.done.is_set():
            session.start()
        # warm the preview (first call compiles kernels) off every thread that matters
        threading.Thread(target=self._warm, daemon=True).start()
        self._publisher = threading.Thread(target=self._publish_loop, name="console-scene",
                                           daemon=True)  # fmt: skip
        self._publisher.start()

    @property
    def last_preview(self) -> PagePreview | None:
        """The preview shown on the page (None until one ran, or after a reset)."""
        return self._preview

    @property
    def url(self) -> str:
        """The page's address (with the access token behind the gate)."""
        return self.served.url

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        import viser.uplot as up

        gui: Any = self.server.gui  # handles typed loosely: viser's value setters confuse mypy
        r = self.robot
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False,
                            show_share_button=False)  # fmt: skip
        self.status_md = gui.add_markdown("starting…")
        self.owner_md = gui.add_markdown("nobody drives")
        self.take = gui.add_button("Take control", color="teal")
        self.take.on_click(self._on_take)
        # the e-stop: any tab may press it (a watcher too); only the driving tab releases
        self.estop_btn = gui.add_button("E-STOP (Esc)", color="red")
        self.estop_btn.on_click(partial(self._on_estop, source="E-STOP button"))
        self.release_btn = gui.add_button("Release e-stop", color="gray")
        self.release_btn.on_click(self._on_release)
        with gui.add_folder("Drive"):
            self.operator = gui.add_dropdown("Operator", ("manual", "autonomous"),
                                             initial_value="manual")  # fmt: skip
            self.v_c = gui.add_slider("Head speed v_c [m/s]", -0.1, 0.1, 0.005, 0.0)
            ky = math.floor(r.max_yaw_curvature * 20) / 20
            kp = math.floor(r.max_pitch_curvature * 20) / 20
            self.kappa_y = gui.add_slider("Yaw curvature κ_y [1/m]", -ky, ky, 0.05, 0.0)
            self.kappa_p = gui.add_slider("Pitch curvature κ_p [1/m]", -kp, kp, 0.05, 0.0)
            self.roll = gui.add_slider("Roll θ (Eq. 2) [rad]", -1.5, 1.5, 0.05, 0.0)
            self.stop_head = gui.add_button("Stop head", color="gray")
            self.run_btn = gui.add_button_group("Run", ("Pause", "Run", "Step", "Reset"))
            self.speed = gui.add_slider("Speed × real time", 0.25, 20.0, 0.25, self.session.speed)
            self.follow = gui.add_checkbox("Camera follows the robot", True)
        with gui.add_folder("Recovery"):
            # text fields: what the operator types stays as typed (inputs.py reads them)
            tp = self.desk.target_point
            self.front = gui.add_text("Front-end wheel", str(self.desk.part.front_wheel))
            self.rear = gui.add_text("Rear-end wheel", str(self.desk.part.rear_wheel))
            self.target = tuple(
                gui.add_text(f"p_st {a} (Σ_base) [m]", format_metres(v))
                for a, v in zip(AXES, tp, strict=True)
            )
            # several parts at once: "5-8 @ 0.09, 0, 0.25; ..." (empty: one part)
            self.more = gui.add_text(MORE_FIELD, format_more_parts(self.desk.more),
                                     hint="wheels @ x, y, z; ... (empty: one part)")  # fmt: skip
            self.inputs_md = gui.add_markdown("")  # what is wrong with a field, in a sentence
            self.suggest_btn = gui.add_button("Suggest", color="violet")
            self.preview_btn = gui.add_button("Preview", color="blue")
            self.confirm = gui.add_checkbox("Confirm flagged plan", False)
            self.execute_btn = gui.add_button("Execute", color="orange")
            self.resume_btn = gui.add_button("Resume", color="green")
            self.preview_md = gui.add_markdown("no preview yet")
            t0 = np.zeros(2)
            self.preview_plot = gui.add_uplot(
                (t0, t0, t0),
                (up.Series(label="t [s]"), up.Series(label="d_c [m]", stroke="orange", scale="m"),
                 up.Series(label="V2", stroke="steelblue", scale="v2")),
                title="preview: d_c and V2", height=150,
                scales={"x": up.Scale(time=False), "v2": up.Scale(distr=3)},
            )  # fmt: skip
        with gui.add_folder("Status"):
            self.belly_plot = gui.add_uplot(
                (t0, t0), (up.Series(label="t [s]"), up.Series(label="belly force [N]",
                                                               stroke="red")),
                title="belly contact force", height=130, scales=scales(y=t0),
            )  # fmt: skip
            self.dc_plot = gui.add_uplot(
                (t0, t0), (up.Series(label="t [s]"), up.Series(label="d_c [m]", stroke="orange")),
                title="d_c (local control)", height=130, scales=scales(y=t0),
            )  # fmt: skip
            self.errors_md = gui.add_markdown("")
        with gui.add_folder("Ground truth (display only)", expand_by_default=False):
            self.show_ghost = gui.add_checkbox("True robot (ghost)", True)
            self.show_terrain = gui.add_checkbox("True terrain (wireframe)", False,
                                                 disabled=self.knowledge == "oracle")  # fmt: skip
        self.show_terrain.on_update(
            lambda _: self.scene.show_truth_terrain(bool(self.show_terrain.value))
        )
        for h in (self.v_c, self.kappa_y, self.kappa_p, self.roll):
            h.on_update(self._on_head)
        self.stop_head.on_click(self._on_stop_head)
        self.run_btn.on_click(self._on_run)
        self.speed.on_update(self._on_speed)
        self.operator.on_update(self._on_operator)
        for h in (self.front, self.rear, *self.target, self.more):
            h.on_update(self._on_input)
        self.suggest_btn.on_click(self._on_suggest)
        self.preview_btn.on_click(self._on_preview)
        self.execute_btn.on_click(self._on_execute)
        self.resume_btn.on_click(self._on_resume)
        if self.scene.target is not None:
            self.scene.target.on_update(self._on_drag)
        # the keyboard: arrows steer and set the speed, space stops the head
        for key, label, fn in (
            ("arrowup", "Faster", lambda: self._nudge(self.v_c, +1)),
            ("arrowdown", "Slower", lambda: self._nudge(self.v_c, -1)),
            ("arrowleft", "Turn left", lambda: self._nudge(self.kappa_y, +1)),
            ("arrowright", "Turn right", lambda: self._nudge(self.kappa_y, -1)),
            ("s", "Stop head", self._stop_all),
        ):
            hot = gui.add_command(label, hotkey=key)
            hot.on_trigger(partial(self._guarded, fn=fn))
        esc = gui.add_command("E-STOP", hotkey="escape")
        esc.on_trigger(partial(self._on_estop, source="Escape key"))

    # ------------------------------------------------------------ clients
    def _on_connect(self, client: Any) -> None:
        with self._lock:
            self.tabs[client.client_id] = len(self.tabs) + 1 if not self.tabs else max(
                self.tabs.values()) + 1  # fmt: skip
            if self.driver_id is None:
                self.driver_id = client.client_id
            first = self._hold_for_page
            self._hold_for_page = False
        if first:
            self.session.send(Run())
            self._say("the first page connected: the twin runs")
        self._refresh_owner()

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            self.tabs.pop(client.client_id, None)
            was_driver = self.driver_id == client.client_id
            if was_driver:
                self.driver_id = None
        if was_driver:  # deadman: the driving tab is gone, hold the robot
            self.session.send(SetHead(HOLD))
            self._set_head_widgets(HOLD)
            self._say("the driving tab closed: head stopped; press Take control to drive")
        self._refresh_owner()

    def _on_take(self, event: Any) -> None:
        if event.client_id is None:
            return
        with self._lock:
            self.driver_id = event.client_id
        self._refresh_owner()

    def _refresh_owner(self) -> None:
        with self._lock:
            d = self.driver_id
            tabs = dict(self.tabs)
        who = f"tab {tabs[d]}" if d in tabs else "nobody"
        watching = ", ".join(str(v) for k, v in sorted(tabs.items()) if k != d) or "none"
        self.owner_md.content = f"**Driving:** {who} · watching: tabs {watching}"
        for cid, client in self.server.get_clients().items():
            if cid in tabs:
                you = "you drive" if cid == d else f"you watch (tab {tabs[cid]})"
                self._client_note(client, you)

    def _client_note(self, client: Any, text: str, title: str = "snakeshape console") -> None:
        with contextlib.suppress(Exception):  # a closing tab
            client.add_notification(title, text, auto_close_seconds=4.0)

    def _allowed(self, event: Any) -> bool:
        """True for the driving tab; programmatic updates (client None) are ignored."""
        if event.client_id is None:
            return False
        with self._lock:
            ok = event.client_id == self.driver_id
            d = self.tabs.get(self.driver_id) if self.driver_id is not None else None
        if not ok and event.client is not None:
            who = f"tab {d}" if d is not None else "nobody"
            self._client_note(event.client, f"{who} drives: press Take control first")
        return ok

    def _guarded(self, event: Any, fn: Any = None) -> None:
        if self._allowed(event):
            fn()

    # ------------------------------------------------------------ driving
    def _head_from_widgets(self) -> HeadCommand:
        return HeadCommand(float(self.v_c.value), float(self.kappa_y.value),
                           float(self.kappa_p.value), float(self.roll.value))  # fmt: skip

    def _set_head_widgets(self, head: HeadCommand) -> None:
        self.v_c.value, self.kappa_y.value = head.v_c, head.kappa_y
        self.kappa_p.value, self.roll.value = head.kappa_p, head.roll

    def _on_head(self, event: Any) -> None:
        if not self._allowed(event):
            st = self.session.status
            if event.client_id is not None and st is not None:
                self._set_head_widgets(st.head)  # undo the watcher's change
            return
        self.session.send(SetHead(self._head_from_widgets()))

    def _nudge(self, slider: Any, sign: int) -> None:
        slider.value = float(np.clip(slider.value + sign * 2 * slider.step, slider.min,
                                     slider.max))  # fmt: skip
        self.session.send(SetHead(self._head_from_widgets()))

    def _stop_all(self) -> None:
        self._set_head_widgets(HOLD)
        self.session.send(SetHead(HOLD))

    def _on_stop_head(self, event: Any) -> None:
        if self._allowed(event):
            self._stop_all()

    def _on_estop(self, event: Any, source: str = "page") -> None:
        """Stop the head, hold the joints, say so on every tab (from any tab)."""
        if event.client_id is None:
            return
        with self._lock:
            tab = self.tabs.get(event.client_id)
        who = f"{source}, tab {tab}" if tab is not None else source
        self.session.e_stop(who)
        self._set_head_widgets(HOLD)
        self.operator.value = "manual"
        text = f"E-STOP ({who}): head stopped (v = 0), joints held; Release to drive again"
        self._say(text)
        for client in self.server.get_clients().values():
            self._client_note(client, text)

    def _on_release(self, event: Any) -> None:
        if self._allowed(event):
            self.session.send(Release())
            self._say("e-stop released: holding until the next head command")

    def _on_run(self, event: Any) -> None:
        if not self._allowed(event):
            return
        v = event.target.value
        cmds: dict[str, ConsoleCommand] = {"Pause": Pause(), "Run": Run(), "Step": Step(1),
                                           "Reset": Reset()}  # fmt: skip
        cmd = cmds[v]
        if v == "Reset":  # a new run: no message, preview, ghost or tried plan of the old
            self._set_head_widgets(HOLD)
            self.operator.value = "manual"
            self._preview = None
            self._messages.clear()
            self.desk.reset()
            self.preview_md.content = "no preview yet"
            self.scene.show_preview(None)
        self.session.send(cmd)

    def _on_speed(self, event: Any) -> None:
        if self._allowed(event):
            self.session.send(SetSpeed(float(self.speed.value)))
        elif event.client_id is not None and self.session.status is not None:
            self.speed.value = self.session.status.speed

    def _on_operator(self, event: Any) -> None:
        st = self.session.status
        if not self._allowed(event):
            if event.client_id is not None and st is not None:
                self.operator.value = "autonomous" if st.autonomous else "manual"
            return
        on = self.operator.value == "autonomous"
        if not on:
            self._set_head_widgets(HOLD)
        self.session.send(SetAutonomous(on))

    # ----------------------------------------------------------- recovery
    def _known(self) -> tuple[Any, Any, Any, Any]:
        """The driver's last reading, its belief, contacts and joint command (what every
        check reads; local control starts from the command)."""
        st = self.session.status
        if st is None or st.reading is None or st.belief is None:
            raise SnakeshapeError("no reading yet: the twin is starting")
        return st.reading, st.belief, st.support, st.commanded

    def _show_inputs(self) -> None:
        """The fields as the desk holds them (after Suggest, a drag, a refused edit)."""
        self.front.value = str(self.desk.part.front_wheel)
        self.rear.value = str(self.desk.part.rear_wheel)
        for h, v in zip(self.target, self.desk.target_point, strict=True):
            h.value = format_metres(v)
        self.more.value = format_more_parts(self.desk.more)
        self._problems = {}
        self._mark_inputs()

    def _mark_inputs(self) -> None:
        """Each bad field's sentence under the fields; Preview and Execute blocked while
        any field is bad."""
        bad = bool(self._problems)
        self.inputs_md.content = (
            "\n\n".join(f"⚠ {m}" for m in self._problems.values()) if bad else ""
        )
        self.preview_btn.disabled = bad
        self.execute_btn.disabled = bad

    def _on_input(self, event: Any) -> None:
        if not self._allowed(event):
            if event.client_id is not None:
                self._show_inputs()  # undo the watcher's edit
            return
        x, y, z = (h.value for h in self.target)
        got = read_plan_inputs(self.robot, self.front.value, self.rear.value, x, y, z,
                               self.more.value)  # fmt: skip
        self._problems = dict(got.problems)
        if got.part is not None:
            self.desk.set_part(got.part.front_wheel, got.part.rear_wheel)
        if got.target is not None:
            self.desk.set_target(got.target)
        if MORE_FIELD not in got.problems and got.part is not None:
            try:
                self.desk.set_more(got.more)
            except SnakeshapeError as exc:
                self._problems[MORE_FIELD] = f"{MORE_FIELD}: {exc}"
        self._mark_inputs()
        self._stale_preview()

    def _stale_preview(self) -> None:
        """An edited plan is not the previewed one: its ghosts and summary go."""
        if self._preview is not None:
            self._preview = None
            self.scene.show_preview(None)
            self.preview_md.content = "plan edited: press Preview"

    def _blocked(self) -> bool:
        """True (and said) while a recovery field is bad: nothing runs on a stale value."""
        if self._problems:
            self._say("fix the recovery inputs first: " + "; ".join(self._problems.values()))
            return True
        return False

    def _on_drag(self, event: Any) -> None:
        phase = getattr(event, "phase", "update")
        self._dragging = phase != "end"
        if event.client_id is None:
            return
        with self._lock:
            ok = event.client_id == self.driver_id
        if not ok:
            return
        try:
            p = self.desk.set_target_world(np.asarray(event.target.position), self._known()[1])
        except SnakeshapeError as exc:
            self._say(str(exc))
            return
        for h, v in zip(self.target, p, strict=True):
            h.value = format_metres(v)
        self._problems = {k: v for k, v in self._problems.items() if not k.startswith("p_st")}
        self._mark_inputs()
        self._stale_preview()
        if phase == "end":
            self._dragging = False

    def _on_suggest(self, event: Any) -> None:
        if not self._allowed(event):
            return
        try:
            st = self.session.status
            reading, belief, support, commanded = self._known()
            pts = st.report.points if st is not None and st.report is not None else ()
            where = self.desk.stuck_points(pts, reading, self.rule.belly_force, belief)
            plan = self.desk.suggest(where, reading, belief, support, commanded)
        except SnakeshapeError as exc:
            self._say(str(exc))
            return
        self._show_inputs()
        self._say(f"suggested: {plan.describe()} ({plan.reason})")
        self._do_preview()

    def _on_preview(self, event: Any) -> None:
        if self._allowed(event) and not self._blocked():
            self._do_preview()

    def _located(self) -> tuple[Any, ...]:
        """The stuck points as the detector or the loads locate them now (the whole-body
        check treats them as obstacles; Suggest plans for them)."""
        st = self.session.status
        reading, belief, _, _ = self._known()
        pts = st.report.points if st is not None and st.report is not None else ()
        return self.desk.stuck_points(pts, reading, self.rule.belly_force, belief)

    def _do_preview(self) -> PagePreview | None:
        try:
            summary = self.desk.preview(*self._known(), self._located())
        except SnakeshapeError as exc:
            self._say(str(exc))
            return None
        self._show_preview(summary)
        return summary

    def _show_preview(self, summary: PagePreview) -> None:
        self._preview = summary
        self.preview_md.content = ("**Preview:** " if summary.ok else "**Preview ⚠ flagged:** ") + (
            summary.describe())  # fmt: skip
        res = summary.result
        v2 = np.where(np.isfinite(res.V2), np.maximum(res.V2, 1e-9), np.nan)
        self.preview_plot.data = (res.t, res.d_c, v2)
        self.scene.show_preview(summary)

    def _on_execute(self, event: Any) -> None:
        if not self._allowed(event) or self._blocked():
            return
        try:
            reading, belief, support, commanded = self._known()
            cmd, summary = self.desk.execute(reading, belief, bool(self.confirm.value), support,
                                             commanded, self._located())  # fmt: skip
        except SnakeshapeError as exc:
            self._say(str(exc))
            if self.desk.last is not None:
                self._show_preview(self.desk.last)
            return
        self._show_preview(summary)
        self.confirm.value = False
        self.session.send(cmd)
        wheels = wheels_text((cmd.part, *(m for m, _ in cmd.more)))
        self._say(f"executing local control of wheels {wheels}")

    def _on_resume(self, event: Any) -> None:
        if self._allowed(event):
            self.session.send(Resume())
            self._preview = None
            self.scene.show_preview(None)

    def _say(self, text: str) -> None:
        self._messages.append(text)

    def _warm(self) -> None:
        try:
            self.session.feed.ready.wait(30.0)
            RecoveryDesk(self.robot, self.desk.settings, self.desk.part.front_wheel,
                         self.desk.part.rear_wheel, self.desk.planner).preview(
                *self._known())  # fmt: skip
        except Exception:  # warming is best effort
            pass

    # ---------------------------------------------------------- publishing
    def _publish_loop(self) -> None:
        """Status and alerts first, 10 times a second; scene frames at up to SCENE_HZ,
        thinned when drawing one takes longer than its share (the status never waits
        behind the scene)."""
        last_k = -1
        period = 1.0 / SCENE_HZ
        n = 0
        next_frame = 0.0
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                if n % 2 == 0:
                    self._publish_status()
                f = self.session.feed.frame
                if f is not None and f.k != last_k and t0 >= next_frame:
                    last_k = f.k
                    self._publish_frame(f)
                    cost = time.monotonic() - t0
                    # at most FRAME_HZ, and at most half the time drawing
                    next_frame = t0 + max(1.0 / FRAME_HZ, 2.0 * cost)
                n += 1
            except Exception as exc:  # the page must never stop the twin
                self._say(f"page update failed: {type(exc).__name__}: {exc}")
            self._stop.wait(max(0.0, period - (time.monotonic() - t0)))

    def _publish_frame(self, f: Any) -> None:
        st = self.session.status
        belief = f.belief if f.belief is not None else (st.belief if st is not None else None)
        if belief is None:
            return
        part = f.part if f.part is not None else self.desk.part
        report = st.report if st is not None and st.detector.startswith("stuck") else None
        target = None if self._dragging else self.desk.target_world(belief)
        ghost = None
        if f.truth is not None and f.belief is not None:  # ground truth, display only
            est = (belief.pose.position, belief.pose.rotation)
            ghost = moved_body(belief.body, est, f.truth)
            self.pose_error = float(np.linalg.norm(belief.pose.position - f.truth[0]))
        if self.follow.value:
            self._follow_camera(belief.pose.position)
        else:
            self._followed = None
        with self.server.atomic():
            forces = belief.belly_forces(f.reading)  # measured, else estimated from the servos
            self.scene.update(belief.body, forces, part, report, target)
            self.scene.update_truth(ghost, bool(self.show_ghost.value))
            if self.knowledge == "onboard":
                self.scene.update_map(f.ground)
        self._frames += 1
        self._t.append(f.t)
        fb = belief.belly_forces(f.reading)
        self._belly.append(math.nan if fb is None else float(np.sum(fb)))
        self._dc.append(f.d_c)

    def _announce(self, st: Any) -> None:
        """Each new alert of the session on every tab; the operator control shows the
        operator in force (autonomy that gave up reads manual at once)."""
        drv = self.session.driver
        if drv is not self._alert_driver:  # a new run numbers its alerts from 1
            self._alert_driver, self._alerted = drv, 0
        for num, text in st.alerts:
            if num <= self._alerted:
                continue
            self._alerted = num
            self._say(text)
            for client in self.server.get_clients().values():
                self._client_note(client, text, title="alert")
        op = "autonomous" if st.autonomous else "manual"
        if self.operator.value != op:
            self.operator.value = op

    def _follow_camera(self, head: np.ndarray) -> None:
        """Move every tab's camera (position and look-at) with the head's believed
        position, keeping the operator's view angle; untick the box to free it."""
        head = np.asarray(head, dtype=float)
        last, self._followed = self._followed, head.copy()
        if last is None:
            return
        d = head - last
        if float(np.hypot(d[0], d[1])) < 0.01 and abs(float(d[2])) < 0.01:
            self._followed = last  # under a centimetre: wait, do not jitter
            return
        for client in self.server.get_clients().values():
            with contextlib.suppress(Exception):  # a closing tab
                cam = client.camera
                cam.position = tuple(np.asarray(cam.position, dtype=float) + d)
                cam.look_at = tuple(np.asarray(cam.look_at, dtype=float) + d)

    def _publish_status(self) -> None:
        st = self.session.status
        if st is not None:
            self._announce(st)
            mode = "local body shape control" if st.mode == "local" else "shape shift"
            op = "autonomous" if st.autonomous else "manual"
            state = "paused" if st.paused else "running"
            if st.ended:
                state = f"ended ({st.ended})" + ("; Reset starts a new run" if st.ended not in (
                    "reset", "quit") else "")  # fmt: skip
            rb = st.reading.belly_forces if st.reading is not None else None
            loads = st.belief.loads if st.belief is not None else None
            if st.reading is None:
                belly = "belly force – N"
            elif rb is not None:
                belly = f"belly force {float(np.sum(rb)):.1f} N"
            elif loads is not None:
                belly = f"belly load {loads.belly_load:.1f} N (estimated from the servos)"
            else:
                belly = "no belly sensors"
            stop = "**E-STOP** (Release to drive again) · " if st.estopped else ""
            self.status_md.content = (
                f"{stop}**t = {st.t:.2f} s** · real-time factor {st.real_time_factor:.2f} "
                f"(speed {st.speed:g}×) · {state}\n\n"
                f"mode: **{mode}** · operator: **{op}** · phase: {st.label}\n\n"
                f"stuck detector: **{st.detector}** · {belly}\n\n"
                f"{self._knowledge_line(st)}\n\n"
                f"log: `{self.session.out}/log.csv`"
            )
            errs = list(self._messages)  # the driver's errors arrive as alerts
        else:
            errs = list(self._messages)
        if self.session.failure:
            errs.append(f"loop stopped: {self.session.failure}")
        self.errors_md.content = ("**Last messages**\n\n" + "\n\n".join(f"- {e}" for e in errs[-6:])
                                  if errs else "")  # fmt: skip
        if len(self._t) > 1:
            t = np.array(self._t)
            yb = np.asarray(self._belly, dtype=float)
            yd = np.asarray(self._dc, dtype=float)
            pairs = ((self.belly_plot, yb), (self.dc_plot, yd))
            for plot, y in pairs:
                sc = scales(y=y)
                if plot.scales != sc:  # a NaN must not blank the plot: a finite range
                    plot.scales = sc
                plot.data = (t, y)

    def _knowledge_line(self, st: Any) -> str:
        """The knowledge mode and what the robot knows; the pose error as ground truth."""
        text = f"knowledge: **{KNOWLEDGE_TEXT.get(st.knowledge, st.knowledge)}**"
        b = st.belief
        if b is not None:
            sig = b.pose.position_sigma
            text += (f" · pose σ {1e3 * float(np.hypot(sig[0], sig[1])):.0f} mm, "
                     f"yaw σ {math.degrees(b.pose.yaw_sigma):.1f}°")  # fmt: skip
            if st.knowledge == "onboard":
                text += f" · map: {self.scene.map_known} tiles known, scan {b.scan_age:.1f} s ago"
        if math.isfinite(self.pose_error):
            text += (f"\n\nground truth (display only, not known to the robot): pose error "
                     f"{1e3 * self.pose_error:.0f} mm")  # fmt: skip
        return text

    # -------------------------------------------------------------- serving
    def close(self) -> None:
        """Stop publishing and the server (the session is stopped by its owner)."""
        self._stop.set()
        self._publisher.join(2.0)
        self.server.stop()
        self.served.close()
