"""The servos' present current in the twin: torque constant, noise, quantisation, seeds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from snakeshape.errors import ConfigError, SnakeshapeError
from snakeshape.hardware import units
from snakeshape.kinematics.robot import preset_robot
from snakeshape.sensing.spec import SensorSpec, ServoSpec
from snakeshape.sim.sensors import ServoCurrents

pytest.importorskip("mujoco")

from snakeshape.sim.terrain import flat
from snakeshape.sim.twin import MujocoRobot

ROBOT = preset_robot("t2-snake-3.1")
NJ, NW = ROBOT.n_joints, 2 * ROBOT.n_wheels
SPEC = ServoSpec()
UNIT = SPEC.current_unit


def _head_lifted(sensors: SensorSpec | None = None, seed: int | None = None) -> MujocoRobot:
    """Pitch joint 2 held at 0.5 rad: links 1-2 and the head's dummy wheels in the air,
    carried by joint 2's servo against gravity (1.5 s, at rest)."""
    q = np.zeros(NJ)
    q[1] = 0.5
    tw = MujocoRobot(ROBOT, terrain=flat(), head_position=(0.0, 0.0, 0.051),
                     initial_joint_angles=q, sensors=sensors, seed=seed)  # fmt: skip
    for _ in range(30):
        tw.send(q, np.zeros((ROBOT.n_wheels, 2)))
        tw.advance()
    return tw


def _gravity_moment_of_the_head(tw: MujocoRobot) -> float:
    """Gravity's moment about joint 2's axis on the part in front of it [N·m]."""
    m, d = tw.model, tw.data
    j = m.joint("j2").id
    p, axis = d.xanchor[j], d.xaxis[j]
    return float(sum(
        axis @ np.cross(d.xipos[b] - p, m.body_mass[b] * m.opt.gravity)
        for b in (m.body(name).id for name in ("link1", "link2", "w0l", "w0r"))
    ))  # fmt: skip


def test_a_torque_maps_to_its_count():
    """0.1 N·m on a joint: 0.1 / 2.41 = 41.49 mA = 15.43 units → 15 units = 40.35 mA;
    the same on a wheel: 0.1 / 1.78 = 56.18 mA = 20.88 units → 21 units, reported as 0.10055 N·m."""
    cur = ServoCurrents(replace(SPEC, current_noise_units=0.0), np.random.default_rng(0), 1, 1)
    i = cur.currents(np.array([0.1, 0.1]))
    np.testing.assert_allclose(i, [15 * UNIT, 21 * UNIT], rtol=1e-12)
    assert units.current_to_units(i).tolist() == [15, 21]  # the hardware's conversion agrees
    assert units.current_to_units(-i, -1).tolist() == [15, 21]  # a servo mounted mirrored
    assert i[1] * SPEC.wheel_torque_constant == pytest.approx(0.1005522, abs=1e-9)
    assert cur.currents(np.array([-1e-4, 0.0])).tolist() == [0.0, 0.0]  # no -0.0
    assert units.CURRENT_UNIT_A == UNIT


def test_joint_current_holds_the_head_against_gravity():
    """The twin's joint 2 current × K_t is MuJoCo's actuator force within the noise, and
    that force is gravity's moment on the lifted head (a static check of the model)."""
    tw = _head_lifted()
    r = tw.read()
    tau = tw.true_actuator_torques()
    assert tw.contact_masks()[0][0].sum() == 0  # the head's wheels are off the ground
    assert tau[1] == pytest.approx(_gravity_moment_of_the_head(tw), rel=1e-4)
    assert tau[1] > 0.5  # a real load: ≈ 0.63 N·m, about 97 current units
    kt = SPEC.joint_torque_constant
    allowed = (4 * SPEC.current_noise_units + 0.5) * UNIT  # 4σ noise + half a quantum
    assert np.max(np.abs(r.joint_currents - tau[:NJ] / kt)) <= allowed
    assert np.max(np.abs(r.wheel_currents.ravel() - tau[NJ:] / SPEC.wheel_torque_constant)) <= (
        allowed
    )
    np.testing.assert_allclose(r.wheel_torques, r.wheel_currents * SPEC.wheel_torque_constant)
    # every value is a whole number of units
    n = np.concatenate([r.joint_currents, r.wheel_currents.ravel()]) / UNIT
    np.testing.assert_allclose(n, np.rint(n), atol=1e-9)


