"""Choice of MuJoCo's offscreen OpenGL backend, made before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and on Linux
defaults to GLFW, which needs a display. :func:`configure` runs from
``snakeshape/sim/__init__.py`` (every import of ``snakeshape.sim`` precedes the
package's import of MuJoCo): if ``MUJOCO_GL`` is unset it probes, with
:mod:`ctypes`, for EGL and then OSMesa and sets ``MUJOCO_GL`` to the first that
loads. An explicit ``MUJOCO_GL`` is never overridden. The outcome stays available
through :func:`choice` so that a renderer that fails can say what is missing.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable, MutableMapping, Sequence
from dataclasses import dataclass

Loader = Callable[[str], bool]


@dataclass(frozen=True)
class _Lib:
    """Alternative file names of one shared library and the Debian package that has it."""

    names: tuple[str, ...]
    package: str


# EGL through glvnd: the dispatch library, a GL library for PyOpenGL, a vendor driver.
EGL_LIB = _Lib(("libEGL.so.1", "libEGL.so"), "libegl1")
GL_LIB = _Lib(("libOpenGL.so.0", "libGL.so.1"), "libopengl0")
EGL_VENDOR_LIB = _Lib(("libEGL_mesa.so.0", "libEGL_nvidia.so.0"), "libegl-mesa0 libgl1-mesa-dri")
OSMESA_LIB = _Lib(("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"), "libosmesa6")
EGL_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri"
OSMESA_PACKAGES = "libosmesa6"


@dataclass(frozen=True)
class GLChoice:
    """Outcome of the backend selection.

    Attributes:
        backend: the value ``MUJOCO_GL`` has (``"egl"``, ``"osmesa"``, the user's own
            value) or ``None`` when nothing was set and no offscreen library loads.
        source: ``"user"`` (``MUJOCO_GL`` was set), ``"probe"`` (chosen here) or
            ``"none"``; ``"platform"`` off Linux, where nothing is probed.
        missing: the libraries the probe could not load, each with its Debian package.
        late: ``mujoco`` was already imported when the choice was made, so a value
            set here came too late to take effect.
    """

    backend: str | None
    source: str
    missing: tuple[str, ...] = ()
    late: bool = False

    def advice(self) -> str:
        """What is missing and how to get rendering, for an error message."""
        skip = "or run with --no-video to skip the video"
        if self.late:
            return (
                "mujoco was imported before snakeshape.sim could choose MUJOCO_GL; "
                f"export MUJOCO_GL=egl (or osmesa) before starting Python, {skip}"
            )
        if self.source == "none":
            return (
                f"no offscreen OpenGL library loads: {'; '.join(self.missing)}. Install "
                f"Debian's {EGL_PACKAGES} (EGL) or {OSMESA_PACKAGES} (OSMesa), {skip}"
            )
        if self.backend == "egl":
            return (
                f"EGL needs Debian's {EGL_PACKAGES} (or set MUJOCO_GL=osmesa with "
                f"{OSMESA_PACKAGES}), {skip}"
            )
        if self.backend == "osmesa":
            return f"OSMesa needs Debian's {OSMESA_PACKAGES} (or EGL: {EGL_PACKAGES}), {skip}"
        return (
            f"unset MUJOCO_GL to let snakeshape pick EGL or OSMesa, or set MUJOCO_GL=egl "
            f"({EGL_PACKAGES}) or osmesa ({OSMESA_PACKAGES}), {skip}"
        )


def can_load(name: str) -> bool:
    """Whether the shared library ``name`` loads with :func:`ctypes.CDLL`."""
    try:
        ctypes.CDLL(name)
    except OSError:
        return False
    return True


def _first(lib: _Lib, load: Loader) -> str | None:
    return next((n for n in lib.names if load(n)), None)


def _describe(lib: _Lib) -> str:
    return f"{' or '.join(lib.names)} (Debian: {lib.package})"


def select_backend(
    environ: MutableMapping[str, str] | None = None,
    load: Loader = can_load,
    platform: str = sys.platform,
) -> GLChoice:
    """Pick a backend without changing anything.

    Order: an explicit ``MUJOCO_GL``; else ``PYOPENGL_PLATFORM`` if it names egl or
    osmesa (MuJoCo refuses a mismatch); else EGL with a vendor driver; else OSMesa;
    else EGL whose vendor driver was not recognised; else none.
    """
    env = os.environ if environ is None else environ
    user = env.get("MUJOCO_GL", "").strip()
    if user:
        return GLChoice(user.lower(), "user")
    if not platform.startswith("linux"):
        return GLChoice(None, "platform")
    pyopengl = env.get("PYOPENGL_PLATFORM", "").strip().lower()
    egl_ok = _first(EGL_LIB, load) is not None and _first(GL_LIB, load) is not None
    osmesa_ok = pyopengl != "egl" and _first(OSMESA_LIB, load) is not None
    if pyopengl == "osmesa":
        egl_ok = False
    if egl_ok and pyopengl != "egl" and _first(EGL_VENDOR_LIB, load) is None and osmesa_ok:
        return GLChoice("osmesa", "probe")
    if egl_ok:
        return GLChoice("egl", "probe")
    if osmesa_ok:
        return GLChoice("osmesa", "probe")
    missing = [_describe(lib) for lib in (EGL_LIB, GL_LIB) if _first(lib, load) is None]
    missing.append(_describe(OSMESA_LIB))
    return GLChoice(None, "none", tuple(missing))


_CHOICE: GLChoice | None = None


def configure(
    environ: MutableMapping[str, str] | None = None,
    load: Loader = can_load,
    platform: str = sys.platform,
) -> GLChoice:
    """Select a backend and set ``MUJOCO_GL`` to it if it was unset.

    With the default ``environ`` (the process environment) the choice is also
    remembered for :func:`choice`.
    """
    global _CHOICE
    env = os.environ if environ is None else environ
    c = select_backend(env, load, platform)
    if c.source == "probe" and c.backend is not None:
        env["MUJOCO_GL"] = c.backend
        if environ is None and "mujoco" in sys.modules:
            c = GLChoice(c.backend, c.source, c.missing, late=True)
    if environ is None:
        _CHOICE = c
    return c


def choice() -> GLChoice:
    """The choice :func:`configure` made (making it now if it has not run)."""
    return _CHOICE if _CHOICE is not None else configure()


__all__: Sequence[str] = ("GLChoice", "can_load", "choice", "configure", "select_backend")
