"""Point snakeshape at another robot: parameters, a curve fit, and its MuJoCo model.

Run: python examples/custom_robot.py   (the twin part needs: pip install -e .[sim])
"""

import math

from snakeshape import Constant, Curve, RobotParams, fit_error, joint_angles
from snakeshape.config.specs import save_robot_toml

robot = RobotParams(
    n_wheels=6,
    link_length=0.12,
    yaw_limit=math.radians(60),
    pitch_limit=math.radians(90),
    wheel_radius=0.06,
    wheel_offset=0.07,
    joint_speed_limit=3.0,
    name="six-wheeler",
)
save_robot_toml(robot, "six-wheeler.toml")  # reload: snakeshape.config.specs.load_robot_toml
print(
    "largest constant curvatures the limits allow:",
    f"κ_y {robot.max_yaw_curvature:.2f} /m, κ_p {robot.max_pitch_curvature:.2f} /m",
)
curve = Curve([Constant(0.8), Constant(0.8, kappa_y=2.0)])
psi = joint_angles(curve, robot, s_head=1.6)
print("joint angles:", [round(float(a), 3) for a in psi])
print(f"fit error: {fit_error(robot, psi, curve, 1.6).max_m * 1e3:.2f} mm")

try:
    from snakeshape.sim.model import build_mjcf

    with open("six-wheeler.xml", "w") as f:
        f.write(build_mjcf(robot))
    print("wrote six-wheeler.xml: python -m mujoco.viewer --mjcf=six-wheeler.xml")
except ImportError:
    print("install the sim extra to build the MuJoCo model")
