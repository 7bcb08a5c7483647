import dataclasses
import enum
import math

import pytest

from snakeshape.autonomy.planner import PlannerSettings
from snakeshape.autonomy.stuck import StuckRule
from snakeshape.config.bounds import BOUNDS
from snakeshape.config.reader import dataclass_fields, keys_doc, read_dataclass, read_value
from snakeshape.control.local_control import LocalSettings
from snakeshape.drivers.operator import OperatorSettings
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.errors import ConfigError
from snakeshape.kinematics.robot import RobotParams
from snakeshape.sim.model import SimParams


class Colour(enum.Enum):
    RED = "red"
    BLUE = "blue"


@dataclasses.dataclass(frozen=True)
class Inner:
    a: float = 1.0
    n: int = 2


@dataclasses.dataclass(frozen=True)
class Outer:
    x: float
    flag: bool = False
    label: str = "l"
    colour: Colour = Colour.RED
    pair: tuple[float, float] = (0.0, 0.0)
    many: tuple[int, ...] = (1,)
    maybe: float | None = None
    either: float | tuple[float, ...] = 1.0
    inner: Inner = dataclasses.field(default_factory=Inner)


def test_defaults_come_from_the_dataclass():
    o = read_dataclass(Outer, {"x": 2}, "t")
    assert o == Outer(x=2.0) and isinstance(o.x, float)


def test_every_supported_type():
    o = read_dataclass(
        Outer,
        {"x": 1.5, "flag": True, "label": "s", "colour": "blue", "pair": [1, 2], "many": [3, 4],
         "maybe": 0.5, "either": [1.0, 2.0], "inner": {"n": 5}},
        "t",
    )  # fmt: skip
    assert o.colour is Colour.BLUE and o.pair == (1.0, 2.0) and o.many == (3, 4)
    assert o.either == (1.0, 2.0) and o.inner == Inner(1.0, 5) and o.maybe == 0.5


@pytest.mark.parametrize(
    "table, needle",
    [
        ({}, "t: missing key 'x'"),
        ({"x": 1.0, "y": 2}, "t: unknown key(s) ['y']; allowed: ["),
        ({"x": True}, "t.x must be a number"),
        ({"x": "1.0"}, "t.x must be a number"),
        ({"x": math.nan}, "t.x must be a finite number"),
        ({"x": 1.0, "flag": 1}, "t.flag must be true or false"),
        ({"x": 1.0, "label": 3}, "t.label must be a string"),
        ({"x": 1.0, "colour": "green"}, "t.colour must be one of ['red', 'blue']"),
        ({"x": 1.0, "pair": [1.0]}, "t.pair must be a list of 2 numbers, got 1 entries"),
        ({"x": 1.0, "pair": 1.0}, "t.pair must be a list of 2 numbers"),
        ({"x": 1.0, "many": [1.5]}, "t.many[0] must be an integer"),
        ({"x": 1.0, "many": []}, "t.many must list 1 to 100 entries"),
        ({"x": 1.0, "either": "a"}, "t.either must be a number or a list of numbers"),
        ({"x": 1.0, "inner": {"n": 2.0}}, "t.inner.n must be an integer"),
        ({"x": 1.0, "inner": {"b": 2.0}}, "t.inner: unknown key(s) ['b']"),
        ({"x": 1.0, "inner": 3}, "t.inner must be a table"),
        ({"x": 1e300}, "t.x = 1e+300 is outside the allowed range in [-1e+06, 1e+06]"),
    ],
)
def test_errors_name_the_key(table, needle):
    with pytest.raises(ConfigError) as e:
        read_dataclass(Outer, table, "t")
    assert needle in str(e.value)
    assert "\n" not in str(e.value)


MODEL_TABLES = [RobotParams, SimParams, LocalSettings, StuckRule, PlannerSettings,
                OperatorSettings, AutonomySettings]  # fmt: skip


def _numeric_fields():
    for cls in MODEL_TABLES:
        for f in dataclass_fields(cls):
            base = f.type
            if base in (float, int) or str(base) in ("float | None", "int | None"):
                yield cls, f.name


@pytest.mark.parametrize("cls, key", list(_numeric_fields()))
@pytest.mark.parametrize("bad", ["1.0", True, [1.0], {"v": 1.0}, 1e300, -1e300])
def test_every_numeric_key_refuses_the_same_way(cls, key, bad):
    """Strings, booleans, lists, tables and absurd numbers: one ConfigError naming the key."""
    if cls is LocalSettings and key in ("weights", "extra_targets"):
        pytest.skip("not a TOML key")
    with pytest.raises(ConfigError, match=rf"^w\.{key}\b"):
        read_dataclass(cls, {key: bad}, "w")


@pytest.mark.parametrize("cls", MODEL_TABLES)
def test_every_numeric_key_has_a_documented_bound(cls):
    for f in dataclass_fields(cls):
        if f.type in (float, int) and not (cls is LocalSettings and f.name == "extra_targets"):
            assert f"{cls.__name__}.{f.name}" in BOUNDS, f"{cls.__name__}.{f.name}"


@pytest.mark.parametrize(
    "cls, key, value",
    [(RobotParams, "link_length", 1e-9), (RobotParams, "n_wheels", 10**6),
     (SimParams, "timestep", 1e-9), (LocalSettings, "T", 1e300),
     (StuckRule, "window", 1e-9), (OperatorSettings, "speed", 1e9)],
)  # fmt: skip
def test_absurd_finite_numbers_refused(cls, key, value):
    with pytest.raises(ConfigError, match=rf"{key} = .* outside the allowed range"):
        read_dataclass(cls, {key: value}, "t")


def test_a_float_is_not_an_int_and_an_int_is_a_float():
    with pytest.raises(ConfigError, match="n_wheels must be an integer"):
        read_dataclass(RobotParams, {"n_wheels": 9.0}, "robot")
    assert read_dataclass(RobotParams, {"link_length": 1}, "robot").link_length == 1.0


def test_post_init_errors_become_config_errors():
    with pytest.raises(ConfigError, match=r"^local: gain must be > 0 \(a scalar or 6 values\)"):
        read_dataclass(LocalSettings, {"gain": [1.0, 2.0, 3.0, 4.0, 5.0]}, "local")


def test_read_value_bound_applies_to_each_entry():
    from snakeshape.config.bounds import Bound

    with pytest.raises(ConfigError, match=r"v\[1\] = 5 is outside"):
        read_value(tuple[int, ...], [1, 5], "v", Bound(0, 3))


def test_keys_doc_rows():
    rows = {r[0]: r for r in keys_doc(RobotParams)}
    assert rows["n_wheels"] == ("n_wheels", "an integer", "9", "in [2, 40]")
    assert rows["link_length"][2] == "0.0905"
