import json
import subprocess
import sys
from pathlib import Path

import pytest

from snakeshape.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name", ["straight", "turn", "step-climb", "helix"])
def test_curve_examples(tmp_path, name):
    assert main(["curve", str(EXAMPLES / "curves" / f"{name}.toml"), "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert len(m["joint_angles_rad"]) == 17
    assert len(m["wheel_speed_ratio"]) == 9
    for key in ("fit_error_max_m", "fit_error_mean_m", "limit_violations"):
        assert key in m
    assert m["fit_error_max_m"] < 0.02
    assert (tmp_path / "curve.png").stat().st_size > 10_000


def test_curve_reports_saturation(tmp_path):
    spec = tmp_path / "tight.toml"
    spec.write_text('robot = "t2-snake-3.1"\n[[segments]]\nlength = 2.0\nkappa_y = 9.0\n')
    assert main(["curve", str(spec), "--out", str(tmp_path / "o")]) == 0
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["limit_violations"] == 9
    assert max(abs(a) for a in m["joint_angles_rad"]) <= m["joint_limits_rad"][0] + 1e-12


@pytest.mark.parametrize(
    "text, needle",
    [
        ("robot = 'nope'\n[[segments]]\nlength = 1.0\n", "unknown robot preset"),
        ("[[segments]]\nlength = -1.0\n", "segments[0].length"),
        ("[[segments]]\nlength = 1.0\nkappa_y = nan\n", "kappa_y"),
        ("[[segments]\n", "not valid TOML"),
        ("robot = 't2-snake-3.1'\n", "segments"),
        ("[[segments]]\nkappa_y = 1.0\n", "missing key 'length'"),
        ("[robot]\nn_wheels = 1\n[[segments]]\nlength = 1.0\n", "n_wheels"),
        ("[[segments]]\nlength = 1.0\nkapa_y = 1.0\n", "unknown key"),
    ],
)
def test_bad_specs_exit_nonzero_with_one_line(tmp_path, text, needle):
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    r = subprocess.run(
        [sys.executable, "-m", "snakeshape", "curve", str(spec), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_missing_file(tmp_path, capsys):
    assert main(["curve", str(tmp_path / "none.toml"), "--out", str(tmp_path)]) != 0
    assert "cannot read" in capsys.readouterr().err
