"""Check the paper's Exp. 4.1 settings with the kinematic preview before using them.

Run: python examples/preview_paper_settings.py
"""

import numpy as np

from snakeshape import DeformingPart, LocalSettings, preset_robot, preview

robot = preset_robot("t2-snake-3.1")
psi0 = np.zeros(robot.n_joints)
psi0[[6, 7, 9, 10, 11]] = [0.05, 0.25, -0.5, -0.05, 0.25]  # joints 7, 8, 10, 11, 12
part = DeformingPart(robot, front_wheel=3, rear_wheel=7)  # joints 6..14
for target in [(0.25, 0.0, 0.25), (0.25, 0.0, -0.1), (0.25, 0.3, 0.25)]:
    res = preview(robot, psi0, part, LocalSettings(target_point=target), duration=15.0)
    m = res.metrics()
    flags = [k for k, v in m["flags"].items() if v] or ["none"]
    print(
        f"p_st = {target}: d_c {m['d_c_initial_m']:.3f} -> {m['d_c_at_T_m']:.3f} m, "
        f"arch {m['middle_height_final_m']:.3f} m, joint ratio {m['max_joint_ratio']:.2f}, "
        f"flags: {', '.join(flags)}"
    )
