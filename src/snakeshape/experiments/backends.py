"""Where trials run: local worker processes or Ray tasks, behind one small interface.

A :class:`Backend` takes tasks (a key, a module-level function and its arguments),
yields each one's :class:`Done` as it finishes, in completion order, and cancels
what is outstanding. A task whose worker dies (killed, out of memory, ``os._exit``)
is retried up to ``retries`` times and then reported with the reason; an
exception raised by the function itself is reported at once (it would raise
again). :func:`run_tasks` drives a backend and writes each result through a
callback as it arrives, so whatever finished is kept when the run stops.

``process`` (the default) keeps one worker process per slot and knows which task
each one runs, so a death is charged to its own task only. ``ray`` runs each task
as a Ray task with ``num_cpus=1`` on a local Ray it starts (``num_cpus=workers``)
or on an existing cluster (``address``); Ray's ``max_retries`` retries dead workers.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, NamedTuple, Protocol

from snakeshape.errors import SnakeshapeError

BACKENDS = ("process", "ray")
MAX_RETRIES = 10


class Done(NamedTuple):
    """A finished task: its value, or ``error`` (why it failed) and how often it ran."""

    key: str
    value: Any
    error: str | None
    attempts: int


class Backend(Protocol):
    name: str
    workers: int

    def submit(self, key: str, fn: Callable[..., Any], *args: Any) -> None: ...

    def as_completed(self) -> Iterator[Done]: ...

    def cancel(self) -> int: ...

    def close(self) -> None: ...


def _check_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SnakeshapeError(f"{name} must be an integer ≥ {low}, got {value!r}")
    return value


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".rstrip(": ")


# ------------------------------------------------------------------ process pool
def _worker_main(conn: Connection) -> None:
    """Worker process: run ``(fn, args)`` messages until ``None`` or the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the driver decides what Ctrl-C stops
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        fn, args = msg
        try:
            reply = ("ok", fn(*args))
        except Exception as exc:
            reply = ("error", _describe(exc))
        conn.send(reply)


@dataclass
class _Slot:
    proc: Any = None  # multiprocessing.Process
    conn: Connection | None = None
    task: tuple[str, Callable[..., Any], tuple[Any, ...], int] | None = None

    def start(self, ctx: Any) -> None:
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent

    def kill(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            self.proc.kill()
        if self.proc is not None:
            self.proc.join(5)
        if self.conn is not None:
            self.conn.close()
        self.proc, self.conn, self.task = None, None, None


@dataclass
class ProcessBackend:
    """``workers`` local processes (spawned: a clean interpreter each)."""

    workers: int = 1
    retries: int = 2
    name: str = "process"
    _slots: list[_Slot] = field(default_factory=list, init=False)
    _queue: deque = field(default_factory=deque, init=False)

    def __post_init__(self) -> None:
        _check_count("--workers", self.workers, 1)
        _check_count("--retries", self.retries, 0)
        self._ctx = mp.get_context("spawn")
        self._slots = [_Slot() for _ in range(self.workers)]

    @property
    def live_workers(self) -> int:
        """Worker processes currently running."""
        return sum(1 for s in self._slots if s.proc is not None)

    def submit(self, key: str, fn: Callable[..., Any], *args: Any) -> None:
        self._queue.append((key, fn, args, 1))
        self._fill()

    def _fill(self) -> None:
        for slot in self._slots:
            if slot.task is None and self._queue:
                if slot.proc is None:
                    slot.start(self._ctx)
                task = self._queue.popleft()
                assert slot.conn is not None
                slot.conn.send((task[1], task[2]))
                slot.task = task

    def as_completed(self) -> Iterator[Done]:
        while True:
            busy = [s for s in self._slots if s.task is not None]
            if not busy:
                return
            ready = set(wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], 1.0))
            for slot in busy:
                if slot.conn not in ready and slot.proc.sentinel not in ready:
                    continue
                assert slot.task is not None and slot.conn is not None
                key, fn, args, attempt = slot.task
                msg = None
                try:
                    if slot.conn.poll():
                        msg = slot.conn.recv()
                except (EOFError, OSError):
                    msg = None
                if msg is not None:
                    slot.task = None
                    ok, payload = msg
                    yield (
                        Done(key, payload, None, attempt)
                        if ok == "ok"
                        else Done(key, None, payload, attempt)
                    )
                elif not slot.proc.is_alive():
                    code = slot.proc.exitcode
                    slot.kill()
                    if attempt <= self.retries:
                        self._queue.appendleft((key, fn, args, attempt + 1))
                    else:
                        why = f"worker process died (exit code {code}) on each of {attempt} tries"
                        yield Done(key, None, why, attempt)
            self._fill()

    def cancel(self) -> int:
        n = len(self._queue)
        self._queue.clear()
        for slot in self._slots:
            if slot.task is not None:
                n += 1
                slot.kill()
        return n

    def close(self) -> None:
        self.cancel()
        for slot in self._slots:
            if slot.conn is not None:
                with contextlib.suppress(OSError):
                    slot.conn.send(None)
            if slot.proc is not None:
                slot.proc.join(5)
            slot.kill()


