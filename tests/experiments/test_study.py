import json

import pytest

from snakeshape.cli import main
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.study import run_study


def test_small_study_runs_and_resumes(tmp_path):
    s = run_study("step-field", 2, 0, 2, tmp_path, ("shape-shift", "auto"), progress=False)
    per = s["per_method"]
    assert per["shape-shift"]["trials"] == 2 and per["auto"]["trials"] == 2
    assert 0.0 <= per["auto"]["success_rate"] <= 1.0
    for f in ("summary.json", "summary.md", "study.png"):
        assert (tmp_path / f).exists()
    trials = tmp_path / "trials"
    keep = trials / "auto-0.json"
    stamp = keep.stat().st_mtime_ns
    (trials / "auto-1.json").unlink()  # as if the study had been interrupted
    s2 = run_study("step-field", 2, 0, 1, tmp_path, ("shape-shift", "auto"), progress=False)
    assert keep.stat().st_mtime_ns == stamp  # finished trials are not rerun
    assert (trials / "auto-1.json").exists()
    # deterministic per seed: the rerun trial gives the same result
    assert s2["per_method"] == s["per_method"]
    assert json.loads((tmp_path / "summary.json").read_text())["trials"] == 2


@pytest.mark.parametrize(
    "kw, needle",
    [({"trials": 0}, "--trials"), ({"workers": 0}, "--workers"),
     ({"methods": ("magic",)}, "unknown method")],
)  # fmt: skip
def test_bad_study_input(tmp_path, kw, needle):
    args = {"scenario": "step-field", "trials": 1, "seed": 0, "workers": 1, "out": tmp_path,
            "methods": ("auto",), "progress": False, **kw}  # fmt: skip
    with pytest.raises(SnakeshapeError, match=needle):
        run_study(**args)


def test_study_cli_errors(tmp_path, capsys):
    assert main(["study", "step-field", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials" in capsys.readouterr().err
    assert main(["study", "step-field", "--trials", "1", "--workers", "-1", "--out",
                 str(tmp_path)]) == 2  # fmt: skip
    assert main(["study", "stuck-initial", "--trials", "1", "--out", str(tmp_path)]) == 2
    assert "autonomy" in capsys.readouterr().err
    assert main(["study", "step-field", "--trials", "1", "--methods", "x", "--out",
                 str(tmp_path)]) == 2  # fmt: skip
    assert "unknown method" in capsys.readouterr().err
