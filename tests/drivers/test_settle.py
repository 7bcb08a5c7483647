"""An automatic method's local phase ends once the motion is over; the paper's does not."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest

from snakeshape.drivers.field import FieldSupervisor
from snakeshape.drivers.settings import AutonomySettings
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.robot import preset_robot

ROBOT = preset_robot("t2-snake-3.1")
PERIOD = 0.05


def _step(*d_c):
    """A local step as the controller keeps it: one part's d_c, or several parts'."""
    return SimpleNamespace(d_c=d_c[0], d_c_parts=d_c if len(d_c) > 1 else ())


def _settles_at(method, d_c_of_k, steps=400, **kw):
    """The first period at which the phase may end (None: never), with T = 10 s."""
    sup = FieldSupervisor(ROBOT, SimpleNamespace(), AutonomySettings(method=method, **kw),
                          PERIOD, 1.0)  # fmt: skip
    sup._settle_from = int(round(10.0 / PERIOD))
    ctl = SimpleNamespace(last_local=None)
    for k in range(steps):
        ctl.last_local = _step(*d_c_of_k(k))
        if sup._local_settled(k, ctl):
            return k
    return None


def converging(k):  # d_c halves every 3 s from 0.3 m: below 2 mm of change in 0.5 s at ~12 s
    return (0.3 * 0.5 ** (k * PERIOD / 3.0),)


def test_settles_past_T_once_d_c_stops_changing():
    assert _settles_at("auto", lambda k: (0.02,)) == 200  # still from the start: at T
    k = _settles_at("auto", converging)
    assert k is not None and 200 < k < 300
    # the change over the last 0.5 s window is below the tolerance there, not before
    d = [converging(j)[0] for j in range(k - 10, k + 1)]
    assert max(d) - min(d) < 0.002
    d = [converging(j)[0] for j in range(k - 11, k)]
    assert max(d) - min(d) >= 0.002


def test_a_part_still_moving_keeps_the_phase_running():
    assert _settles_at("auto", lambda k: (0.02, 0.1 - 0.001 * k)) is None  # 2 cm/s
    assert _settles_at("auto", lambda k: (0.02, 0.05)) == 200  # both still


def test_the_paper_setting_and_the_switch_off_keep_the_fixed_duration():
    assert _settles_at("paper", lambda k: (0.02,)) is None
    assert _settles_at("auto", lambda k: (0.02,), end_local_when_settled=False) is None
    assert _settles_at("auto-single", lambda k: (0.02,)) == 200


def test_settle_settings_are_checked():
    for key in ("settle_window", "settle_tolerance"):
        with pytest.raises(SnakeshapeError, match=key):
            replace(AutonomySettings(), **{key: 0.0})