# ------------------------------------------------------------------ Ray
def _ray_call(fn: Callable[..., Any], args: tuple[Any, ...]) -> tuple[str, Any]:
    try:
        return ("ok", fn(*args))
    except Exception as exc:
        return ("error", _describe(exc))


class RayBackend:
    """Each task a Ray task with one CPU, on a local Ray (started here) or a cluster."""

    name = "ray"

    def __init__(self, workers: int = 1, retries: int = 2, address: str | None = None) -> None:
        _check_count("--workers", workers, 1)
        _check_count("--retries", retries, 0)
        try:
            import ray
        except ImportError:
            raise SnakeshapeError(
                "--backend ray needs Ray: pip install 'snakeshape[cluster]'"
            ) from None
        self._ray = ray
        self.workers, self.retries, self.address = workers, retries, address
        self._owns = False
        if not ray.is_initialized():
            try:
                if address:
                    ray.init(address=address, log_to_driver=False)
                else:
                    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                             configure_logging=False)  # fmt: skip
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = f"at {address}" if address else "locally"
                raise SnakeshapeError(f"--backend ray: cannot start Ray {where} ({exc})") from None
            self._owns = True
        self._remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(
            _ray_call
        )
        self._refs: dict[Any, str] = {}

    def submit(self, key: str, fn: Callable[..., Any], *args: Any) -> None:
        self._refs[self._remote.remote(fn, args)] = key

    def as_completed(self) -> Iterator[Done]:
        ray = self._ray
        while self._refs:
            ready, _ = ray.wait(list(self._refs), num_returns=1, timeout=1.0)
            for ref in ready:
                key = self._refs.pop(ref)
                try:
                    ok, payload = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    why = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    yield Done(key, None, f"Ray task lost ({type(exc).__name__}: {why})",
                               self.retries + 1)  # fmt: skip
                    continue
                yield Done(key, payload, None, 1) if ok == "ok" else Done(key, None, payload, 1)

    def cancel(self) -> int:
        n = len(self._refs)
        for ref in self._refs:
            with contextlib.suppress(Exception):  # already finished or gone
                self._ray.cancel(ref, force=True)
        self._refs.clear()
        return n

    def close(self) -> None:
        self.cancel()
        if self._owns:
            self._ray.shutdown()


def make_backend(
    name: str, workers: int = 1, retries: int = 2, address: str | None = None
) -> Backend:
    """The backend called ``name`` (``process`` or ``ray``)."""
    check_backend(name, address)
    _check_count("--retries", retries, 0)
    if retries > MAX_RETRIES:
        raise SnakeshapeError(f"--retries must be ≤ {MAX_RETRIES}, got {retries}")
    if name == "ray":
        return RayBackend(workers, retries, address)
    return ProcessBackend(workers, retries)


def check_backend(name: str, address: str | None = None) -> None:
    """Raise unless ``name`` is a known backend and ``address`` applies to it."""
    if name not in BACKENDS:
        raise SnakeshapeError(f"--backend must be one of {list(BACKENDS)}, got {name!r}")
    if address is not None and name != "ray":
        raise SnakeshapeError("--address applies to --backend ray only")


# ------------------------------------------------------------------ driving
class Progress:
    """``label: done/total trials, N/min, ETA`` on stderr (one updating line on a terminal)."""

    def __init__(self, label: str, total: int, done: int = 0, enabled: bool = True) -> None:
        self.label, self.total, self.first = label, total, done
        self.done, self.failed = done, 0
        self.enabled = enabled and total > done
        self._t0 = time.monotonic()
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def update(self, ok: bool = True) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        now = time.monotonic()
        if self.enabled and (self._tty or now - self._last >= 10.0 or self.done == self.total):
            self._last = now
            end = "" if self._tty and self.done < self.total else "\n"
            print(f"\r{self.line()}", end=end, file=sys.stderr, flush=True)

    def line(self) -> str:
        new = self.done - self.first
        mins = (time.monotonic() - self._t0) / 60.0
        rate = new / mins if mins > 0 and new else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.1f} min" if rate > 0 else "?"
        bad = f", {self.failed} lost" if self.failed else ""
        return (f"{self.label}: {self.done}/{self.total} trials, {rate:.1f} trials/min, "
                f"ETA {eta}{bad}   ")  # fmt: skip

    def close(self) -> None:
        if self.enabled and self._tty and self.done < self.total:
            print(file=sys.stderr, flush=True)


def run_tasks(
    backend: Backend,
    tasks: list[tuple[str, Callable[..., Any], tuple[Any, ...]]],
    on_done: Callable[[Done], None],
    progress: Progress | None = None,
) -> None:
    """Submit ``tasks`` (key, fn, args) and pass each :class:`Done` to ``on_done`` as it ends.

    On any exception or interrupt the outstanding tasks are cancelled (what was
    passed to ``on_done`` stays) and the exception propagates; the backend is closed.
    """
    try:
        for key, fn, args in tasks:
            backend.submit(key, fn, *args)
        for done in backend.as_completed():
            on_done(done)
            if progress is not None:
                progress.update(done.error is None)
    except BaseException:
        backend.cancel()
        raise
    finally:
        if progress is not None:
            progress.close()
        backend.close()
