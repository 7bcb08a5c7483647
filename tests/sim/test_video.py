import os

import numpy as np
import pytest

from snakeshape.errors import SimulationError
from snakeshape.kinematics.robot import preset_robot
from snakeshape.sim.twin import MujocoRobot


def test_renders_frames(tmp_path):
    """Offscreen rendering (CI installs Mesa's EGL; elsewhere a missing GL skips)."""
    from snakeshape.sim.video import VideoRecorder

    tw = MujocoRobot(preset_robot("t2-snake-3.1"), head_position=(0, 0, 0.051))
    try:
        rec = VideoRecorder(tw.model, width=160, height=120, every=1)
    except SimulationError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(str(exc))
    for _ in range(5):
        tw.advance()
        rec.capture(tw.data, tw.com())
    assert len(rec.frames) == 5 and rec.frames[0].shape == (120, 160, 3)
    assert np.std(rec.frames[-1]) > 1.0  # not a blank image
    path = rec.write(tmp_path / "v.mp4")
    rec.close()
    assert path.stat().st_size > 1000
