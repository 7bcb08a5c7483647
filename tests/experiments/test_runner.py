import json

import pytest

from snakeshape.errors import SimulationError
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.results import Cause, Outcome, RunMetrics
from snakeshape.sim.twin import MujocoRobot


def test_stuck_initial_recovers():
    """Exp. 4.1 end to end: stuck under shape shift, lifted by local control, moves on."""
    m = run_scenario(load_scenario("stuck-initial"), None, video=False).metrics
    push, recover, resume = m.phases
    assert recover.mode == "local"
    assert push.progress_m < 0.2 * push.commanded_m
    assert m.belly_contact_force_before_N > 30.0  # the box carries most of the weight
    assert m.belly_contact_force_after_N < 1.0  # lifted off
    assert m.local is not None and m.local.d_c_final_m < m.local.d_c_initial_m
    assert m.max_joint_ratio < 1.0
    assert resume.progress_m >= 0.8 * resume.commanded_m
    assert m.tail_cleared_obstacle and m.success and m.outcome == Outcome.SUCCEEDED
    # the JSON form reads back to the same result
    assert RunMetrics.from_json(json.loads(json.dumps(m.to_json()))) == m


def test_stuck_initial_without_recovery_stays_stuck():
    m = run_scenario(load_scenario("stuck-initial"), None, video=False, recovery=False).metrics
    assert not m.success and m.failure_cause == Cause.NO_PROGRESS
    for ph in m.phases:
        assert ph.progress_m < 0.2 * ph.commanded_m


def test_failed_run_keeps_its_log(tmp_path, monkeypatch):
    calls = {"n": 0}
    real = MujocoRobot.advance

    def flaky(self):
        calls["n"] += 1
        if calls["n"] > 60:
            raise SimulationError("simulation diverged (test)")
        real(self)

    monkeypatch.setattr(MujocoRobot, "advance", flaky)
    with pytest.raises(SimulationError):
        run_scenario(load_scenario("flat"), tmp_path, video=False)
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) > 40  # header + the periods run before the failure
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "diverged" in m["error"] and m["outcome"] == "error"
    assert m["failure_cause"] == "simulation error"


def test_turn_progress_follows_the_driven_path():
    """A turn keeps its commanded pace along the head's own path (not the body chord)."""
    m = run_scenario(load_scenario("turn"), None, video=False).metrics
    for ph in m.phases:
        if ph.commanded_m > 0:
            assert ph.progress_ratio is not None and ph.progress_ratio > 0.9, ph
    assert m.success


def test_failed_log_write_ends_with_a_clear_error_and_keeps_metrics(tmp_path, monkeypatch):
    """A log write that fails (disk full) ends the run with the file named; metrics.json
    records the error and the rows written before it stay in log.csv."""
    from snakeshape.errors import SnakeshapeError
    from snakeshape.observers.log import CsvLog

    real = CsvLog.flush
    calls = {"n": 0}

    def full_disk(self):
        calls["n"] += 1
        if calls["n"] > 3:
            raise SnakeshapeError(f"cannot write {self.path}: No space left on device")
        real(self)

    monkeypatch.setattr(CsvLog, "flush", full_disk)
    with pytest.raises(SnakeshapeError, match=r"log\.csv: No space left"):
        run_scenario(load_scenario("flat"), tmp_path, video=False)
    rows = (tmp_path / "log.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 20  # header + the three blocks written
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "No space left" in m["error"] and m["outcome"] == "error"


def test_metrics_json_round_trip_of_a_field_run_written_to_disk(tmp_path):
    """A field run's metrics.json, as written (NaN as null), reads back to the same result."""
    from snakeshape.experiments.seeding import field_scenario
    from tests.experiments.conftest import TINY

    sc = field_scenario(load_scenario(TINY), 0)
    m = run_scenario(sc, tmp_path, video=False, method="auto").metrics
    assert m.phases  # a run with something to read back
    back = RunMetrics.from_json(json.loads((tmp_path / "metrics.json").read_text()))
    assert back.to_json() == json.loads((tmp_path / "metrics.json").read_text())
    assert back.outcome == m.outcome and back.events == m.events and back.phases == m.phases


def test_extra_metrics_cannot_shadow_fields_and_bad_json_is_named():
    from dataclasses import replace

    from snakeshape.errors import SnakeshapeError

    m = RunMetrics("x", "scripted", Outcome.SUCCEEDED, True, None, None, None, 1.0, 1.0)
    with pytest.raises(SnakeshapeError, match="shadow"):
        replace(m, extra={"success": "oops"}).to_json()
    with pytest.raises(SnakeshapeError, match="outcome"):
        RunMetrics.from_json({"scenario": "x"})
