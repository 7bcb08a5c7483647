"""SIGTERM handled like Ctrl-C, so a terminated run ends as an interrupted one.

A run wrapped in :func:`terminate_as_interrupt` that receives SIGTERM (``kill``,
a job scheduler, a container stop) sees :class:`Terminated`, a
:class:`KeyboardInterrupt`: the closed loop's ``except KeyboardInterrupt`` and
``finally`` clauses log it, write the metrics with the error and close the
partial video, exactly as for Ctrl-C.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived; ``exit_code`` is the shell's convention, 128 + signal number."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def exit_code(exc: BaseException) -> int:
    """Process exit status for an interrupt: 143 for SIGTERM, 130 for Ctrl-C."""
    return exc.exit_code if isinstance(exc, Terminated) else 128 + signal.SIGINT


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread.

    Only the first SIGTERM raises; later ones, while the ``finally`` clauses
    clean up, are ignored so that the partial output can be finished. The
    previous handler is restored on exit. Outside the main thread (where Python
    cannot install signal handlers) the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = False

    def _handler(signum: int, frame: FrameType | None) -> None:
        nonlocal fired
        if fired:
            return
        fired = True
        raise Terminated(signum)

    old = signal.signal(signal.SIGTERM, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
