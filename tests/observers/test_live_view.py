"""The Foxglove live view streams the messages of log.mcap; remote viewers need the token."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

import pytest

pytest.importorskip("foxglove")
pytest.importorskip("mcap_ros2")
websockets = pytest.importorskip("websockets")

from mcap_ros2._dynamic import generate_dynamic  # noqa: E402
from websockets.asyncio.client import connect  # noqa: E402

from snakeshape.control.controller import SnakeController  # noqa: E402
from snakeshape.errors import SnakeshapeError  # noqa: E402
from snakeshape.loop import run_loop  # noqa: E402
from snakeshape.observers.live_view import LiveView  # noqa: E402
from snakeshape.observers.mcap_log import TOPICS, McapLog, msgdef  # noqa: E402
from tests.observers.test_mcap_log import PERIOD, ROBOT, FakeDriver, FakeRobot, _decoded  # noqa: E402

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class Viewer:
    """A Foxglove WebSocket client in a thread: subscribes to every channel, keeps the
    (topic, log time, CDR payload) of each message."""

    def __init__(self, url: str):
        self.url = url
        self.messages: list[tuple[str, int, bytes]] = []
        self.subscribed = threading.Event()
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._main, daemon=True)
        self.thread.start()
        assert self.subscribed.wait(20), self.error

    def _main(self) -> None:
        try:
            asyncio.run(self._client())
        except BaseException as exc:  # reported by the test
            self.error = exc
            self.subscribed.set()

    async def _client(self) -> None:
        async with connect(self.url, subprotocols=SUBPROTOCOLS) as ws:
            topic_of: dict[int, str] = {}
            while not self.stop.is_set():
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(m, str):
                    j = json.loads(m)
                    if j["op"] == "advertise":
                        subs = []
                        for c in j["channels"]:
                            topic_of[len(topic_of)] = c["topic"]
                            subs.append({"id": len(topic_of) - 1, "channelId": c["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        await asyncio.sleep(0.3)  # the server applies the subscriptions
                        self.subscribed.set()
                else:
                    _, sub_id, log_time = struct.unpack_from("<BIQ", m)
                    self.messages.append((topic_of[sub_id], log_time, bytes(m[13:])))


def _decode(topic: str, payload: bytes) -> object:
    datatype = TOPICS[topic][0]
    return generate_dynamic(datatype, msgdef(datatype))[datatype](payload)


def test_the_live_view_streams_what_the_log_holds(tmp_path) -> None:
    view = LiveView(ROBOT, port=0)
    assert view.url.startswith("ws://") and "token" not in view.url
    viewer = Viewer(view.url)
    # the server applies the subscriptions on its own thread: wait until every channel
    # has the viewer (a fixed pause lost the first messages on a loaded machine)
    deadline = time.monotonic() + 20
    while not view.subscribed:
        assert time.monotonic() < deadline, "the viewer's subscriptions never arrived"
        time.sleep(0.05)
    log = McapLog(tmp_path, ROBOT)
    run_loop(FakeRobot(scan_every=3), SnakeController(ROBOT, PERIOD), FakeDriver(30),
             [log, view])  # fmt: skip
    deadline = time.monotonic() + 30
    while sum(t == "/joint_states" for t, _, _ in viewer.messages) < 30:
        assert time.monotonic() < deadline, len(viewer.messages)
        time.sleep(0.05)
    viewer.stop.set()
    viewer.thread.join(5)
    live = [(ns, _decode(t, p)) for t, ns, p in viewer.messages if t == "/joint_states"]
    logged = _decoded(log.path, "/joint_states")
    assert len(live) == len(logged) == 30
    for (ns_a, a), (ns_b, b) in zip(live, logged, strict=True):
        assert ns_a == ns_b  # the same step-count time stamps
        assert list(a.position) == list(b.position) and list(a.velocity) == list(b.velocity)
    topics = {t for t, _, _ in viewer.messages}
    assert {"/imu", "/wheel_command", "/events", "/pose_estimate", "/range_scan/points"} <= topics


def test_a_remote_live_view_needs_the_token() -> None:
    with pytest.raises(SnakeshapeError, match=r"--live-host 0\.0\.0\.0.*--allow-remote"):
        LiveView(ROBOT, host="0.0.0.0", port=0)
    view = LiveView(ROBOT, host="0.0.0.0", port=0, allow_remote=True)
    try:
        assert view.gate is not None and f"token={view.gate.token}" in view.url
        bare = f"ws://127.0.0.1:{view.gate.port}/"

        async def attempt(url: str) -> str | None:
            async with connect(url, subprotocols=SUBPROTOCOLS) as ws:
                return ws.subprotocol

        with pytest.raises(websockets.exceptions.InvalidStatus) as err:
            asyncio.run(attempt(bare))
        assert err.value.response.status_code == 403
        assert asyncio.run(attempt(f"{bare}?token={view.gate.token}")) in SUBPROTOCOLS
    finally:
        view.close(None)


def test_a_bad_port_is_a_clear_error() -> None:
    with pytest.raises(SnakeshapeError, match="--live-port"):
        LiveView(ROBOT, port=70000)
