import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.sim.terrain import Box, random_step_field, single_step


def _grid(t, rows, cols):
    h = np.zeros((rows, cols))
    for b in t.boxes:
        i, j = (int(s) for s in b.name[1:].split("_"))
        h[i, j] = b.height
    return h


def test_step_field_is_seeded_and_bounded():
    a, b, c = random_step_field(7), random_step_field(7), random_step_field(8)
    assert a == b and a != c
    h = _grid(a, 12, 7)
    assert np.allclose(np.round(h / 0.045) * 0.045, h)  # multiples of 45 mm
    assert np.max(np.abs(np.diff(h, axis=0))) <= 0.18 + 1e-12
    assert np.max(np.abs(np.diff(h, axis=1))) <= 0.18 + 1e-12
    assert np.max(h) <= 4 * 0.045 + 1e-12
    assert not np.allclose(h, h[:, ::-1])  # not symmetric
    assert all(abs(x.length - 0.09) < 1e-12 for x in a.boxes)


def test_height_lookup():
    t = single_step(x=0.5, height=0.09)
    assert t.height_at(0.4) == 0.0 and t.height_at(0.6) == pytest.approx(0.09)


def test_bad_boxes():
    with pytest.raises(SnakeshapeError, match="height"):
        Box(0, 0, 0.1, 0.1, -0.1)
    with pytest.raises(SnakeshapeError):
        random_step_field(0, rows=0)
