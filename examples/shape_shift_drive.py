"""Drive the head along an S-curve and watch the shape propagate to the tail.

Run: python examples/shape_shift_drive.py
"""

import math

import numpy as np

from snakeshape import ShapeShift, preset_robot

robot = preset_robot("t2-snake-3.1")
ss = ShapeShift(robot, dt=0.05)
v_c = 0.05  # m/s
for k in range(600):  # 30 s
    t = 0.05 * k
    cmd = ss.step(v_c, kappa_y=2.0 * math.sin(0.4 * t), kappa_p=0.0)
    if k % 100 == 0:
        yaw = np.round(cmd.joint_targets[0::2], 2)
        print(f"t = {t:5.1f} s  s_h = {cmd.s_head:5.2f} m  yaw joints {yaw}")
print("saturated joint-periods:", ss.saturation_count)
print("wheel motor speeds [rad/s] (left, right):")
print(np.round(cmd.wheel_speeds, 3))
