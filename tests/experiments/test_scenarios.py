import json

import pytest

from snakeshape.cli import main
from snakeshape.errors import ConfigError, SimulationError
from snakeshape.experiments.scenario import builtin_scenarios, load_scenario
from snakeshape.sim import runner as runner_mod
from snakeshape.sim.runner import run_scenario


def test_builtin_scenarios_load():
    names = builtin_scenarios()
    assert {"stuck-initial", "flat"} <= set(names)
    for n in names:
        sc = load_scenario(n)
        assert sc.phases or sc.autonomy is not None


def test_stuck_initial_recovers():
    """Exp. 4.1 end to end: stuck under shape shift, lifted by local control, moves on."""
    m = run_scenario(load_scenario("stuck-initial"), None, video=False).metrics
    push, recover, resume = m["phases"]
    assert recover["mode"] == "local"
    assert push["progress_m"] < 0.2 * push["commanded_m"]
    assert m["belly_contact_force_before_N"] > 30.0  # the box carries most of the weight
    assert m["belly_contact_force_after_N"] < 1.0  # lifted off
    assert m["d_c_final_m"] < m["d_c_initial_m"]
    assert m["max_joint_ratio"] < 1.0
    assert resume["progress_m"] >= 0.8 * resume["commanded_m"]
    assert m["tail_cleared_obstacle"] and m["recovered"]


def test_stuck_initial_without_recovery_stays_stuck():
    m = run_scenario(load_scenario("stuck-initial"), None, video=False, recovery=False).metrics
    assert not m["recovered"]
    for ph in m["phases"]:
        assert ph["progress_m"] < 0.2 * ph["commanded_m"]


def test_failed_run_keeps_its_log(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = runner_mod.MujocoRobot.advance

    def flaky(self):
        calls["n"] += 1
        if calls["n"] > 60:
            raise SimulationError("simulation diverged (test)")
        real(self)

    monkeypatch.setattr(runner_mod.MujocoRobot, "advance", flaky)
    with pytest.raises(SimulationError):
        run_scenario(load_scenario("flat"), tmp_path, video=False)
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) > 40  # header + the periods run before the failure
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "diverged" in m["error"]


def test_run_cli_errors(tmp_path, capsys):
    assert main(["run", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown scenario" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[[phases]]\nmode = 'fly'\nduration = 1.0\n")
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "phases[0].mode" in capsys.readouterr().err
    bad.write_text("phases = [")
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    assert main(["run", "--list"]) == 0
    assert "stuck-initial" in capsys.readouterr().out


def test_run_cli_report(tmp_path):
    assert main(["run", "flat", "--out", str(tmp_path), "--no-video", "--quiet"]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["phases"][0]["progress_m"] == pytest.approx(1.0, rel=0.02)
    for f in ("log.csv", "progress.png", "joint_angles.png"):
        assert (tmp_path / f).exists()


def test_export_model(tmp_path):
    import mujoco

    out = tmp_path / "robot.xml"
    assert main(["export-model", "--out", str(out)]) == 0
    mujoco.MjModel.from_xml_path(str(out))
    assert main(["export-model", "--scenario", "stuck-initial", "--out", str(out)]) == 0
    assert "obstacle" in out.read_text()


def test_scenario_errors(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[terrain]\nkind = 'lava'\n[[phases]]\nduration = 1.0\n")
    with pytest.raises(ConfigError, match="terrain"):
        load_scenario(str(p))
    p.write_text("[[phases]]\nmode = 'local'\nduration = 1.0\nfront_wheel = 3\nrear_wheel = 4\n")
    with pytest.raises(ConfigError, match="at least 6 joints"):
        load_scenario(str(p))


def test_single_step_is_climbed():
    from snakeshape.drivers.field import autonomy_from_table, run_field

    sc = load_scenario("step")
    r = run_field(sc, autonomy_from_table(sc.autonomy))
    assert r.metrics["crossed"]
    tail = r.log["points"][-1][-1]
    assert tail[0] > 0.3 and tail[2] > 0.09  # the tail wheel's axle is on the top


def test_shipped_variant_scenarios_load():
    from pathlib import Path

    from snakeshape.drivers.field import autonomy_from_table

    root = Path(__file__).resolve().parents[2] / "examples" / "scenarios"
    files = sorted(root.glob("*.toml"))
    assert files
    for f in files:
        sc = load_scenario(str(f))
        assert sc.autonomy is not None
        autonomy_from_table(sc.autonomy)
