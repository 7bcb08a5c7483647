import json
from pathlib import Path

import numpy as np
import pytest

from snakeshape.autonomy.preview import preview
from snakeshape.cli import main
from snakeshape.config.specs import load_preview_spec
from snakeshape.control.local_control import LocalSettings
from snakeshape.kinematics.deforming import DeformingPart

SPEC = Path(__file__).resolve().parents[2] / "examples" / "preview" / "paper-4-1.toml"

# METHOD §7 reference kinematic run, with the tolerance the method note asks for
REFERENCE = {
    "max_position_error_m": 6.5e-5,
    "max_orientation_error_rad": 2.7e-5,
    "d_c_initial_m": 0.231,
    "d_c_at_T_m": 0.028,
    "middle_height_initial_m": 0.045,
    "middle_height_final_m": 0.22,
    "max_joint_ratio": 0.51,
}


def test_reference_run_matches_method():
    spec = load_preview_spec(SPEC)
    m = preview(
        spec.robot, spec.initial_joint_angles, spec.part, spec.settings, spec.duration, spec.period
    ).metrics()
    for key, ref in REFERENCE.items():
        assert m[key] == pytest.approx(ref, rel=0.04), key
    assert m["v2_min"] > 5e2 and m["v2_max"] < 6.5e3
    assert m["ok"]


def test_preview_cli(tmp_path):
    assert main(["preview", str(SPEC), "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    keys = ["max_position_error_m", "max_orientation_error_rad", "d_c_initial_m", "d_c_at_T_m",
            "v2_min", "v2_max", "max_joint_ratio", "max_joint_speed_rad_s", "flags"]  # fmt: skip
    for key in keys:
        assert key in m
    for fig in ("fig9b_error.png", "fig9c_v2_dc.png", "joint_angles.png", "body_3d.png"):
        assert (tmp_path / fig).stat().st_size > 10_000


def test_preview_flags_bad_settings(robot):
    part = DeformingPart(robot, 3, 7)
    below = preview(robot, np.zeros(17), part, LocalSettings(target_point=(0.25, 0, -0.2)))
    assert below.flags["target_below_base"]
    assert below.metrics()["singular_start"]  # a straight start is singular, and damped
    assert np.all(np.abs(below.psi) <= robot.joint_limits + 1e-12)
    far = preview(robot, np.zeros(17), part, LocalSettings(target_point=(0.2, 0.0, 1.5), k_v=-40))
    assert far.flags["excessive_input"] or far.flags["joint_limit"]
    assert np.all(np.abs(far.psi) <= robot.joint_limits + 1e-12)
    assert np.all(np.isfinite(far.psi))


@pytest.mark.parametrize(
    "patch, needle",
    [
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 4\n", "at least 6 joints"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 9\n", "tail wheel"),
        ("[deforming]\nfront_wheel = 3\n", "rear_wheel"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[local]\nk_v = 4.0\n", "k_v"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[initial_joint_angles]\n8 = 3.0\n",
         "outside its limit"),
        ("[deforming]\nfront_wheel = 3\nrear_wheel = 7\n[local]\ntarget_point = [1, 2]\n",
         "target_point"),
    ],
)  # fmt: skip
def test_bad_preview_specs(tmp_path, capsys, patch, needle):
    p = tmp_path / "bad.toml"
    p.write_text('robot = "t2-snake-3.1"\n' + patch)
    assert main(["preview", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