def test_perfect_preset_gives_the_exact_torque_over_the_constant():
    tw = _head_lifted(SensorSpec(preset="perfect"))
    r = tw.read()
    tau = tw.true_actuator_torques()
    np.testing.assert_allclose(r.joint_currents, tau[:NJ] / SPEC.joint_torque_constant,
                               rtol=1e-14, atol=1e-300)  # fmt: skip
    np.testing.assert_allclose(r.wheel_torques.ravel(), tau[NJ:], rtol=1e-14, atol=1e-300)
    assert tw.sensors.servo.current_unit == 0.0 and tw.sensors.servo.current_sigma == 0.0


def test_same_seed_same_currents_and_independent_streams():
    a, b, c = _head_lifted(seed=3), _head_lifted(seed=3), _head_lifted(seed=4)
    ra, rb, rc = a.read(), b.read(), c.read()
    np.testing.assert_array_equal(ra.joint_currents, rb.joint_currents)
    np.testing.assert_array_equal(ra.wheel_currents, rb.wheel_currents)
    assert not np.array_equal(ra.joint_currents, rc.joint_currents)
    # the current noise has its own stream: the encoders and the IMU read as without it
    quiet = _head_lifted(SensorSpec(servo=ServoSpec(current_noise_units=0.0)), seed=3)
    rq = quiet.read()
    np.testing.assert_array_equal(rq.joint_angles, ra.joint_angles)
    np.testing.assert_array_equal(rq.imu_gyro, ra.imu_gyro)


def test_noise_sigma_over_many_samples():
    """70 000 samples at spread torques: the error in units has the σ of the noise and
    the rounding together, √(σ² + 1/12) = 2.021 for σ = 2 (within 2 %: 40 times the
    standard error of a σ estimated from this many samples, 0.27 %), and mean 0."""
    rng = np.random.default_rng(11)
    cur = ServoCurrents(SPEC, np.random.default_rng(5), NJ, NW)
    kt = cur.torque_constant
    err = []
    for _ in range(2000):
        tau = rng.uniform(-2.0, 2.0, NJ + NW)
        err.append((cur.currents(tau) - tau / kt) / UNIT)
    e = np.concatenate(err)
    expect = np.sqrt(SPEC.current_noise_units**2 + 1.0 / 12.0)
    assert np.std(e) == pytest.approx(expect, rel=0.02)
    assert abs(np.mean(e)) < 0.05


def test_noise_in_the_twin_matches_its_sigma():
    """At rest over 100 periods, 3500 samples of reading − actuator force / K_t (±8 %)."""
    tw = _head_lifted()
    kt = tw._cur.torque_constant
    err = []
    for _ in range(100):
        tw.advance()
        r = tw.read()
        i = np.concatenate([r.joint_currents, r.wheel_currents.ravel()])
        err.append((i - tw.true_actuator_torques() / kt) / UNIT)
    e = np.concatenate(err)
    assert np.std(e) == pytest.approx(np.sqrt(2.0**2 + 1 / 12), rel=0.08)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"joint_torque_constant": 0.0}, "sensors.servo.joint_torque_constant must be"),
        ({"wheel_torque_constant": float("nan")}, "sensors.servo.wheel_torque_constant"),
        ({"current_unit": -1e-3}, "sensors.servo.current_unit must be a finite number ≥ 0"),
        ({"current_noise_units": True}, "sensors.servo.current_noise_units"),
    ],
)
def test_bad_servo_specs(kwargs, needle):
    with pytest.raises(SnakeshapeError, match=needle):
        ServoSpec(**kwargs)


def test_servo_table_in_a_scenario(tmp_path):
    from snakeshape.experiments.scenario import load_scenario

    base = "robot = 't2-snake-3.1'\n[[phases]]\nduration = 1.0\nv_c = 0.05\n"
    p = tmp_path / "s.toml"
    p.write_text(base + "[sensors.servo]\njoint_torque_constant = 1.5\ncurrent_noise_units = 0\n")
    sc = load_scenario(str(p))
    assert sc.sensors.servo == ServoSpec(joint_torque_constant=1.5, current_noise_units=0.0)
    p.write_text(base + "[sensors.servo]\njoint_torque_constant = 50.0\n")
    with pytest.raises(ConfigError, match=r"sensors.servo.joint_torque_constant = 50 .*0.01, 20"):
        load_scenario(str(p))
    p.write_text(base + "[sensors.servo]\nkt = 2.0\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['kt'\]"):
        load_scenario(str(p))
