"""Offscreen video of a run: MuJoCo's renderer (EGL or OSMesa) streamed to ffmpeg."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import tempfile
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from snakeshape.errors import SimulationError, SnakeshapeError
from snakeshape.sim import gl

_MASKED = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT/SIGTERM until the block ends, so a frame reaches ffmpeg whole."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover (Windows)
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _MASKED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _finish_encoder(proc: subprocess.Popen[bytes], timeout: float | None = None) -> int:
    """Close ffmpeg's input (it then writes the MP4 trailer) and wait for it."""
    if proc.stdin is not None and not proc.stdin.closed:
        with contextlib.suppress(OSError):
            proc.stdin.close()
    try:
        return proc.wait(timeout)
    except BaseException:
        proc.kill()
        proc.wait()
        raise


class VideoRecorder:
    """Renders a tracking camera and streams each frame to an MP4 as it is rendered.

    Memory stays bounded whatever the run length: one frame buffer, one copy for
    the snapshot, and ffmpeg (in its own process) encoding from a pipe. The loop
    calls, in this order::

        rec = VideoRecorder(model, width=640, height=480, every=2)  # SimulationError: no GL
        rec.open(out / "run.mp4", fps=20)       # starts the encoder
        try:
            ...                                 # each control period:
            rec.capture(data, lookat)           # renders and encodes every ``every``-th call
            rec.mark_snapshot()                 # optional: keep this frame for the snapshot
        finally:
            try:
                video = rec.close()             # finishes the MP4, frees the renderer
                rec.write_snapshot(out / "snapshot.png")  # marked frame, else the last
            except SimulationError as exc:
                video_error = str(exc)

    ``close()`` after an exception or Ctrl-C still writes a playable MP4 of the
    frames so far; the encoder runs in its own session, so a terminal's Ctrl-C does
    not reach it, and if Python dies without closing, ffmpeg sees the end of its
    input and finishes the file too. An encoder that fails mid-run (disk full)
    does not stop the run: ``capture`` stops streaming, keeps the reason in
    :attr:`error`, and ``close()`` raises it as :class:`SimulationError`.

    Rendering needs an OpenGL backend without a display (see :mod:`snakeshape.sim.gl`);
    when there is none the constructor raises :class:`SimulationError` naming the
    missing library and its Debian package.
    """

    def __init__(self, model: Any, width: int = 640, height: int = 480, every: int = 2):
        for name, v in (("width", width), ("height", height)):
            if not isinstance(v, int) or isinstance(v, bool) or v < 16 or v % 2:
                raise SnakeshapeError(f"video {name} must be an even integer >= 16, got {v!r}")
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            raise SnakeshapeError(f"video every must be an integer >= 1, got {every!r}")
        try:
            import mujoco

            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:
            c = gl.choice()
            value = os.environ.get("MUJOCO_GL")
            how = {"user": "as set", "probe": "chosen by snakeshape"}.get(c.source, "")
            setting = f"MUJOCO_GL={value} {how}".strip() if value else "MUJOCO_GL unset"
            raise SimulationError(
                f"offscreen rendering unavailable ({setting}): {exc}. {c.advice()}"
            ) from None
        self._mj = mujoco
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 1.9
        self.camera.azimuth = 125.0
        self.camera.elevation = -22.0
        self.option = mujoco.MjvOption()
        self.width, self.height, self.every = width, height, every
        self._frame = np.zeros((height, width, 3), dtype=np.uint8)
        self._snapshot: np.ndarray | None = None
        self._tick = 0
        self._count = 0
        self._path: Path | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._stderr: IO[bytes] | None = None
        self._finalizer: weakref.finalize | None = None
        self._error: str | None = None
        self._closed = False

    @property
    def frame_count(self) -> int:
        """Frames rendered (and sent to the encoder while it ran)."""
        return self._count

    @property
    def error(self) -> str | None:
        """Why encoding stopped early, or ``None``."""
        return self._error

    @property
    def encoder(self) -> subprocess.Popen[bytes] | None:
        """The running encoder process (ffmpeg), or ``None`` before ``open``/after ``close``."""
        return self._proc

    def open(self, path: Path, fps: int = 20) -> None:
        """Start encoding to ``path`` (H.264 MP4) at ``fps`` frames per second.

        20 fps of frames taken every 2nd 0.05 s control period play at 2× real time.
        """
        if self._closed or self._proc is not None:
            raise SimulationError("VideoRecorder.open: already opened or closed")
        if not isinstance(fps, int) or isinstance(fps, bool) or not 1 <= fps <= 240:
            raise SnakeshapeError(f"video fps must be an integer in [1, 240], got {fps!r}")
        try:
            import imageio_ffmpeg

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except Exception as exc:
            raise SimulationError(f"writing MP4 needs imageio-ffmpeg: {exc}") from None
        path = Path(path)
        cmd = [
            exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
            "-s", f"{self.width}x{self.height}", "-r", str(fps), "-i", "-", "-an",
            "-vcodec", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p", "-crf", "25",
            str(path),
        ]  # fmt: skip
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (kept while ffmpeg runs)
        try:
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=self._stderr,
                start_new_session=True,
            )
        except OSError as exc:
            self._stderr.close()
            raise SimulationError(f"{path}: cannot start ffmpeg ({exc})") from None
        self._path = path
        self._finalizer = weakref.finalize(self, _finish_encoder, self._proc)

    def capture(self, data: Any, lookat: np.ndarray) -> None:
        """Render and encode a frame every ``every`` calls (one call per control period)."""
        if self._proc is None or self._closed:
            raise SimulationError("VideoRecorder.capture: call open() first")
        self._tick += 1
        if (self._tick - 1) % self.every:
            return
        self.camera.lookat[:] = lookat
        self._renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        flags = self._renderer.scene.flags
        flags[self._mj.mjtRndFlag.mjRND_SHADOW] = False  # 3-6x faster on software GL
        flags[self._mj.mjtRndFlag.mjRND_REFLECTION] = False
        self._renderer.render(out=self._frame)
        self._count += 1
        if self._error is None:
            self._send(self._frame.data.cast("B"))

    def _send(self, buf: memoryview) -> None:
        assert self._proc is not None and self._proc.stdin is not None
        fd = self._proc.stdin.fileno()
        try:
            with _signals_deferred():
                off = 0
                while off < len(buf):
                    off += os.write(fd, buf[off:])
        except OSError as exc:
            self._error = f"{self._path}: encoding stopped ({exc.strerror}){self._ffmpeg_says()}"

    def _ffmpeg_says(self) -> str:
        if self._stderr is None:
            return ""
        with contextlib.suppress(OSError):
            self._stderr.seek(0)
            text = self._stderr.read()[-400:].decode(errors="replace").strip()
            if text:
                return ": ffmpeg: " + " ".join(text.split())
        return ""

    def mark_snapshot(self) -> None:
        """Keep a copy of the latest frame for :meth:`write_snapshot`."""
        if self._count == 0:
            return
        if self._snapshot is None:
            self._snapshot = self._frame.copy()
        else:
            self._snapshot[...] = self._frame

    def snapshot(self) -> np.ndarray | None:
        """The marked frame, else the latest one, ``(height, width, 3)`` uint8; ``None``
        before any frame."""
        if self._snapshot is not None:
            return self._snapshot.copy()
        return self._frame.copy() if self._count else None

    def close(self) -> Path | None:
        """Finish the MP4 and free the renderer; returns its path (``None`` if never opened).

        Safe to call after an exception and more than once (later calls return the
        path, or ``None``, without raising). Raises :class:`SimulationError` when no
        frame was captured or encoding failed.
        """
        if self._closed:
            return self._path if self._error is None else None
        self._closed = True
        with contextlib.suppress(Exception):
            self._renderer.close()
        if self._proc is None:
            return None
        if self._finalizer is not None:
            self._finalizer.detach()
        rc = _finish_encoder(self._proc)
        if self._error is None and rc != 0:
            self._error = f"{self._path}: ffmpeg exited with {rc}{self._ffmpeg_says()}"
        if self._error is None and self._count == 0:
            self._error = f"{self._path}: no frames were captured"
            with contextlib.suppress(OSError):
                self._path.unlink()  # type: ignore[union-attr]
        if self._stderr is not None:
            self._stderr.close()
        if self._error is not None:
            raise SimulationError(self._error)
        return self._path

    def write_snapshot(self, path: Path) -> Path:
        """The marked frame (else the last one) as PNG."""
        frame = self.snapshot()
        if frame is None:
            raise SimulationError(f"{path}: no frames were captured")
        try:
            import imageio.v3 as iio

            iio.imwrite(path, frame)
        except OSError as exc:
            raise SimulationError(f"{path}: cannot write snapshot ({exc})") from None
        return Path(path)
