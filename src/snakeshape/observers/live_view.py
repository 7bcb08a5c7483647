"""A live view of the run in Foxglove: the topics of ``log.mcap``, streamed as they happen.

:class:`LiveView` is an observer that serves the Foxglove WebSocket protocol
(``foxglove-sdk``) and publishes every period the same ROS 2 messages as
:class:`~snakeshape.observers.mcap_log.McapLog` (same topics, types and time
stamps, CDR encoded), so a layout made for a log works live. Open Foxglove, *Open
connection*, *Foxglove WebSocket*, and give the printed ``ws://`` address.

It listens on loopback (127.0.0.1) by default. Another host needs
``allow_remote``: the server then stays on loopback and a
:class:`~snakeshape.remote.gate.TokenGate` on the public address lets in only a
client whose URL carries the secret token printed at start. The view only
publishes: it advertises no client publishing, parameters or services, so nothing
it serves can move the robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from snakeshape.control.controller import SnakeController
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading, RobotInterface
from snakeshape.kinematics.robot import RobotParams
from snakeshape.observers.mcap_log import TOPICS, RosTopics, msgdef
from snakeshape.remote.gate import TokenGate
from snakeshape.remote.serve import LOOPBACK, check_host

INSTALL_HINT = (
    "the live view needs foxglove-sdk and mcap-ros2-support: pip install 'snakeshape[live]'"
)
DEFAULT_PORT = 8765


class LiveView(RosTopics):
    """Observer streaming the run over the Foxglove WebSocket protocol.

    Args:
        robot_params: the robot.
        host, port: where to listen (port 0: any free port).
        allow_remote: permit a non-loopback ``host`` (behind the token gate).
        joint_names: as :class:`~snakeshape.observers.mcap_log.McapLog`.

    The server starts at construction (:attr:`url` says where), so a viewer can
    connect before the run; :meth:`close` (the loop calls it) stops it.
    """

    def __init__(
        self,
        robot_params: RobotParams,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        allow_remote: bool = False,
        joint_names: Sequence[str] | None = None,
    ):
        try:
            import foxglove
        except ImportError:
            raise SnakeshapeError(INSTALL_HINT) from None
        check_host(host, allow_remote, "the live view", "--live-host")
        if not 0 <= port <= 65535:
            raise SnakeshapeError(f"--live-port must be in [0, 65535], got {port}")
        super().__init__(robot_params, joint_names)
        self._context = foxglove.Context()
        remote = host not in LOOPBACK
        try:
            self.server = foxglove.start_server(
                name="snakeshape", host="127.0.0.1" if remote else host,
                port=0 if remote else port, context=self._context, capabilities=[],
            )  # fmt: skip
        except Exception as exc:  # the SDK raises its own error types
            raise SnakeshapeError(f"cannot start the live view on {host}:{port}: {exc}") from None
        self.gate = TokenGate(host, port, self.server.port, what="live view") if remote else None
        self._channels: dict[str, Any] = {}
        for topic, (datatype, _) in TOPICS.items():
            text = msgdef(datatype)
            schema = foxglove.Schema(name=datatype, encoding="ros2msg", data=text.encode())
            self._channels[topic] = foxglove.Channel(
                topic, schema=schema, message_encoding="cdr", context=self._context
            )

    @property
    def url(self) -> str:
        """The address to give Foxglove (with the access token behind the gate)."""
        if self.gate is not None:
            return self.gate.url(scheme="ws")
        return f"ws://localhost:{self.server.port}"

    @property
    def subscribed(self) -> bool:
        """Whether a viewer has subscribed to every topic (messages logged before that
        reach nobody)."""
        return all(ch.has_sinks() for ch in self._channels.values())

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        super().start(robot, controller, reading)
        self._writer = self._channels  # messages flow from now on

    def _write(self, topic: str, data: bytes, ns: int) -> None:
        self._channels[topic].log(data, log_time=ns)

    def close(self, error: str | None) -> None:
        """Stop serving (idempotent)."""
        if self._closed:
            return
        super().close(error)
        self._writer = None
        for ch in self._channels.values():
            ch.close()
        self.server.stop()
        if self.gate is not None:
            self.gate.close()
