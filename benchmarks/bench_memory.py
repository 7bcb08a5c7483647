"""Peak memory of a long twin run with video against the same run without.

The MuJoCo twin on flat ground drives straight for ``--seconds`` (default 60 and
140 s) at 0.05 s periods; with video, a 640×480 frame is rendered every 2nd period
and streamed to ``run.mp4``. Each case runs in a fresh subprocess; the peak RSS of
that Python process (``getrusage(RUSAGE_SELF)``) and of the ffmpeg encoder (``VmHWM`` read from
``/proc`` while it runs) are reported. Bounded memory means the Python peak with video
does not grow with the run length.
Run: ``MUJOCO_GL=egl python benchmarks/bench_memory.py`` (or ``--seconds 10``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PERIOD = 0.05
SPEED = 0.05  # m/s


def _hwm_mib(pid: int) -> float:
    """Peak resident memory of a live process (``VmHWM``), MiB; 0 if unreadable."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def child(seconds: float, video: bool, out: Path) -> dict[str, float]:
    import numpy as np

    from snakeshape.kinematics.robot import preset_robot
    from snakeshape.sim.twin import MujocoRobot

    robot = preset_robot("t2-snake-3.1")
    tw = MujocoRobot(robot, head_position=(0, 0, 0.051), period=PERIOD)
    rec = None
    if video:
        from snakeshape.sim.video import VideoRecorder

        rec = VideoRecorder(tw.model, width=640, height=480, every=2)
        rec.open(out / "run.mp4")
    q = np.zeros(robot.n_joints)
    w = np.full((robot.n_wheels, 2), SPEED / robot.wheel_radius)
    t0 = time.perf_counter()
    steps = int(round(seconds / PERIOD))
    ffmpeg_hwm = 0.0
    try:
        for k in range(steps):
            tw.send(q, w)
            tw.advance()
            if rec is not None:
                rec.capture(tw.data, tw.com())
                if k % 100 == 99:
                    ffmpeg_hwm = max(ffmpeg_hwm, _hwm_mib(rec.encoder.pid))  # type: ignore[union-attr]
    finally:
        if rec is not None:
            rec.close()
            rec.write_snapshot(out / "snapshot.png")
    wall = time.perf_counter() - t0
    kib = 1024.0  # ru_maxrss is in KiB on Linux
    return {
        "sim_s": steps * PERIOD,
        "frames": rec.frame_count if rec is not None else 0,
        "wall_s": wall,
        "python_peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / kib,
        "ffmpeg_peak_mib": ffmpeg_hwm,
        "mp4_mib": (out / "run.mp4").stat().st_size / 2**20 if video else 0.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, nargs="+", default=[60.0, 140.0])
    ap.add_argument("--child", nargs=3, metavar=("SECONDS", "VIDEO", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        s, v, out = args.child
        print(json.dumps(child(float(s), v == "1", Path(out))))
        return
    print(f"{'sim s':>6s} {'video':>5s} {'frames':>6s} {'wall s':>7s} "
          f"{'python peak MiB':>15s} {'ffmpeg peak MiB':>15s} {'mp4 MiB':>7s}")  # fmt: skip
    for seconds in args.seconds:
        for video in (False, True):
            with tempfile.TemporaryDirectory() as tmp:
                r = subprocess.run(
                    [sys.executable, __file__, "--child", str(seconds), str(int(video)), tmp],
                    capture_output=True, text=True, check=True,
                )  # fmt: skip
            m = json.loads(r.stdout.strip().splitlines()[-1])
            print(f"{m['sim_s']:6.0f} {'yes' if video else 'no':>5s} {m['frames']:6d} "
                  f"{m['wall_s']:7.1f} {m['python_peak_mib']:15.0f} "
                  f"{m['ffmpeg_peak_mib']:15.0f} {m['mp4_mib']:7.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
