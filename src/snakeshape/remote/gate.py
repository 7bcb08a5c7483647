"""A token gate in front of a loopback web server (the console, the live view).

Neither viser nor the Foxglove WebSocket server authenticates clients, so a server
reachable beyond loopback would let anyone who reaches the port watch and drive.
With ``--allow-remote`` the project therefore binds the real server to 127.0.0.1
on a free port and puts a :class:`TokenGate` on the public address. The gate
holds a secret token generated at start (:func:`new_token`) and forwards an HTTP
request or a WebSocket connection only when it carries the token: ``?token=...``
in the URL, or the ``snakeshape_token`` cookie the gate sets when a page was
loaded with the token (a page's own WebSocket then carries the cookie). Anything
else gets ``403 Forbidden`` and never reaches the server: no page, no scene, no
controls. Tokens are compared in constant time.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import http
import secrets
import threading
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Sequence
from typing import Any

from snakeshape.errors import SnakeshapeError

COOKIE = "snakeshape_token"
TOKEN_BYTES = 24  # 192 bits, URL-safe base64 (32 characters)
_HOP_HEADERS = ("content-type", "content-encoding", "cache-control", "etag", "last-modified")
_UPSTREAM_TIMEOUT_S = 10.0
_MAX_MESSAGE = 50 * 1024 * 1024  # viser's own limit


def new_token() -> str:
    """A fresh secret token (URL-safe)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def _websockets() -> Any:
    try:
        import websockets.asyncio.client
        import websockets.asyncio.server
        import websockets.datastructures
        import websockets.http11
    except ImportError:
        msg = "--allow-remote needs the websockets package: pip install 'snakeshape[console]'"
        raise SnakeshapeError(msg) from None
    return websockets


def split_token(path: str) -> tuple[str, str | None]:
    """``path`` without its ``token`` query parameter, and that token (or None)."""
    parts = urllib.parse.urlsplit(path)
    query = urllib.parse.parse_qsl(parts.query, keep_blank_values=True)
    token = next((v for k, v in query if k == "token"), None)
    rest = urllib.parse.urlencode([(k, v) for k, v in query if k != "token"])
    return urllib.parse.urlunsplit(("", "", parts.path or "/", rest, "")), token


def cookie_token(cookie_header: str | None) -> str | None:
    """The gate's cookie in a ``Cookie`` header, or None."""
    for item in (cookie_header or "").split(";"):
        name, _, value = item.strip().partition("=")
        if name == COOKIE:
            return value
    return None


