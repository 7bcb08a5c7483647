"""Open a viser server on loopback, or behind the token gate for remote operators."""

from __future__ import annotations

from typing import Any

from snakeshape.errors import SnakeshapeError
from snakeshape.remote.gate import TokenGate

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def check_host(
    host: str, allow_remote: bool, what: str = "the console", option: str = "--host"
) -> str:
    """``host`` if it is loopback or ``allow_remote``; else SnakeshapeError."""
    if host not in LOOPBACK and not allow_remote:
        raise SnakeshapeError(
            f"{option} {host}: {what} binds loopback ({', '.join(LOOPBACK)}) unless "
            "--allow-remote is given (then a secret token printed at start is needed to "
            "connect)"
        )
    return host


class Served:
    """Where a server is reachable: loopback directly, or the gate's public address."""

    def __init__(self, host: str, port: int, gate: TokenGate | None):
        self.host, self.port, self.gate = host, port, gate

    @property
    def url(self) -> str:
        """The address to open (with the token when gated; said once, at start)."""
        if self.gate is not None:
            return self.gate.url()
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def close(self) -> None:
        if self.gate is not None:
            self.gate.close()


def open_viser(host: str, port: int, label: str) -> tuple[Any, Served]:
    """A viser server for ``host:port`` (a loopback host binds it directly).

    Any other host puts the server on 127.0.0.1 (a free port) behind a
    :class:`~snakeshape.remote.gate.TokenGate` on ``host:port``: without the token a
    client gets no page, no scene and no controls. The page never offers viser's
    share button (a share link would open a public tunnel around every check).
    """
    import viser

    remote = host not in LOOPBACK
    server = viser.ViserServer(host="127.0.0.1" if remote else host, port=0 if remote else port,
                               label=label, verbose=False)  # fmt: skip
    gate = None
    if remote:
        try:
            gate = TokenGate(host, port, int(server.get_port()), what=label)
        except BaseException:
            server.stop()
            raise
    bound = gate.port if gate is not None else int(server.get_port())
    return server, Served(host, bound, gate)
