"""The load estimate: its gravity model against MuJoCo, its loads against the twin's
touch sensors (a belly box, two boxes, flat ground)."""

from __future__ import annotations

import numpy as np
import pytest

from snakeshape.errors import SnakeshapeError
from snakeshape.estimation.loads import LoadEstimator, LoadSettings
from snakeshape.kinematics.robot import forward_kinematics, preset_robot

ROBOT = preset_robot("t2-snake-3.1")


def test_settings_are_checked() -> None:
    with pytest.raises(SnakeshapeError, match=r"loads\.link_mass"):
        LoadSettings(link_mass=-1.0)
    with pytest.raises(SnakeshapeError, match=r"loads\.lift_per_wheel must be true or false"):
        LoadSettings(lift_per_wheel=1)  # type: ignore[arg-type]


def test_a_straight_body_on_flat_ground_rests_on_its_wheels() -> None:
    """No torques but gravity's at the pitch joints between supports, wheels on a
    line: the estimate puts the weight on the wheels, none on the belly."""
    est = LoadEstimator(ROBOT)
    body = forward_kinematics(ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, 0.05))
    loads = est.estimate(body, np.zeros(ROBOT.n_joints), np.zeros((ROBOT.n_wheels, 2)))
    assert loads.grounded.all()
    assert loads.belly_load < 0.05 * est.weight
    assert float(np.sum(loads.wheels)) == pytest.approx(est.weight, rel=0.05)


def test_the_belly_share_is_the_links_part_of_what_the_supports_carry() -> None:
    from snakeshape.estimation.loads import LoadEstimate

    n = ROBOT.n_wheels
    loads = LoadEstimate(np.full(2 * n, 1.0), np.full(n + 1, 3.0), np.ones(n + 1, bool), 0.5, 1.0)
    assert loads.belly_share == pytest.approx(2 * n / (2 * n + 3 * (n + 1)))
    none = loads._replace(belly=np.zeros(2 * n), wheels=np.zeros(n + 1))
    assert np.isnan(none.belly_share)


class _Map:
    """A height map that knows the ground only where ``h(x, y)`` is finite."""

    def __init__(self, h):
        self.h = h

    def heights(self, x, y):
        return np.vectorize(self.h, otypes=[float])(np.asarray(x, float), np.asarray(y, float))

    def known(self, x, y):
        return np.isfinite(self.heights(x, y))


def _grounded(body, ground) -> np.ndarray:
    from snakeshape.kinematics.robot import wheel_ground_points

    est = LoadEstimator(ROBOT, LoadSettings(lift_per_wheel=True))
    return est._grounded_wheels(wheel_ground_points(ROBOT, body), ground)


def test_the_lift_test_reads_the_ground_under_each_wheel() -> None:
    """``lift_per_wheel``: a straight body on flat ground: every pair touches, with the map
    or without;
    tilted by a pitch error of the estimate (3°: the tail end 0.08 m low), still every pair
    (the clearances are read from their own lower hull, not from the lowest one)."""
    from snakeshape.kinematics.so3 import exp_so3

    flat = _Map(lambda x, y: 0.0)
    body = forward_kinematics(ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, 0.05))
    assert _grounded(body, flat).all() and _grounded(body, None).all()
    tilted = forward_kinematics(
        ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, 0.05), exp_so3(np.array([0.0, -0.05, 0.0]))
    )
    assert tilted.points[-1, 2] < -0.03  # the tail end 0.08 m below the head
    assert _grounded(tilted, flat).all()


def test_a_pair_on_a_mapped_box_touches_and_one_in_the_air_does_not() -> None:
    """Pair 4's wheels on a 60 mm box the map knows (as the start seeds it under the
    wheels): grounded, although far above the lower hull of the others; without the
    map it reads as lifted. Pair 6 raised 20 mm over known flat ground: lifted."""
    l = ROBOT.link_length
    x4 = -8 * l  # pair j sits at joint 2j, 2 j l behind the head point
    box = _Map(lambda x, y: 0.06 if abs(x - x4) < 0.04 else 0.0)
    psi = np.zeros(ROBOT.n_joints)
    body = forward_kinematics(ROBOT, psi, (0.0, 0.0, 0.05))
    lift = np.zeros(len(body.points))
    lift[8] = 0.06
    raised = body._replace(
        points=body.points + lift[:, None] * [0.0, 0.0, 1.0],
        wheel_centres=body.wheel_centres + (lift[2::2][:, None] * [0, 0, 1]),
    )
    g = _grounded(raised, box)
    assert g[4] and g.sum() == len(g)
    assert not _grounded(raised, None)[4]
    lift[:] = 0.0
    lift[12] = 0.02
    hang = body._replace(
        points=body.points + lift[:, None] * [0.0, 0.0, 1.0],
        wheel_centres=body.wheel_centres + (lift[2::2][:, None] * [0, 0, 1]),
    )
    g = _grounded(hang, _Map(lambda x, y: 0.0))
    assert not g[6] and g.sum() == len(g) - 1


