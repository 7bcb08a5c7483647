"""The layers of docs/architecture.md hold by construction: no module imports a layer
above its own (top-level and function-level imports alike)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "snakeshape"

#: Bottom to top; a module may import its own layer and the ones below.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "io", "signals"),
    ("kinematics",),
    ("control",),
    ("sensing",),
    ("interface", "estimation.pose"),  # records every layer above reads
    ("mapping",),
    ("estimation",),
    ("autonomy",),
    ("knowledge",),
    ("config",),
    ("results", "loop"),
    ("sim",),
    ("drivers",),
    ("remote",),
    ("observers",),
    ("experiments", "report"),
    ("hardware",),
    ("console",),
    ("cli", "__main__", ""),
]
LEVEL = {name: i for i, names in enumerate(LAYERS) for name in names}


def layer_of(module: str) -> int:
    """``snakeshape.a.b.c`` → the level of its longest listed prefix (``a.b`` or ``a``)."""
    parts = module.split(".")[1:]
    for n in range(len(parts), -1, -1):
        key = ".".join(parts[:n])
        if key in LEVEL:
            return LEVEL[key]
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def _modules() -> dict[str, Path]:
    out = {}
    for f in SRC.rglob("*.py"):
        rel = f.relative_to(SRC.parent).with_suffix("")
        name = ".".join(rel.parts)
        out[name.removesuffix(".__init__")] = f
    return out


def _imports(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
    return [(n, m) for n, m in found if m == "snakeshape" or m.startswith("snakeshape.")]


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for name, path in sorted(_modules().items()):
        own = layer_of(name)
        for line, target in _imports(path):
            if target != "snakeshape" and layer_of(target) > own:
                upward.append(f"{path.relative_to(SRC.parent)}:{line} imports {target}")
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_every_module_has_a_layer():
    for name in _modules():
        layer_of(name)


def test_the_check_finds_an_upward_import():
    assert layer_of("snakeshape.kinematics.robot") < layer_of("snakeshape.config.specs")
    assert layer_of("snakeshape.estimation.pose") < layer_of("snakeshape.mapping.elevation")
    assert layer_of("snakeshape.mapping.elevation") < layer_of("snakeshape.estimation.odometry")


def test_importing_the_kinematics_loads_only_the_kinematics():
    code = (
        "import sys, snakeshape.kinematics.robot, snakeshape.kinematics.curve, "
        "snakeshape.kinematics.deforming\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('snakeshape'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()  # fmt: skip
    assert {m.split(".")[1] if "." in m else "" for m in out} <= {"", "kinematics", "errors"}, out
