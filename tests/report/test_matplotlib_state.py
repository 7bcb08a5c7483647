"""Importing the package and drawing figures leave matplotlib's global state alone."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import matplotlib

    def state(backend=True):
        rc = {k: repr(v) for k, v in dict.items(matplotlib.rcParams) if k != "backend"}
        return matplotlib.get_backend() if backend else None, rc

    resolve = sys.argv[2] == "resolved"  # get_backend() first (it may import pyplot)
    before = state(resolve)  # dict.items: reading rcParams must not resolve the backend
    import snakeshape, snakeshape.report
    import snakeshape.report.figures, snakeshape.report.run_report, snakeshape.report.html
    pyplot = "matplotlib.pyplot" in sys.modules
    after_import = state(resolve)
    import numpy as np
    from pathlib import Path
    from snakeshape.report.figures import Timeline, progress_figure
    t = np.arange(1, 41) * 0.05
    progress_figure(Path(sys.argv[1]) / "p.png", t, t * 0.09, t * 0.1,
                    Timeline((("a", "shape_shift", 0.0, 1.0), ("b", "local", 1.0, 2.0))))
    after_draw = state(resolve)
    print(json.dumps({
        "import": before == after_import,
        "draw": before == after_draw,
        "pyplot": pyplot and not resolve,
        "diff": [k for k in before[1] if before[1][k] != after_draw[1].get(k)],
    }))
    """
)


@pytest.mark.parametrize("backend", ["resolved", "unresolved"])
def test_import_and_drawing_leave_backend_and_rcparams(tmp_path, backend: str) -> None:
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path), backend], capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    import json

    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["import"], res
    assert res["draw"], res["diff"]
    assert not res["pyplot"], "importing the package must not import pyplot"
    assert (tmp_path / "p.png").stat().st_size > 1000
