"""docs/results/two_points.py: the counts and comparisons the docs quote from a study."""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "results" / "two_points.py"


def _trial(method, seed, crossed, tail, events=(), points=1, cause=None):
    return {"method": method, "seed": seed, "crossed": crossed, "tail_x_final_m": tail,
            "goal_x_m": 0.0, "failure_cause": cause,
            "events": [{"what": w} for w in events],
            "episodes": [{"points": [{}] * points}]}  # fmt: skip


def test_counts_and_pairs(tmp_path, capsys, monkeypatch):
    (tmp_path / "trials").mkdir()
    rows = [
        _trial("auto", 1, True, 0.5, ["recover 1-4+5-8"], 2),
        _trial("auto", 2, False, 0.2, cause="stuck at the time limit"),
        _trial("auto-single", 1, False, -0.3, ["no feasible plan"], 2,
               "stopped short: the pose estimate believed the tail had crossed"),
        _trial("auto-single", 2, False, 0.1, cause="stuck at the time limit"),
    ]  # fmt: skip
    for i, r in enumerate(rows):
        (tmp_path / "trials" / f"{i}.json").write_text(json.dumps(r))
    monkeypatch.setattr(sys, "argv", ["two_points.py", str(tmp_path)])
    runpy.run_path(str(SCRIPT), run_name="__main__")
    out = capsys.readouterr().out
    assert (
        "auto: crossed 1/2; of 1 failures 1 with the tail truly past the goal; "
        "1 runs with a recovery of several parts; 1 with an episode" in out
    )
    assert "1 stopped short, 1 of them after 'no feasible plan'" in out
    assert (
        "auto vs auto-single: 1 against 0 of 2" in out and "only first / only second 1 / 0" in out
    )
