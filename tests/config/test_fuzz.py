"""Property: any document fed to any loader gives a spec or the project's error, nothing else.

Documents are random TOML-like trees (keys drawn from the real schema and at random),
valid shipped documents with one entry replaced or deleted, and random bytes as files.
"""

import contextlib
import copy
import tempfile
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snakeshape.config.bounds import BOUNDS
from snakeshape.config.specs import (
    curve_spec_from_dict,
    load_curve_spec,
    load_preview_spec,
    load_robot_toml,
    preview_spec_from_dict,
    read_robot,
)
from snakeshape.config.toml import decode_toml_bytes, parse_toml
from snakeshape.drivers.settings import autonomy_settings_from_table
from snakeshape.errors import SnakeshapeError
from snakeshape.experiments.scenario import builtin_scenarios, load_scenario, scenario_from_dict
from snakeshape.kinematics.robot import RobotParams

ROOT = Path(__file__).resolve().parents[2]
LOADERS = {
    "curve": curve_spec_from_dict,
    "preview": preview_spec_from_dict,
    "scenario": lambda d: scenario_from_dict(d, "fuzz"),
    "robot": read_robot,
    "autonomy": autonomy_settings_from_table,
}
_SCENARIOS = [*builtin_scenarios().values(), *(ROOT / "examples" / "scenarios").glob("*.toml")]
SEEDS: list[tuple[str, dict]] = [
    *(("scenario", tomllib.loads(p.read_text())) for p in sorted(_SCENARIOS)),
    *(("curve", tomllib.loads(p.read_text())) for p in sorted(ROOT.glob("examples/curves/*"))),
    *(("preview", tomllib.loads(p.read_text())) for p in sorted(ROOT.glob("examples/preview/*"))),
    ("robot", RobotParams(n_wheels=5, name="five").to_dict()),
    ("robot", {"preset": "t2-snake-3.1", "n_wheels": 6}),
]
SEEDS += [("autonomy", d["autonomy"]) for kind, d in SEEDS if "autonomy" in d]
KEYS = sorted({k.split(".")[-1] for k in BOUNDS} | {
    "robot", "sim", "terrain", "start", "phases", "success", "autonomy", "segments", "type",
    "deforming", "local", "initial_joint_angles", "joint_angles", "rule", "planner",
    "operator", "boxes", "preset", "weights", "psi_th", "1", "9", "17",
})  # fmt: skip


def fast(n: int) -> settings:
    return settings(
        max_examples=n, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
    )


scalars = st.one_of(
    st.booleans(),
    st.integers(-(2**63), 2**63 - 1),
    st.sampled_from([0, 1, 2, 3, 7, 9, -1, 0.05, 1e-9, 1e300, -1e300]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(
        [
            "auto",
            "paper",
            "shape-shift",
            "local",
            "shape_shift",
            "helix",
            "step-field",
            "belly-box",
            "step",
            "flat",
            "belly-random",
            "t2-snake-3.1",
        ]
    ),
)
keys = st.one_of(st.sampled_from(KEYS), st.text(max_size=6))
values = st.recursive(
    scalars,
    lambda c: st.lists(c, max_size=6) | st.dictionaries(keys, c, max_size=6),
    max_leaves=40,
)
documents = st.dictionaries(keys, values, max_size=10)


def _accepts(loader, doc) -> None:
    with contextlib.suppress(SnakeshapeError):
        loader(doc)


@fast(400)
@given(st.sampled_from(sorted(LOADERS)), documents)
def test_random_documents(name, doc):
    _accepts(LOADERS[name], doc)


@st.composite
def mutated(draw):
    """A shipped document with one entry, at any depth, replaced or deleted."""
    name, doc = copy.deepcopy(draw(st.sampled_from(SEEDS)))
    node = doc
    while True:
        if isinstance(node, dict) and node:
            k = draw(st.sampled_from(sorted(node)))
        elif isinstance(node, list) and node:
            k = draw(st.integers(0, len(node) - 1))
        else:
            break
        child = node[k]
        if isinstance(child, dict | list) and child and draw(st.booleans()):
            node = child
            continue
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "delete":
            del node[k]
        elif action == "add" and isinstance(node, dict):
            node[draw(keys)] = draw(values)
        else:
            node[k] = draw(values)
        break
    return name, doc


@fast(600)
@given(mutated())
def test_mutated_shipped_documents(named):
    name, doc = named
    _accepts(LOADERS[name], doc)


@fast(300)
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_bytes(raw):
    try:
        doc = parse_toml(decode_toml_bytes(raw, "fuzz.toml"), "fuzz.toml")
    except SnakeshapeError:
        return
    for loader in LOADERS.values():
        _accepts(loader, doc)


@fast(60)
@given(st.binary(max_size=200))
def test_random_bytes_as_files(raw):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "f.toml"
        p.write_bytes(raw)
        for load in (load_curve_spec, load_preview_spec, load_robot_toml,
                     lambda q: load_scenario(str(q))):  # fmt: skip
            _accepts(load, p)


# ------------------------------------------------- the complement: valid input is accepted
def test_every_shipped_document_is_accepted():
    """The loaders accept what the project ships (a loader refusing everything fails)."""
    for name, doc in SEEDS:
        LOADERS[name](copy.deepcopy(doc))


def _in_bounds(key: str):
    b = BOUNDS[key]
    if isinstance(b.lo, int) and isinstance(b.hi, int):
        return st.integers(int(b.lo), int(b.hi))
    return st.floats(float(b.lo), float(b.hi), allow_nan=False, allow_infinity=False)


ROBOT_KEYS = ("n_wheels", "link_length", "yaw_limit", "pitch_limit", "wheel_radius",
              "wheel_offset", "joint_speed_limit", "wheel_speed_limit")  # fmt: skip
robot_documents = st.fixed_dictionaries(
    {k: _in_bounds(f"RobotParams.{k}") for k in ROBOT_KEYS}
    | {"belly_sensors": st.booleans(), "name": st.text(max_size=20)}
)


@fast(150)
@given(robot_documents)
def test_valid_robot_documents_are_accepted_and_round_trip(doc):
    """Any robot table within the documented bounds loads, keeps its values, and its
    ``to_dict`` loads back to the same robot."""
    r = read_robot(copy.deepcopy(doc))
    for k, v in doc.items():
        assert getattr(r, k) == v
    assert read_robot(r.to_dict()) == r


AUTONOMY_KEYS = ("time_limit", "max_recoveries", "local_duration", "blank_after_resume",
                 "max_rightings", "tip_hold")  # fmt: skip
autonomy_documents = st.fixed_dictionaries(
    {}, optional={k: _in_bounds(f"AutonomySettings.{k}") for k in AUTONOMY_KEYS}
)


@fast(150)
@given(autonomy_documents)
def test_valid_autonomy_tables_are_accepted_with_their_values(doc):
    s = autonomy_settings_from_table(copy.deepcopy(doc))
    for k, v in doc.items():
        assert getattr(s, k) == v
