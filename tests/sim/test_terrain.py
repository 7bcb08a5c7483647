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


def test_belly_obstacles_are_seeded_and_under_joints():
    from snakeshape.sim.terrain import random_belly_obstacles

    a = random_belly_obstacles(5)
    assert a == random_belly_obstacles(5) and a != random_belly_obstacles(6)
    seen_two = False
    for seed in range(30):
        t = random_belly_obstacles(seed)
        assert 1 <= len(t.boxes) <= 2
        for b in t.boxes:
            j = -b.x / 0.0905
            assert abs(j - round(j)) < 1e-9 and 5 <= round(j) <= 13
            assert 0.045 <= b.height <= 0.08 and 0.05 <= b.length <= 0.07
        if len(t.boxes) == 2:
            seen_two = True
            assert abs(t.boxes[0].x - t.boxes[1].x) >= 4 * 0.0905 - 1e-9
    assert seen_two
    with pytest.raises(SnakeshapeError):
        random_belly_obstacles(0, first_joint=9, last_joint=5)
