import os
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest

from snakeshape.errors import SimulationError, SnakeshapeError
from snakeshape.kinematics.robot import preset_robot
from snakeshape.sim import gl
from snakeshape.sim.twin import MujocoRobot
from snakeshape.sim.video import VideoRecorder

ALL = {
    "libEGL.so.1",
    "libOpenGL.so.0",
    "libGL.so.1",
    "libEGL_mesa.so.0",
    "libOSMesa.so.8",
}


def loader(available):
    return lambda name: name in available


@pytest.mark.parametrize(
    ("env", "available", "backend"),
    [
        ({}, ALL, "egl"),
        ({}, ALL - {"libEGL.so.1"}, "osmesa"),
        ({}, ALL - {"libOpenGL.so.0", "libGL.so.1"}, "osmesa"),
        ({}, ALL - {"libEGL_mesa.so.0"}, "osmesa"),  # EGL without a driver: OSMesa first
        ({}, ALL - {"libEGL_mesa.so.0", "libOSMesa.so.8"}, "egl"),
        ({}, {"libEGL.so.1", "libGL.so.1", "libEGL_nvidia.so.0"}, "egl"),
        ({}, {"libOSMesa.so.6"}, "osmesa"),
        ({"PYOPENGL_PLATFORM": "osmesa"}, ALL, "osmesa"),
        ({"PYOPENGL_PLATFORM": "egl"}, ALL - {"libEGL_mesa.so.0"}, "egl"),
        ({"MUJOCO_GL": "glfw"}, ALL, "glfw"),
        ({"MUJOCO_GL": "osmesa"}, set(), "osmesa"),
        ({}, set(), None),
    ],
)
def test_backend_selection(env, available, backend):
    environ = dict(env)
    c = gl.configure(environ, loader(available), "linux")
    assert c.backend == backend
    assert environ.get("MUJOCO_GL") == (env.get("MUJOCO_GL") or backend)
    assert c.source == ("user" if "MUJOCO_GL" in env else "probe" if backend else "none")


def test_explicit_value_is_never_overridden():
    environ = {"MUJOCO_GL": "EGL "}
    assert gl.configure(environ, loader(set()), "linux").source == "user"
    assert environ == {"MUJOCO_GL": "EGL "}


def test_nothing_probed_off_linux():
    environ: dict[str, str] = {}
    assert gl.configure(environ, loader(ALL), "darwin").backend is None
    assert environ == {}


def test_missing_libraries_are_named():
    c = gl.select_backend({}, loader({"libGL.so.1"}), "linux")
    msg = c.advice()
    for part in ["libEGL.so.1", "libosmesa6", "libOSMesa.so", "--no-video"]:
        assert part in msg
    assert "libegl1 libegl-mesa0 libgl1-mesa-dri" in msg
    assert "libOpenGL.so.0" not in msg  # libGL.so.1 serves


def test_recorder_error_gives_the_advice(monkeypatch):
    import mujoco

    def no_gl(*args, **kwargs):
        raise RuntimeError("cannot initialize EGL")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl, "_CHOICE", gl.select_backend({}, loader(set()), "linux"))
    with pytest.raises(SimulationError) as info:
        VideoRecorder(object())
    msg = str(info.value)
    assert "cannot initialize EGL" in msg and "libEGL.so.1 or libEGL.so (Debian: libegl1)" in msg
    assert "libosmesa6" in msg and "--no-video" in msg and "MUJOCO_GL unset" in msg


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"width": 161}, "width"),
        ({"height": 8}, "height"),
        ({"every": 0}, "every"),
        ({"every": 1.5}, "every"),
    ],
)
def test_bad_sizes_refused(kw, match):
    with pytest.raises(SnakeshapeError, match=match):
        VideoRecorder(object(), **kw)


def _recorder(**kw):
    """A twin and a recorder; skips only where no offscreen library exists at all."""
    tw = MujocoRobot(preset_robot("t2-snake-3.1"), head_position=(0, 0, 0.051))
    c = gl.choice()
    if c.late and not os.environ.get("CI"):
        pytest.skip("mujoco was imported before snakeshape.sim chose MUJOCO_GL")
    try:
        rec = VideoRecorder(tw.model, width=160, height=120, **kw)
    except SimulationError as exc:
        if c.backend is not None or os.environ.get("CI"):
            raise
        pytest.skip(str(exc))
    return tw, rec


def _frames(path):
    return imageio_ffmpeg.count_frames_and_secs(str(path))[0]


