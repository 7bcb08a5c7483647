"""The token gate: nothing reaches the loopback server without the token."""

from __future__ import annotations

import asyncio
import http
import threading
import urllib.error
import urllib.request

import pytest

websockets = pytest.importorskip("websockets")
from websockets.asyncio.client import connect  # noqa: E402
from websockets.asyncio.server import serve  # noqa: E402

from snakeshape.remote.gate import COOKIE, TokenGate, cookie_token, new_token, split_token  # noqa: E402


class Upstream:
    """A loopback server: GET / answers a page, a WebSocket echoes (and logs what it got)."""

    def __init__(self) -> None:
        self.port = 0
        self.connections = 0
        self.requests: list[str] = []
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._main, daemon=True)
        self._thread.start()
        self._ready.wait(10)

    def _main(self) -> None:
        self._loop.run_until_complete(self._serve())

    async def _serve(self) -> None:
        self._stop = asyncio.Event()

        def page(conn, req):
            self.requests.append(req.path)
            if req.headers.get("Upgrade") == "websocket":
                return None
            return conn.respond(http.HTTPStatus.OK, "the page\n")

        async def echo(ws):
            self.connections += 1
            async for m in ws:
                await ws.send(m)

        async with serve(echo, "127.0.0.1", 0, process_request=page,
                         select_subprotocol=lambda c, offered: offered[0] if offered else None
                         ) as srv:  # fmt: skip
            self.port = srv.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop.wait()

    def close(self) -> None:
        assert self._stop is not None
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(5)


@pytest.fixture
def gated():
    up = Upstream()
    gate = TokenGate("127.0.0.1", 0, up.port, what="test server")
    yield up, gate
    gate.close()
    up.close()


def _get(url: str, headers: dict[str, str] | None = None) -> tuple[int, str, dict[str, str]]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {})) as r:
            return r.status, r.read().decode(), dict(r.headers.items())
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(), dict(e.headers.items())


def test_tokens_are_fresh_and_long() -> None:
    a, b = new_token(), new_token()
    assert a != b and len(a) >= 32


def test_split_token_and_cookie() -> None:
    assert split_token("/a/b?x=1&token=abc&y=2") == ("/a/b?x=1&y=2", "abc")
    assert split_token("/") == ("/", None)
    assert cookie_token(f"other=1; {COOKIE}=s3cret") == "s3cret"
    assert cookie_token(None) is None


def test_http_without_token_is_refused_and_never_reaches_the_server(gated) -> None:
    up, gate = gated
    base = f"http://127.0.0.1:{gate.port}"
    for url in (f"{base}/", f"{base}/?token=wrong", f"{base}/index.html?token="):
        status, body, _ = _get(url)
        assert status == 403 and "access token" in body
    status, _, _ = _get(f"{base}/", {"Cookie": f"{COOKIE}=wrong"})
    assert status == 403
    assert up.requests == [] and gate.refused == 4


def test_http_with_token_is_forwarded_without_it_and_sets_the_cookie(gated) -> None:
    up, gate = gated
    status, body, headers = _get(gate.url("127.0.0.1"))
    assert status == 200 and body == "the page\n"
    assert up.requests == ["/"]  # the token is not passed on
    cookie = headers.get("Set-Cookie", "")
    assert cookie.startswith(f"{COOKIE}={gate.token}") and "HttpOnly" in cookie
    status, body, _ = _get(f"http://127.0.0.1:{gate.port}/", {"Cookie": f"{COOKIE}={gate.token}"})
    assert status == 200


def test_websocket_needs_the_token(gated) -> None:
    up, gate = gated

    async def attempt(url: str, headers: dict[str, str] | None = None) -> str:
        async with connect(url, additional_headers=headers, subprotocols=["viser-v1"]) as ws:
            assert ws.subprotocol == "viser-v1"  # passed through
            await ws.send("ping")
            return str(await ws.recv())

    base = f"ws://127.0.0.1:{gate.port}/"
    with pytest.raises(websockets.exceptions.InvalidStatus) as err:
        asyncio.run(attempt(base))
    assert err.value.response.status_code == 403
    with pytest.raises(websockets.exceptions.InvalidStatus):
        asyncio.run(attempt(base + "?token=nope"))
    assert up.connections == 0
    assert asyncio.run(attempt(f"{base}?token={gate.token}")) == "ping"
    assert asyncio.run(attempt(base, {"Cookie": f"{COOKIE}={gate.token}"})) == "ping"
    assert up.connections == 2


def test_a_taken_port_is_a_clear_error(gated) -> None:
    _, gate = gated
    from snakeshape.errors import SnakeshapeError

    with pytest.raises(SnakeshapeError, match="cannot listen"):
        TokenGate("127.0.0.1", gate.port, 1)
