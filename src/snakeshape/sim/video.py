"""Offscreen video of a run (MuJoCo renderer through EGL or OSMesa, imageio for MP4)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from snakeshape.errors import SimulationError


class VideoRecorder:
    """Collects frames from a tracking camera and writes an MP4.

    Rendering needs an OpenGL backend without a display: ``MUJOCO_GL=egl`` (Debian:
    ``libegl1 libegl-mesa0 libgl1-mesa-dri``) or ``osmesa`` (``libosmesa6``). A missing
    library raises :class:`SimulationError` with that advice; callers keep going
    without video.
    """

    def __init__(self, model, width: int = 640, height: int = 480, every: int = 2):
        os.environ.setdefault("MUJOCO_GL", "egl")
        try:
            import mujoco

            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:
            raise SimulationError(
                f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                f"{exc}. Install Debian's libegl1 libegl-mesa0 libgl1-mesa-dri (EGL) or "
                f"libosmesa6 and set MUJOCO_GL=osmesa; or run with --no-video"
            ) from None
        self._mj = mujoco
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = 1.9
        self.camera.azimuth = 125.0
        self.camera.elevation = -22.0
        self.option = mujoco.MjvOption()
        self.frames: list[np.ndarray] = []
        self.every = max(1, int(every))
        self._tick = 0

    def capture(self, data, lookat: np.ndarray) -> None:
        """Render a frame every ``every`` calls (one call per control period)."""
        self._tick += 1
        if (self._tick - 1) % self.every:
            return
        self.camera.lookat[:] = lookat
        self._renderer.update_scene(data, camera=self.camera, scene_option=self.option)
        flags = self._renderer.scene.flags
        flags[self._mj.mjtRndFlag.mjRND_SHADOW] = False  # 3-6x faster on software GL
        flags[self._mj.mjtRndFlag.mjRND_REFLECTION] = False
        self.frames.append(self._renderer.render().copy())

    def write(self, path: Path, fps: int = 20) -> Path:
        """MP4 at ``fps`` (20 fps of frames taken every 2nd 0.05 s period: 2× real time)."""
        try:
            import imageio.v3 as iio
        except ImportError as exc:  # pragma: no cover
            raise SimulationError("writing MP4 needs imageio and imageio-ffmpeg") from exc
        if not self.frames:
            raise SimulationError("no frames were captured")
        iio.imwrite(path, np.stack(self.frames), fps=fps, codec="libx264")
        return path

    def write_frame(self, path: Path, index: int | None = None) -> Path:
        """One frame as PNG (default: the last)."""
        import imageio.v3 as iio

        if not self.frames:
            raise SimulationError("no frames were captured")
        iio.imwrite(path, self.frames[-1 if index is None else index])
        return path

    def close(self) -> None:
        self._renderer.close()
