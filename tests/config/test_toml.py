import pytest

from snakeshape.cli import main
from snakeshape.config.specs import load_curve_spec, load_preview_spec, load_robot_toml
from snakeshape.config.toml import MAX_FILE_BYTES, load_toml_file
from snakeshape.errors import ConfigError
from snakeshape.experiments.scenario import load_scenario

GOOD = "[[segments]]\nlength = 1.0\n"


def _write(tmp_path, kind):
    p = tmp_path / "spec.toml"
    if kind == "binary":
        p.write_bytes(bytes(range(256)) * 4)
    elif kind == "utf16":
        p.write_bytes(GOOD.encode("utf-16"))
    elif kind == "latin1":
        p.write_bytes("name = 'caf\u00e9'\n".encode("latin-1"))
    elif kind == "directory":
        p.mkdir()
    elif kind == "empty":
        p.write_text("")
    elif kind == "blank":
        p.write_text("\n  \n")
    elif kind == "missing":
        pass
    elif kind == "syntax":
        p.write_text("[[segments]\n")
    elif kind == "deep":
        p.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    elif kind == "huge":
        p.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    return p


CASES = {
    "binary": "binary file",
    "utf16": "UTF-16 text; TOML files must be UTF-8",
    "latin1": "not UTF-8 text (byte 0xe9",
    "directory": "is a directory",
    "empty": "is empty",
    "blank": "is empty",
    "missing": "cannot read",
    "syntax": "not valid TOML",
    "deep": "not valid TOML",
    "huge": "the limit is",
}


LOADERS = [load_toml_file, load_curve_spec, load_preview_spec, load_robot_toml,
           lambda p: load_scenario(str(p))]  # fmt: skip


@pytest.mark.parametrize("kind", CASES)
@pytest.mark.parametrize("loader", LOADERS)
def test_any_file_gives_one_readable_line(tmp_path, kind, loader):
    p = _write(tmp_path, kind)
    with pytest.raises(ConfigError) as e:
        loader(p)
    msg = str(e.value)
    if kind == "missing" and loader.__name__ == "<lambda>":
        assert "unknown scenario" in msg
    else:
        assert CASES[kind] in msg
    assert "\n" not in msg


@pytest.mark.parametrize("kind", ["binary", "utf16", "directory", "empty"])
@pytest.mark.parametrize("cmd", ["curve", "preview", "run"])
def test_cli_refuses_before_creating_anything(tmp_path, capsys, kind, cmd):
    p = _write(tmp_path, kind)
    out = tmp_path / "out"
    assert main([cmd, str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert load_curve_spec(p).curve.s_end == pytest.approx(1.0)


def test_errors_name_the_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[[segments]]\nlength = 'long'\n")
    with pytest.raises(ConfigError, match=r"c\.toml: segments\[0\]\.length must be a number"):
        load_curve_spec(p)
