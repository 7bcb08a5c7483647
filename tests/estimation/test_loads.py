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


def test_a_straight_body_on_flat_ground_rests_on_its_wheels() -> None:
    """No torques but gravity's at the pitch joints between supports, wheels on a
    line: the estimate puts the weight on the wheels, none on the belly."""
    est = LoadEstimator(ROBOT)
    body = forward_kinematics(ROBOT, np.zeros(ROBOT.n_joints), (0.0, 0.0, 0.05))
    loads = est.estimate(body, np.zeros(ROBOT.n_joints), np.zeros((ROBOT.n_wheels, 2)))
    assert loads.grounded.all()
    assert loads.belly_load < 0.05 * est.weight
    assert float(np.sum(loads.wheels)) == pytest.approx(est.weight, rel=0.05)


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
