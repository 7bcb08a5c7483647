"""The control loop against your own robot: implement RobotInterface, reuse the loop.

Here the "robot" is an ideal kinematic one (servos reach their targets in one
period, the head rolls at the first wheel pair's speed); a hardware robot would
read its servos and sensors in ``read`` and write them in ``send``. The loop, the
controller, the driver and the log are the ones ``snakeshape run`` uses in the twin.
Run: python examples/custom_driver.py
"""

import numpy as np

from snakeshape import DeformingPart, LocalSettings, SnakeController, preset_robot
from snakeshape.drivers.scripted import ScriptedDriver, ScriptedPhase
from snakeshape.interface import Reading, RobotInterface, validate_command
from snakeshape.loop import HeadCommand, run_loop
from snakeshape.observers.log import MemoryLog


class KinematicRobot:
    def __init__(self, robot, period=0.05):
        self.robot, self.period = robot, period
        self.q = np.zeros(robot.n_joints)
        self.head = np.array([0.0, 0.0, robot.wheel_radius])
        self._target, self._wheels = self.q.copy(), np.zeros((robot.n_wheels, 2))
        self.k = 0

    def read(self) -> Reading:
        n = self.robot.n_wheels
        return Reading(
            time=self.k * self.period,
            joint_angles=self.q.copy(),
            joint_speeds=np.zeros_like(self.q),
            wheel_speeds=self._wheels.copy(),
            wheel_torques=np.zeros((n, 2)),
            wheel_torque_limit=1.0,
            belly_forces=None,  # no belly sensors
            imu_acc=np.array([0.0, 0.0, 9.81]),  # accelerometer (gravity)
            imu_gyro=np.zeros(3),
            joint_currents=np.zeros_like(self.q),  # servo present currents [A]
            wheel_currents=np.zeros((n, 2)),
        )

    def send(self, joint_targets, wheel_speeds):
        self._target, self._wheels = validate_command(self.robot, joint_targets, wheel_speeds)

    def advance(self):
        self.q = self._target.copy()
        self.head[0] += self.period * self.robot.wheel_radius * float(np.mean(self._wheels[0]))
        self.k += 1


robot = preset_robot("t2-snake-3.1")
hw = KinematicRobot(robot)
assert isinstance(hw, RobotInterface)
driver = ScriptedDriver([
    ScriptedPhase("drive", "shape_shift", 100, HeadCommand(v_c=0.05)),
    ScriptedPhase("lift", "local", 300, part=DeformingPart(robot, 3, 7), local=LocalSettings()),
    ScriptedPhase("resume", "shape_shift", 100, HeadCommand(v_c=0.05)),
])  # fmt: skip
log = MemoryLog(robot, driver.total_steps + 1)
run_loop(hw, SnakeController(robot, dt=hw.period), driver, [log], driver.total_steps + 1)
for span in driver.spans:
    rows = slice(span.start_step, span.end_step)
    d_c = log.column("d_c_m")[rows]
    extra = f", d_c {d_c[0]:.3f} -> {d_c[-1]:.3f} m" if span.mode == "local" else ""
    travel = log.column("head_distance_m")[rows]
    print(f"{span.name:<7s} {span.mode:<11s} head {travel[0]:.3f} -> {travel[-1]:.3f} m{extra}")