def test_a_rolled_pair_touches_by_its_lower_wheel() -> None:
    """The body rolled 10° about its axis on flat known ground with the lower wheels'
    points on it: every pair touches (one wheel each); the pair centre alone would
    hang 9 mm above the floor."""
    from snakeshape.kinematics.robot import wheel_ground_points
    from snakeshape.kinematics.so3 import exp_so3

    body = forward_kinematics(
        ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, 0.0), exp_so3(np.array([0.17, 0.0, 0.0]))
    )
    low = wheel_ground_points(ROBOT, body)[..., 2].min(axis=1)
    body = body._replace(
        points=body.points - [0, 0, low.min()], wheel_centres=body.wheel_centres - [0, 0, low.min()]
    )
    assert _grounded(body, _Map(lambda x, y: 0.0)).all()
    centre_low = body.wheel_centres[:, 2] - ROBOT.wheel_radius
    assert centre_low.min() > 0.006  # above the tolerance: the old centre test lifted them


mujoco = pytest.importorskip("mujoco")


def _twin(scenario: str, **terrain):
    from snakeshape.experiments.runner import make_twin
    from snakeshape.experiments.scenario import load_scenario

    return make_twin(load_scenario(scenario), "oracle")


def test_gravity_torques_match_mujoco_for_static_poses() -> None:
    """The robot in the air, at random joint angles and head attitudes: the model's
    holding torques equal MuJoCo's ``qfrc_bias`` (gravity at rest) at every joint."""
    tw = _twin("flat")
    m, d = tw.model, tw.data
    est = LoadEstimator(ROBOT, LoadSettings(link_mass=0.3, wheel_mass=0.05))
    assert est.weight == pytest.approx(mujoco.mj_getTotalmass(m) * 9.81, rel=1e-9)
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{k}") for k in range(1, 18)]
    dof, qad = m.jnt_dofadr[jid], m.jnt_qposadr[jid]
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-0.6, 0.6, ROBOT.n_joints) * ROBOT.joint_limits
        d.qpos[qad] = q
        d.qpos[2] = 1.0  # well above the floor: no contact
        quat = rng.normal(size=4)
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        p, R = tw.true_head_pose()
        body = forward_kinematics(ROBOT, q, p, R)
        assert np.allclose(est.gravity_torques(body), d.qfrc_bias[dof], atol=1e-6)


def _settled_loads(sc):
    """The twin at rest on its start terrain: (estimated loads, true belly forces)."""
    from snakeshape.experiments.runner import make_twin

    tw = make_twin(sc, "oracle")
    for _ in range(10):  # half a second at rest
        tw.advance()
    r = tw.read()
    p, R = tw.true_head_pose()
    body = forward_kinematics(ROBOT, r.joint_angles, p, R)
    kt = sc.sensors.resolved().servo.joint_torque_constant
    est = LoadEstimator(ROBOT, sc.loads)
    return (
        est,
        est.estimate(body, r.joint_currents * kt, r.wheel_torques, sc.terrain),
        (tw.true_belly_forces()),
    )


def _clusters(forces: np.ndarray, threshold: float = 4.0) -> list[list[int]]:
    out: list[list[int]] = []
    for k in (np.flatnonzero(forces > threshold) + 1).tolist():
        if out and k == out[-1][-1] + 1:
            out[-1].append(k)
        else:
            out.append([k])
    return out


@pytest.mark.parametrize("seed", [4, 10])  # one box under joint 11; two (joints 7, 11)
def test_the_loads_find_the_belly_obstacles_the_touch_sensors_feel(seed: int) -> None:
    """belly-random at rest, the paper's robot (no belly sensors): from the servo
    currents alone the estimate puts most of the weight where the touch sensors (the
    twin's ground truth) feel it, each true contact within one link of an estimated
    one, and no estimated contact where nothing touches."""
    from dataclasses import replace

    from snakeshape.experiments.scenario import load_scenario
    from snakeshape.experiments.seeding import field_scenario

    base = field_scenario(load_scenario("belly-random"), seed)
    sc = replace(base, robot=replace(base.robot, belly_sensors=False))
    est, loads, true = _settled_loads(sc)
    assert loads.belly_load == pytest.approx(float(np.sum(true)), abs=0.15 * est.weight)
    found, truth = _clusters(loads.belly), _clusters(true)
    assert len(truth) == (2 if seed == 10 else 1)
    for c in truth:  # every true contact is found within one link
        assert min(abs(k - j) for k in c for f in found for j in f) <= 1, (found, truth)
    for f in found:  # nothing found far from a true contact
        assert min(abs(k - j) for k in f for c in truth for j in c) <= 1, (found, truth)


def test_on_flat_ground_the_wheels_carry_the_robot() -> None:
    from dataclasses import replace

    from snakeshape.experiments.scenario import load_scenario

    base = load_scenario("flat")
    sc = replace(base, robot=replace(base.robot, belly_sensors=False))
    est, loads, true = _settled_loads(sc)
    assert float(np.sum(true)) < 1.0
    assert loads.belly_load < 0.1 * est.weight
