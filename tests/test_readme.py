"""The README's Python tour runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})


def test_readme_robot_table_loads_as_the_preset():
    """The robot parameters the README gives as TOML are a robot file that loads, and
    they are the preset's (to the digits printed)."""
    import math
    import tomllib
    from dataclasses import fields

    from snakeshape.config.specs import read_robot
    from snakeshape.kinematics.robot import preset_robot

    text = README.read_text().split("none). As TOML:\n\n```toml\n", 1)[1].split("```", 1)[0]
    robot, preset = read_robot(tomllib.loads(text)), preset_robot("t2-snake-3.1")
    for f in fields(preset):
        if f.name != "name":
            a, b = getattr(robot, f.name), getattr(preset, f.name)
            assert a == b or math.isclose(a, b, rel_tol=1e-4), f.name