class TokenGate:
    """Forward ``host:port`` to ``127.0.0.1:upstream_port`` for token holders only.

    Args:
        host, port: the public address (port 0: any free port).
        upstream_port: the loopback server's port.
        token: the secret (default: a new one).
        what: what the server is, for the refusal text ("console", "live view").

    Starts serving in a daemon thread at construction; :attr:`port` is the bound
    port, :meth:`url` the address to give to the operator, :meth:`close` stops.
    """

    def __init__(
        self,
        host: str,
        port: int,
        upstream_port: int,
        token: str | None = None,
        what: str = "server",
    ):
        self._ws = _websockets()
        self.host, self.upstream_port = host, int(upstream_port)
        self.token = token or new_token()
        self.what = what
        self.refused = 0  # requests and connections turned away
        self.port = 0
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(
            target=self._main, args=(port,), name="snakeshape-gate", daemon=True
        )
        self._thread.start()
        self._ready.wait(30.0)
        if self._error is not None:
            raise SnakeshapeError(f"cannot listen on {host}:{port}: {self._error}") from None

    def url(self, host: str | None = None, scheme: str = "http") -> str:
        """The address with the token, e.g. ``http://HOST:PORT/?token=...``."""
        h = host or self.host
        if h in ("0.0.0.0", "::", ""):
            import socket

            h = socket.gethostname()
        return f"{scheme}://{h}:{self.port}/?token={self.token}"

    def close(self) -> None:
        """Stop serving (idempotent)."""
        if self._stop is not None and self._loop.is_running():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(5.0)

    # ----------------------------------------------------------------- serving
    def _main(self, port: int) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._serve(port))
        except BaseException as exc:  # reported to the constructor
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    async def _serve(self, port: int) -> None:
        self._stop = asyncio.Event()
        server = self._ws.asyncio.server
        async with server.serve(
            self._pipe,
            self.host,
            port,
            process_request=self._check,
            select_subprotocol=_first_offered,
            max_size=_MAX_MESSAGE,
            compression=None,
        ) as srv:
            self.port = int(srv.sockets[0].getsockname()[1])
            self._ready.set()
            await self._stop.wait()

    def _allowed(self, request: Any) -> tuple[bool, bool]:
        """(token valid, it came in the URL)."""
        _, url_token = split_token(request.path)
        given = url_token or cookie_token(request.headers.get("Cookie"))
        ok = given is not None and hmac.compare_digest(given.encode(), self.token.encode())
        return ok, ok and url_token is not None

    async def _check(self, connection: Any, request: Any) -> Any:
        ok, in_url = self._allowed(request)
        if not ok:
            self.refused += 1
            body = (
                f"snakeshape {self.what}: this address needs the access token printed "
                "when the server started (open the URL with ?token=...)\n"
            )
            return connection.respond(http.HTTPStatus.FORBIDDEN, body)
        if request.headers.get("Upgrade", "").lower() == "websocket":
            return None  # the handshake goes on; _pipe forwards the connection
        return await self._forward_http(request, in_url)

    async def _forward_http(self, request: Any, set_cookie: bool) -> Any:
        path, _ = split_token(request.path)
        url = f"http://127.0.0.1:{self.upstream_port}{path}"
        headers = {}
        if "Accept-Encoding" in request.headers:
            headers["Accept-Encoding"] = request.headers["Accept-Encoding"]
        status, out_headers, body = await asyncio.to_thread(_fetch, url, headers)
        h = self._ws.datastructures.Headers()
        for k, v in out_headers:
            h[k] = v
        h["Content-Length"] = str(len(body))
        if set_cookie:
            h["Set-Cookie"] = f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict"
        reason = http.HTTPStatus(status).phrase
        return self._ws.http11.Response(status, reason, h, body)

    async def _pipe(self, client: Any) -> None:
        path, _ = split_token(client.request.path)
        sub = [client.subprotocol] if client.subprotocol else None
        connect = self._ws.asyncio.client.connect
        async with connect(
            f"ws://127.0.0.1:{self.upstream_port}{path}",
            subprotocols=sub,
            max_size=_MAX_MESSAGE,
            compression=None,
            open_timeout=_UPSTREAM_TIMEOUT_S,
        ) as upstream:
            await _both_ways(client, upstream)


def _first_offered(connection: Any, offered: Sequence[str]) -> Any:
    """Pass the client's first subprotocol through (the upstream server decides)."""
    return offered[0] if offered else None


async def _copy(src: Any, dst: Any) -> None:
    async for message in src:
        await dst.send(message)


async def _both_ways(a: Any, b: Any) -> None:
    tasks = [asyncio.create_task(_copy(a, b)), asyncio.create_task(_copy(b, a))]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(BaseException):
                await t
        with contextlib.suppress(BaseException):
            await a.close()
        with contextlib.suppress(BaseException):
            await b.close()


def _fetch(url: str, headers: dict[str, str]) -> tuple[int, list[tuple[str, str]], bytes]:
    """One GET to the loopback server: status, the headers worth passing on, body."""
    req = urllib.request.Request(url, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=_UPSTREAM_TIMEOUT_S) as resp:
            return resp.status, _keep(resp.headers.items()), resp.read()
    except urllib.error.HTTPError as err:
        return err.code, _keep(err.headers.items()), err.read()
    except OSError as exc:
        return 502, [("Content-Type", "text/plain")], f"upstream: {exc}\n".encode()


def _keep(items: Any) -> list[tuple[str, str]]:
    return [(k, v) for k, v in items if k.lower() in _HOP_HEADERS]
