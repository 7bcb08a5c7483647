"""The issue-10 inconsistent inputs, each refused at load with file, key and range."""

from pathlib import Path

import pytest

from snakeshape.config.specs import load_curve_spec, load_preview_spec, read_robot
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.errors import ConfigError
from snakeshape.experiments.scenario import builtin_scenarios, load_scenario

ROOT = Path(__file__).resolve().parents[2]
PREVIEW = (ROOT / "examples" / "preview" / "paper-4-1.toml").read_text()
PHASE = "[[phases]]\nduration = 1.0\nv_c = 0.05\n"
FIELD = "[autonomy]\nmethod = 'auto'\n"


def _scenario(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(str(p))


@pytest.mark.parametrize(
    "text, needle",
    [
        # terrain boxes with missing keys: a clear error, not a TypeError
        ("[[terrain.boxes]]\nx = 1.0\n" + PHASE,
         "s.toml: terrain.boxes[0]: missing keys ['height', 'length', 'width', 'y']"),
        ("[terrain]\nkind = 'step'\nheight = 'high'\n" + PHASE, "terrain.height must be a number"),
        ("[terrain]\nkind = 'step-field'\n" + PHASE, "terrain: missing key 'seed'"),
        ("[terrain]\nkind = 'step-field'\nseed = -1\n" + FIELD,
         "terrain.seed = -1 is outside the allowed range in [0, 9223372036854775807]"),
        ("[terrain]\nkind = 'step-field'\nseed = 1.5\n" + FIELD, "terrain.seed must be an integer"),
        ("[terrain]\nkind = 'step-field'\nseed = 1\nrows = 200\ncols = 200\n" + FIELD,
         "boxes; at most 4000"),
        ("[terrain]\nkind = 'lava'\n" + PHASE, "terrain.kind must be one of"),
        ("[start]\nsettle = -1.0\n" + PHASE, "start.settle = -1 is outside the allowed range"),
        ("[start]\nhead_position = [0, 0]\n" + PHASE, "start.head_position must be a list of 3"),
        ("[start]\nhead_yaw = true\n" + PHASE, "start.head_yaw must be a number"),
        # a control period longer than a phase: today the phase silently disappears
        ("period = 0.5\n[[phases]]\nduration = 0.2\n",
         "phases[0].duration = 0.2 s is shorter than the control period (0.5 s)"),
        ("[[phases]]\nduration = 0.12\n", "not a whole number of control periods (0.05 s)"),
        ("period = 0.001\n[sim]\ntimestep = 0.005\n" + PHASE, "shorter than sim.timestep"),
        ("[[phases]]\nmode = 'fly'\nduration = 1.0\n", "phases[0].mode must be one of"),
        ("[[phases]]\nduration = 1.0\nfront_wheel = 3\n", "apply to mode = 'local' only"),
        ("[[phases]]\nmode = 'local'\nduration = 1.0\nfront_wheel = 3\n",
         "phases[0]: missing key 'rear_wheel'"),
        ("[[phases]]\nmode = 'local'\nduration = 1.0\nfront_wheel = 3\nrear_wheel = 7\n"
         "[phases.local]\nT = 'ten'\n", "phases[0].local.T must be a number"),
        ("[success]\nresume_ratio = '0.8'\n" + PHASE, "success.resume_ratio must be a number"),
        ("[sim]\nlink_mass = 1e300\n" + PHASE, "sim.link_mass = 1e+300 is outside"),
        ("[sim]\ntimestep = 1e-9\n" + PHASE, "sim.timestep = 1e-09 is outside"),
        ("[robot]\nn_wheels = 9\n" + PHASE,
         "robot: missing keys ['belly_sensors', 'joint_speed_limit'"),
        ("[robot]\npreset = 't2-snake-3.1'\nn_wheels = 41\n" + PHASE, "robot.n_wheels = 41"),
        ("name = 3\n" + PHASE, "s.toml: name must be a string"),
        (PHASE + FIELD, "takes no [[phases]]"),
        ("description = 'x'\n", "at least one [[phases]]"),
        # the cost estimate: a long run at a tiny step on a long robot
        ("[robot]\npreset = 't2-snake-3.1'\nn_wheels = 40\n[sim]\ntimestep = 0.0001\n"
         "[[phases]]\nduration = 3600.0\n", "min of computing (bound 30 min)"),
    ],
)  # fmt: skip
def test_bad_scenarios(tmp_path, text, needle):
    with pytest.raises(ConfigError) as e:
        _scenario(tmp_path, text)
    assert needle in str(e.value)
    assert str(e.value).startswith("s.toml: ") and "\n" not in str(e.value)


@pytest.mark.parametrize(
    "table, needle",
    [
        ("[autonomy.rule]\nwindow = 6.0\nwindw = 2.0\n", "autonomy.rule: unknown key(s) ['windw']"),
        ("[autonomy.rule]\nwindow = '6'\n", "autonomy.rule.window must be a number"),
        ("[autonomy.rule]\ncontact_dwell = -1\n", "autonomy.rule.contact_dwell = -1 is outside"),
        ("[autonomy.planner.local]\ngain = 10.0\nk = 1\n", "autonomy.planner.local: unknown key"),
        ("[autonomy.planner]\nspans = [2]\n", "autonomy.planner.spans[0] = 2 is outside"),
        ("[autonomy.planner]\nbase = {}\n", "autonomy.planner: unknown key(s) ['base']"),
        ("[autonomy.operator]\nlane = 'left'\n", "autonomy.operator.lane must be a number"),
        ("[autonomy]\nmethod = 'magic'\n", "autonomy.method must be one of"),
        ("[autonomy]\nmax_recoveries = -1\n", "autonomy.max_recoveries = -1 is outside"),
        ("[autonomy]\ntime_limit = 1e300\n", "autonomy.time_limit = 1e+300 is outside"),
        ("autonomy = 3\n", "autonomy must be a table"),
    ],
)  # fmt: skip
def test_autonomy_checked_at_load(tmp_path, table, needle):
    with pytest.raises(ConfigError) as e:
        _scenario(tmp_path, table + "[terrain]\nkind = 'step-field'\nseed = 0\n")
    assert str(e.value).startswith("s.toml: ") and needle in str(e.value)


def test_autonomy_parsed_into_settings(tmp_path):
    sc = _scenario(
        tmp_path,
        "[terrain]\nkind = 'step-field'\nseed = 3\n[autonomy]\nmethod = 'paper'\n"
        "[autonomy.rule]\nwindow = 5.0\ncontact_dwell = 0.2\n[autonomy.planner]\nspans = [4]\n"
        "[autonomy.planner.local]\nT = 8.0\nweights = [1.0, 0.5, 2.0]\n"
        "[autonomy.operator]\nlane = 0.1\n",
    )
    a = sc.autonomy
    assert isinstance(a, AutonomySettings) and a.method == "paper"
    assert a.rule.window == 5.0 and a.rule.contact_dwell == 0.2
    assert a.planner.spans == (4,) and a.operator.lane == 0.1
    assert a.planner.base.T == 8.0 and a.planner.base.weights.a2 == 0.5
    assert a.time_limit == AutonomySettings().time_limit  # defaults from the dataclass
    assert sc.terrain_params["seed"] == 3


def test_builtin_and_example_scenarios_load():
    for name in builtin_scenarios():
        sc = load_scenario(name)
        assert sc.phases or isinstance(sc.autonomy, AutonomySettings)
    for f in sorted((ROOT / "examples" / "scenarios").glob("*.toml")):
        assert isinstance(load_scenario(str(f)).autonomy, AutonomySettings)
    for f in sorted((ROOT / "examples" / "curves").glob("*.toml")):
        load_curve_spec(f)


@pytest.mark.parametrize(
    "patch, needle",
    [
        ("duration = 5.0", "local.T = 10.0 s is longer than duration = 5.0 s"),
        ("period = 20.0", "period = 20 is outside"),
        ("period = 1e-9", "period = 1e-09 is outside"),
        ("duration = 3600.0\nperiod = 0.001", "min of computing"),
        ("duration = 'long'", "duration must be a number"),
    ],
)
def test_bad_preview_specs(tmp_path, patch, needle):
    text = "\n".join(
        line for line in PREVIEW.splitlines()
        if not line.startswith(("duration", "period"))
    )  # fmt: skip
    p = tmp_path / "p.toml"
    p.write_text(patch + "\n" + text)
    with pytest.raises(ConfigError) as e:
        load_preview_spec(p)
    assert needle in str(e.value) and str(e.value).startswith(str(p))


def test_preview_duration_defaults_to_T(tmp_path):
    text = "\n".join(line for line in PREVIEW.splitlines() if not line.startswith("duration"))
    p = tmp_path / "p.toml"
    p.write_text(text)
    assert load_preview_spec(p).duration == 10.0


@pytest.mark.parametrize(
    "value, needle",
    [
        ({"n_wheels": 5}, "robot: missing keys"),
        ({"preset": "t2-snake-3.1", "n_wheels": 5.0}, "robot.n_wheels must be an integer"),
        ({"preset": "nope"}, "robot.preset must be one of"),
        ({"preset": "t2-snake-3.1", "link_length": 1e-9}, "robot.link_length = 1e-09"),
        (
            {"preset": "t2-snake-3.1", "belly_sensors": "yes"},
            "robot.belly_sensors must be true or false, got 'yes'",
        ),
        (
            {"preset": "t2-snake-3.1", "belly_sensors": 1},
            "robot.belly_sensors must be true or false",
        ),
        ("nope", "unknown robot preset"),
        (3, "robot must be a preset name or a table"),
    ],
)
def test_robot_tables(value, needle):
    with pytest.raises(ConfigError, match=None) as e:
        read_robot(value)
    assert needle in str(e.value)


def test_full_robot_table_needs_no_preset():
    from snakeshape.kinematics.robot import RobotParams

    r = RobotParams(n_wheels=5, link_length=0.1, name="five")
    assert read_robot(r.to_dict()) == r
    assert read_robot({"preset": "t2-snake-3.1", "n_wheels": 5}).link_length == 0.0905


def test_belly_sensors_are_part_of_the_robot():
    """The paper's robot has none; a scenario that needs them says so."""
    assert read_robot("t2-snake-3.1").belly_sensors is False
    assert read_robot(None).belly_sensors is False
    on = read_robot({"preset": "t2-snake-3.1", "belly_sensors": True})
    assert on.belly_sensors is True and on.name == "t2-snake-3.1"
    assert on != read_robot("t2-snake-3.1")


TWO_PARTS = ROOT / "examples" / "preview" / "two-parts.toml"


def test_a_preview_spec_with_further_parts(tmp_path):
    spec = load_preview_spec(TWO_PARTS)
    assert [(q.front_wheel, q.rear_wheel) for q, _ in spec.more] == [(5, 8)]
    assert spec.more[0][1] == (0.0, 0.0, 0.15)
    base = TWO_PARTS.read_text()
    for old, new, needle in [
        ("front_wheel = 5", "front_wheel = 4", "more_parts: deforming parts must be disjoint"),
        ("rear_wheel = 8", "rear_wheel = 10", "more_parts[0]: rear_wheel must be in"),
        ("rear_wheel = 8", "rear_wheel = 9", "one-part control only"),
        ("target_point = [0.0, 0.0, 0.15]", "target_point = [0.0, 0.15]", "more_parts[0]"),
        ("\n[[more_parts]]\n", "\n[zz]\n", "more_parts must be an array of tables"),
    ]:
        p = tmp_path / "bad.toml"
        text = base.replace(old, new)
        if new == "\n[zz]\n":  # more_parts as a number instead of tables
            text = "more_parts = 3\n" + base[: base.index("\n[[more_parts]]\n")]
        p.write_text(text)
        with pytest.raises(ConfigError) as e:
            load_preview_spec(p)
        assert needle in str(e.value) and str(e.value).startswith(str(p)), str(e.value)


def test_preview_cli_runs_two_parts(tmp_path):
    import json

    from snakeshape.cli import main

    assert main(["preview", str(TWO_PARTS), "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["more_parts"] == [[5, 8]] and m["ok"] is True
    assert m["d_c_final_m"] < 0.05 and m["max_position_error_m"] < 0.02