def test_streams_frames_and_snapshot(tmp_path):
    tw, rec = _recorder(every=2)
    rec.open(tmp_path / "v.mp4", fps=10)
    for k in range(20):
        tw.advance()
        rec.capture(tw.data, tw.com())
        if k == 4:
            rec.mark_snapshot()
            marked = rec.snapshot()
    assert not hasattr(rec, "frames")
    assert rec.frame_count == 10
    assert rec.close() == tmp_path / "v.mp4"
    assert rec.close() == tmp_path / "v.mp4"  # idempotent
    assert _frames(tmp_path / "v.mp4") == 10
    rec.write_snapshot(tmp_path / "s.png")
    png = iio.imread(tmp_path / "s.png")
    assert png.shape == (120, 160, 3) and np.std(png) > 1.0  # not a blank image
    np.testing.assert_array_equal(png, marked)


def test_memory_does_not_grow_with_frames(tmp_path):
    tw, rec = _recorder(every=1)
    rec.open(tmp_path / "v.mp4")
    tw.advance()
    rec.capture(tw.data, tw.com())
    tracemalloc.start()
    for _ in range(150):
        tw.advance()
        rec.capture(tw.data, tw.com())
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rec.close()
    assert peak < 1e6 < 150 * 160 * 120 * 3  # holding the frames would take 8.6 MB


def test_interrupted_run_leaves_a_playable_mp4(tmp_path):
    tw, rec = _recorder(every=1)
    rec.open(tmp_path / "v.mp4")
    with pytest.raises(KeyboardInterrupt):
        try:
            for k in range(100):
                tw.advance()
                rec.capture(tw.data, tw.com())
                if k == 11:
                    raise KeyboardInterrupt
        finally:
            rec.close()
    assert _frames(tmp_path / "v.mp4") == 12


def test_failed_encoder_does_not_stop_the_run(tmp_path):
    tw, rec = _recorder(every=1)
    rec.open(tmp_path / "v.mp4")
    rec.encoder.kill()  # as if the disk filled up
    rec.encoder.wait()
    for _ in range(5):
        tw.advance()
        rec.capture(tw.data, tw.com())
    assert rec.error is not None and "encoding stopped" in rec.error
    with pytest.raises(SimulationError, match="encoding stopped"):
        rec.close()
    rec.write_snapshot(tmp_path / "s.png")  # the frame is still there


CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from snakeshape.kinematics.robot import preset_robot
    from snakeshape.sim.twin import MujocoRobot
    from snakeshape.sim.video import VideoRecorder
    tw = MujocoRobot(preset_robot("t2-snake-3.1"), head_position=(0, 0, 0.051))
    rec = VideoRecorder(tw.model, width=160, height=120, every=1)
    from snakeshape.signals import terminate_as_interrupt
    rec.open(sys.argv[1])
    try:
        with terminate_as_interrupt():
            for k in range(100):
                tw.advance()
                rec.capture(tw.data, tw.com())
                if k == 14:
                    print(os.environ["MUJOCO_GL"], rec.encoder.pid, flush=True)
                    if sys.argv[2] == "kill":
                        os.kill(os.getpid(), signal.SIGKILL)
                    if sys.argv[2] in ("kill", "term"):
                        os.kill(os.getpid(), signal.SIGTERM)
    finally:
        rec.close()
    """
)


def _child(tmp_path, mode):
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    if gl.select_backend(env).backend is None and not os.environ.get("CI"):
        pytest.skip("no offscreen OpenGL library on this machine")
    return subprocess.run(
        [sys.executable, "-c", CHILD, str(tmp_path / "v.mp4"), mode],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def test_renders_without_mujoco_gl_exported(tmp_path):
    r = _child(tmp_path, "close")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] in ("egl", "osmesa")
    assert _frames(tmp_path / "v.mp4") == 100


def test_sigterm_keeps_the_partial_mp4(tmp_path):
    r = _child(tmp_path, "term")
    assert r.returncode == 1 and "Terminated: terminated by SIGTERM" in r.stderr
    assert _frames(tmp_path / "v.mp4") == 15


def test_killed_process_still_leaves_a_playable_mp4(tmp_path):
    r = _child(tmp_path, "kill")
    assert r.returncode == -signal.SIGKILL, r.stderr
    pid = int(r.stdout.split()[1])
    deadline = time.monotonic() + 30
    while os.path.exists(f"/proc/{pid}") and time.monotonic() < deadline:
        time.sleep(0.05)  # ffmpeg sees the end of its input and finishes the file
    assert _frames(tmp_path / "v.mp4") == 15
