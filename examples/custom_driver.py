"""The control loop against your own robot driver: implement RobotInterface.

Here the "robot" is an ideal kinematic one (servos reach their targets in one
period); a hardware driver would read its servos and sensors in ``read`` and write
them in ``send``. The controller and loop are the same as in the twin.
Run: python examples/custom_driver.py
"""

import numpy as np

from snakeshape import DeformingPart, LocalSettings, SnakeController, preset_robot
from snakeshape.interface import Reading, RobotInterface, validate_command


class KinematicRobot:
    def __init__(self, robot, period=0.05):
        self.robot, self.period = robot, period
        self.q = np.zeros(robot.n_joints)
        self.t = 0.0
        self._target = self.q.copy()

    def read(self) -> Reading:
        n = self.robot.n_wheels
        return Reading(
            self.t,
            self.q.copy(),
            np.zeros_like(self.q),
            np.zeros((n, 2)),
            np.zeros((n, 2)),
            1.0,
            np.zeros(2 * n),
            np.zeros(3),
            np.zeros(3),
            np.array([1.0, 0, 0, 0]),
        )

    def send(self, joint_targets, wheel_speeds):
        self._target, _ = validate_command(self.robot, joint_targets, wheel_speeds)

    def advance(self):
        self.q = self._target.copy()
        self.t += self.period


robot = preset_robot("t2-snake-3.1")
hw = KinematicRobot(robot)
assert isinstance(hw, RobotInterface)
ctl = SnakeController(robot, dt=hw.period)
for k in range(400):
    if k == 100:
        ctl.start_local(DeformingPart(robot, 3, 7), LocalSettings(switch_back_after=15.0))
    cmd = ctl.step(hw.read().joint_angles, v_c=0.05)
    hw.send(cmd.joint_targets, cmd.wheel_speeds)
    hw.advance()
    if k % 50 == 0:
        extra = f", d_c {cmd.local.d_c:.3f} m" if cmd.local is not None else ""
        print(f"t = {hw.t:5.2f} s  mode {cmd.mode.value:<11s}{extra}")
