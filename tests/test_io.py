import json
import math
import os

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.io import check_out, prepare_out, write_json


def test_write_json_plain_values(tmp_path):
    p = tmp_path / "m.json"
    write_json(p, {"a": np.float64(1.5), "b": np.arange(3), "c": math.nan, "d": -math.inf})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": "-inf"}
    assert [q.name for q in tmp_path.iterdir()] == ["m.json"]  # no temporary file left


def test_write_json_replaces_atomically(tmp_path, monkeypatch):
    p = tmp_path / "m.json"
    write_json(p, {"v": 1})

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(SnakeshapeError, match=r"m\.json: cannot write \(No space left on device\)"):
        write_json(p, {"v": 2})
    assert json.loads(p.read_text()) == {"v": 1}  # the earlier version is intact
    assert [q.name for q in tmp_path.iterdir()] == ["m.json"]


def test_write_json_folder_removed(tmp_path):
    gone = tmp_path / "gone"
    gone.mkdir()
    gone.rmdir()
    with pytest.raises(SnakeshapeError, match=r"gone/metrics\.json: cannot write"):
        write_json(gone / "metrics.json", {"v": 1})


def test_write_json_unserialisable_touches_nothing(tmp_path):
    with pytest.raises(TypeError):
        write_json(tmp_path / "m.json", {"v": object()})
    assert list(tmp_path.iterdir()) == []


def test_check_out_creates_nothing(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_out(target) == target
    assert list(tmp_path.iterdir()) == []
    assert check_out(tmp_path) == tmp_path


@pytest.mark.parametrize("sub", ["f", "f/x", "f/x/y"])
def test_check_out_refuses_a_file_in_the_path(tmp_path, sub):
    (tmp_path / "f").write_text("")
    with pytest.raises(SnakeshapeError, match=r"--out .*f"):
        check_out(tmp_path / sub)
    assert [q.name for q in tmp_path.iterdir()] == ["f"]


def test_check_out_refuses_empty_and_dangling_link(tmp_path):
    with pytest.raises(SnakeshapeError, match="empty"):
        check_out("")
    (tmp_path / "l").symlink_to(tmp_path / "nowhere")
    with pytest.raises(SnakeshapeError, match="link to nothing"):
        check_out(tmp_path / "l")


def test_check_out_refuses_unwritable(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "access", lambda p, mode: False)  # root may write anywhere
    with pytest.raises(SnakeshapeError, match="not writable"):
        check_out(tmp_path)
    with pytest.raises(SnakeshapeError, match=r"cannot create folder \(.* is not writable\)"):
        check_out(tmp_path / "new")


def test_prepare_out(tmp_path):
    assert prepare_out(tmp_path / "x" / "y").is_dir()
    (tmp_path / "f").write_text("")
    with pytest.raises(SnakeshapeError, match="cannot create folder"):
        prepare_out(tmp_path / "f" / "z")


def test_runs_record_their_environment(tmp_path):
    """metrics.json says which control backend and versions made the figures."""
    import importlib.util
    import json

    import pytest

    pytest.importorskip("mujoco")
    from snakeshape.control import kernels
    from snakeshape.experiments.runner import run_scenario
    from snakeshape.experiments.scenario import load_scenario

    run_scenario(load_scenario("flat"), tmp_path, video=False)
    env = json.loads((tmp_path / "metrics.json").read_text())["environment"]
    assert env["control_backend"] == ("numba" if kernels.AVAILABLE else "numpy")
    assert env["numpy"] and env["snakeshape"]
    assert (env["numba"] is not None) == (importlib.util.find_spec("numba") is not None)
