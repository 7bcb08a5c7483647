"""The field operator's steering: the pitch predictor and the lane's noise tolerance."""

import math
from dataclasses import replace

import numpy as np
import pytest

from snakeshape.drivers.operator import MapOperator, OperatorSettings
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.experiments.runner import run_scenario
from snakeshape.experiments.scenario import load_scenario
from snakeshape.kinematics.robot import preset_robot
from snakeshape.kinematics.so3 import exp_so3
from snakeshape.mapping.heightmap import FlatGround

ROBOT = preset_robot("t2-snake-3.1")
PERIOD = 0.05


def _pitched(pitch: float, z: float) -> PoseEstimate:
    """The head at x = 0, height ``z``, nose up by ``pitch`` [rad]."""
    R = exp_so3(np.array([0.0, -pitch, 0.0]))
    return PoseEstimate(0.0, np.array([0.0, 0.0, z]), R, np.zeros(3), 0.0)


PREDICT = OperatorSettings(pitch_delay_links=1.0)


def test_pitch_predictor_sums_the_commanded_curvature_over_the_delay():
    op = MapOperator(ROBOT, PREDICT, PERIOD)
    pose = _pitched(0.1, ROBOT.wheel_radius + op.settings.clearance)  # right height, nose up
    cmds = [op.command(pose, FlatGround()) for _ in range(60)]
    assert cmds[0].kappa_p > 0.0  # κ_p > 0 pitches the nose down
    # the predicted pitch levels out, so the command eases off while the head (here
    # held still in pitch) has not yet answered: no wind-up against the delay
    assert abs(cmds[-1].kappa_p) < 0.5 * cmds[0].kappa_p
    # the prediction is -Σ κ_p Δs over the last link length of commanded travel
    left, want = op.settings.pitch_delay_links * ROBOT.link_length, 0.0
    for c in reversed(cmds):
        ds = c.v_c * PERIOD
        want -= c.kappa_p * min(ds, left)
        left -= min(ds, left)
        if left <= 0.0:
            break
    assert left == 0.0
    assert op.pending_pitch() == pytest.approx(want, rel=1e-12)
    op.forget()
    assert op.pending_pitch() == 0.0
    # without the predictor (the default) the command keeps pushing at the full error
    plain = MapOperator(ROBOT, OperatorSettings(), PERIOD)
    first, *_, last = [plain.command(pose, FlatGround()) for _ in range(60)]
    assert last.kappa_p == pytest.approx(first.kappa_p, rel=1e-9)


def test_pitch_predictor_ring_covers_a_slow_head():
    """At a crawl the delay spans many periods; the ring keeps them (no allocation)."""
    op = MapOperator(ROBOT, replace(PREDICT, speed=0.002), PERIOD)
    pose = _pitched(0.05, ROBOT.wheel_radius + op.settings.clearance)
    for _ in range(2000):  # more periods than the ring holds
        op.command(pose, FlatGround())
    assert math.isfinite(op.pending_pitch()) and op.pending_pitch() < 0.0


class _Noisy:
    """Flat ground known everywhere with ±``amp`` of fixed random noise per 2 cm cell
    (what a sensed map of a flat floor looks like)."""

    def __init__(self, amp: float, seed: int = 0):
        self.table = np.random.default_rng(seed).uniform(-amp, amp, (512, 512))

    def heights(self, x, y):
        i = np.floor(np.asarray(x) / 0.02).astype(int) % 512
        j = np.floor(np.asarray(y) / 0.02).astype(int) % 512
        return self.table[i, j]

    def known(self, x, y):
        return np.ones(np.broadcast(np.asarray(x), np.asarray(y)).shape, dtype=bool)


def _lanes(settings: OperatorSettings) -> set[float]:
    op = MapOperator(ROBOT, settings, PERIOD)
    ground, lanes = _Noisy(0.006), set()
    for x in np.arange(0.0, 2.0, 0.05):
        op.replan(float(x), ground)
        lanes.add(round(op.lane, 6))
    return lanes


def test_with_a_lane_tolerance_map_noise_alone_never_moves_the_lane():
    assert _lanes(OperatorSettings(lane_tolerance=0.02)) == {0.0}
    # compared with no tolerance (the default), the same noise takes the lane off the
    # mission's axis
    assert _lanes(OperatorSettings()) != {0.0}


def _head_pitch_after(settle: float, **operator) -> np.ndarray:
    sc = load_scenario("flat-field")
    a = sc.autonomy
    op = replace(a.operator, **operator)
    sc = replace(sc, autonomy=replace(a, time_limit=35.0, operator=op))
    log = run_scenario(sc, None, video=False).log
    return log.head_pitch()[log.column("t") > settle]


def test_the_predictor_stops_the_head_bobbing_on_a_flat_floor():
    """Closed loop in the twin (onboard knowledge, datasheet sensors): pursuit on the
    measured pitch alone (the default) oscillates (0.34-0.36 rad, a period of about
    7 s); with the predictor the head stays within 0.15 rad of level (measured:
    0.06-0.07 rad; ``docs/results/operator_pitch.py``)."""
    assert np.max(np.abs(_head_pitch_after(8.0, pitch_delay_links=1.0))) < 0.15
    assert np.max(np.abs(_head_pitch_after(8.0))) > 0.2
