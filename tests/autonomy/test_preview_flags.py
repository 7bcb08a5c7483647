"""The target-reach flag and the typed preview summary."""

import numpy as np

from snakeshape.autonomy.preview import PreviewSummary, preview
from snakeshape.control.local_control import LocalSettings
from snakeshape.kinematics.deforming import DeformingPart

BENT = np.zeros(17)
BENT[7], BENT[9] = 0.25, -0.5  # the reference run's start (joints 8 and 10)


def test_a_target_metres_away_is_flagged(robot):
    part = DeformingPart(robot, 3, 7)
    far = preview(robot, BENT, part, LocalSettings(target_point=(6.0, 0.0, 0.5)), 5.0)
    s = far.summary()
    assert "target_unreachable" in s.flags and not s.ok
    assert s.d_c_final_m > 5.0  # the arch cannot approach it


def test_the_paper_target_is_not_flagged(robot):
    part = DeformingPart(robot, 3, 7)
    s = preview(robot, BENT, part, LocalSettings(target_point=(0.25, 0.0, 0.25)), 10.0).summary()
    assert s.ok and s.flags == () and "target_unreachable" in s.checked
    assert s.d_c_final_m < 0.2 * s.d_c_initial_m


def test_summary_json_form(robot):
    part = DeformingPart(robot, 3, 7)
    res = preview(robot, BENT, part, LocalSettings(target_point=(0.25, 0.0, -0.1)), 2.0)
    s = res.summary()
    assert isinstance(s, PreviewSummary) and s.flags == ("target_below_base",)
    j = res.metrics()
    assert j["flags"]["target_below_base"] is True and j["flags"]["joint_limit"] is False
    assert j["ok"] is False and j["d_c_initial_m"] == s.d_c_initial_m
