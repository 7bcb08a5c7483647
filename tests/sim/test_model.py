import mujoco
import numpy as np
import pytest

from snakeshape.errors import ConfigError
from snakeshape.kinematics.robot import RobotParams
from snakeshape.sim.model import SimParams, build_mjcf
from snakeshape.sim.terrain import belly_box, random_step_field


@pytest.mark.parametrize(
    "robot",
    [RobotParams(), RobotParams(n_wheels=2), RobotParams(n_wheels=5, link_length=0.12),
     RobotParams(n_wheels=12, link_length=0.07, wheel_radius=0.04, wheel_offset=0.05)],
)  # fmt: skip
def test_model_compiles(robot):
    m = mujoco.MjModel.from_xml_string(build_mjcf(robot, terrain=belly_box()))
    n = robot.n_wheels
    assert m.njnt == 1 + robot.n_joints + 2 * n + 2
    assert m.nu == robot.n_joints + 2 * n
    assert m.nv == 6 + robot.n_joints + 2 * n + 2
    # joint limits and servo ranges follow the robot parameters
    j1 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "j1")
    np.testing.assert_allclose(m.jnt_range[j1], [-robot.yaw_limit, robot.yaw_limit], rtol=1e-5)


def test_total_mass_and_sensors():
    m = mujoco.MjModel.from_xml_string(build_mjcf(RobotParams()))
    assert float(np.sum(m.body_mass)) == pytest.approx(18 * 0.3 + 20 * 0.05)
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i) for i in range(m.nsensor)}
    assert {"q1", "dq17", "wv9r", "wt1l", "belly18", "acc", "gyro", "quat"} <= names


def test_step_field_model_compiles():
    m = mujoco.MjModel.from_xml_string(build_mjcf(RobotParams(), terrain=random_step_field(3)))
    assert m.ngeom > 50


@pytest.mark.parametrize("kw", [{"link_mass": 0.0}, {"timestep": -1}, {"link_fill": 1.5},
                                {"joint_damping": -0.1}])  # fmt: skip
def test_bad_sim_params(kw):
    with pytest.raises(ConfigError):
        SimParams(**kw)
    with pytest.raises(ConfigError, match="unknown key"):
        SimParams.from_dict({"link_mas": 1.0})
