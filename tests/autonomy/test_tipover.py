import json
import math

import numpy as np
import pytest

from snakeshape.autonomy.stability import body_pose
from snakeshape.autonomy.tipover import (
    Mechanism,
    PeriodRecord,
    TipoverHistory,
    TipoverRule,
    classify_tipover,
)
from snakeshape.errors import SnakeshapeError
from snakeshape.interface import Reading
from snakeshape.kinematics.robot import preset_robot

ROBOT = preset_robot("t2-snake-3.1")
N = ROBOT.n_wheels
DT = 0.05
ALL = tuple(f"w{j}{s}" for j in range(N + 1) for s in "lr")
RULE = TipoverRule(onset_roll=math.radians(10.0), history=2.0)  # the synthetic runs' rule


def _run(before: dict, k_fall: int = 10, roll_end: float = 1.2, n: int = 40):
    """A synthetic recorded run: upright with ``before``'s state, then a roll ramp."""
    recs = []
    for k in range(n):
        fall = max(0, k - (n - k_fall))
        roll = roll_end * fall / k_fall
        base = dict(t=k * DT, wheels=ALL, links=(), margin=0.05, support="polygon", com_y=0.0,
                    com_height=0.05, roll=roll, roll_rate=roll_end / k_fall / DT if fall else 0.0,
                    v_c=0.05)  # fmt: skip
        if roll < math.radians(10.0):  # upright (the rule's onset_roll): ``before`` holds
            base.update(before)
        recs.append(PeriodRecord(**base))
    return recs


CASES = [
    ({"wheels": (), "links": (4, 16), "support": "line", "margin": -0.003},
     Mechanism.LINE_SUPPORT_BRIDGE),
    ({"wheels": ("w3l", "w5l"), "links": (8,), "margin": 0.002}, Mechanism.LINE_SUPPORT_BRIDGE),
    ({"wheels": ("w3r", "w4r", "w5r"), "links": (9, 10), "margin": 0.02},
     Mechanism.ONE_SIDED_SUPPORT),
    ({"mode": "local", "support": "line", "margin": 0.0}, Mechanism.ARCH_DURING_LOCAL),
    ({"com_y": -0.27}, Mechanism.EDGE_OF_FIELD),
    ({}, Mechanism.OTHER),
]  # fmt: skip


@pytest.mark.parametrize("before, mech", CASES, ids=[c[1].name for c in CASES])
def test_synthetic_runs_are_named(before, mech):
    recs = _run(before)
    c = classify_tipover(recs, RULE)
    assert c.mechanism is mech
    assert c.t_onset == pytest.approx(31 * DT)  # last upright record: roll 0.12 rad
    assert c.t_detect == pytest.approx(39 * DT)
    assert c.roll_detect_deg == pytest.approx(math.degrees(1.2 * 9 / 10))
    json.dumps(c.to_dict())  # JSON-able
    assert c.to_dict()["mechanism"] == mech.name


def test_onset_is_the_last_upright_record_and_numbers_come_from_it():
    recs = _run({"wheels": ("w2r", "w3r"), "margin": 0.01, "v_c": 0.04, "kappa_p": -2.0})
    c = classify_tipover(recs, RULE)
    assert (c.left_wheels, c.right_wheels) == (0, 2)
    assert c.margin_onset_m == pytest.approx(0.01) and c.margin_min_m == pytest.approx(0.01)
    assert c.kappa_p == -2.0 and c.v_c == 0.04
    assert c.roll_rate_max_deg_s == pytest.approx(math.degrees(1.2 / 10 / DT))


def test_no_upright_record_uses_the_first():
    recs = [PeriodRecord(k * DT, (), (), -0.1, "none", 0.0, math.nan, 1.5, 0.0) for k in range(3)]
    c = classify_tipover(recs)
    assert c.t_onset == 0.0 and c.to_dict()["com_height_m"] is None
    assert c.mechanism is Mechanism.NOT_UPRIGHT_IN_HISTORY


def test_default_rule_sees_a_slow_lean_as_its_onset():
    """A body leaning 15° for seconds on uneven ground is still upright by the default
    rule (20°, 10 s of history): the onset is found, not the first record."""
    lean, one_sided = math.radians(15.0), ("w3r", "w4r", "w5r")
    recs = [
        PeriodRecord(
            k * DT,
            one_sided if k < 80 else (),
            (),
            0.02,
            "polygon",
            0.0,
            0.1,
            lean if k < 80 else lean + 0.1 * (k - 79),
            0.0,
        )
        for k in range(100)
    ]
    c = classify_tipover(recs)
    assert c.mechanism is Mechanism.ONE_SIDED_SUPPORT and c.t_onset == pytest.approx(79 * DT)
    assert TipoverRule().history == 10.0


def test_history_records_a_rolling_body_and_keeps_two_seconds():
    hist = TipoverHistory(ROBOT, DT, RULE)
    wc = np.ones((N + 1, 2), bool)
    lc = np.zeros(2 * N, bool)
    z = np.zeros((N, 2))
    for k in range(60):
        phi = 0.0 if k < 40 else 0.05 * (k - 40)  # rolls at 1 rad/s after 2 s
        q = np.array([math.cos(phi / 2), math.sin(phi / 2), 0, 0])
        rd = Reading(time=k * DT, joint_angles=np.zeros(ROBOT.n_joints),
                     joint_speeds=np.zeros(ROBOT.n_joints), wheel_speeds=z, wheel_torques=z,
                     wheel_torque_limit=1.0, belly_forces=np.zeros(2 * N), imu_acc=np.zeros(3),
                     imu_gyro=np.zeros(3), joint_currents=np.zeros(ROBOT.n_joints),
                     wheel_currents=z)  # fmt: skip
        pose = body_pose(ROBOT, rd.joint_angles, q, np.array([0.0, 0.1, 0.05]))
        if k >= 50:
            wc[:, 0] = False  # left wheels lift
        rec = hist.record(k * DT, rd, wc, lc, pose, (0.05, 0, 0), axis_y=0.1)
    assert len(hist.records) == 40
    assert rec.roll == pytest.approx(0.95) and rec.roll_rate == pytest.approx(1.0)
    assert rec.com_y == pytest.approx(0.0, abs=1e-12)
    assert rec.support == "line" and rec.margin < 0
    first = hist.records[0]
    assert first.margin == pytest.approx(ROBOT.wheel_offset) and first.support == "polygon"
    c = hist.classify()
    # the last record under 10° is k = 43 (0.15 rad), with every wheel down
    assert c.t_onset == pytest.approx(43 * DT)
    assert c.mechanism is Mechanism.OTHER


@pytest.mark.parametrize(
    "call",
    [
        lambda: classify_tipover([]),
        lambda: PeriodRecord(0.0, (), (), 0.0, "polygon", 0, 0, 0, 0, mode="drive"),
        lambda: PeriodRecord(0.0, (), (), 0.0, "square", 0, 0, 0, 0),
        lambda: TipoverRule(onset_roll=0.0),
    ],
)
def test_bad_input_raises(call):
    with pytest.raises(SnakeshapeError):
        call()
