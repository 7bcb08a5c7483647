"""Every listed built-in scenario passes its own success criteria in the twin."""

from __future__ import annotations

import pytest

from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.results import Outcome


@pytest.mark.parametrize("name", ["turn", "flat", "step", "stuck-initial"])
def test_builtin_scenario_passes_its_criteria(name: str) -> None:
    res = run_scenario(load_scenario(name), None, video=False)
    m = res.metrics
    assert m.error is None
    assert m.success, (
        name,
        m.outcome,
        m.failure_cause,
        [(p.name, p.progress_ratio) for p in m.phases],
    )
    assert m.outcome in (Outcome.SUCCEEDED, Outcome.CROSSED)
    if name == "turn":  # progress along the driven path: the turn counts like a straight drive
        turn = next(p for p in m.phases if p.name == "turn left")
        assert turn.progress_ratio is not None and turn.progress_ratio >= 0.95
