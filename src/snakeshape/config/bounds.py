"""Documented physical bounds of every number in a spec or scenario file.

A key ``"Owner.field"`` names a dataclass (or terrain generator) and its field.
The bounds are wide enough for any robot of this kind (a 5 mm to 2 m link, up to
40 wheel axles) and narrow enough that a value near 1e300 or 1e-9 is refused
before any work starts. ``docs/configuration.md`` lists them per table.

Where the cost of a run grows with a parameter (wheels, duration, a tiny period),
:func:`estimate_sim_seconds` and :func:`estimate_preview_seconds` estimate the
computing time first and the loaders refuse a run above :data:`MAX_ESTIMATE_S`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from snakeshape.errors import ConfigError


@dataclass(frozen=True)
class Bound:
    """Allowed values: ``lo ≤ v ≤ hi`` (numbers, each entry of a list), one of ``choices``
    (strings), at most ``max_items`` list entries and ``max_len`` characters."""

    lo: float | None = None
    hi: float | None = None
    unit: str = ""
    choices: tuple[str, ...] = ()
    max_items: int = 100
    max_len: int = 10_000

    def describe(self) -> str:
        if self.choices:
            return f"one of {list(self.choices)}"
        if self.lo is None and self.hi is None:
            return ""
        lo = "-∞" if self.lo is None else _num(self.lo)
        hi = "∞" if self.hi is None else _num(self.hi)
        return f"in [{lo}, {hi}]" + (f" {self.unit}" if self.unit else "")

    def check(self, v: Any, where: str) -> None:
        if isinstance(v, str):
            if self.choices and v not in self.choices:
                raise ConfigError(f"{where} must be one of {list(self.choices)}, got {v[:60]!r}")
            if len(v) > self.max_len:
                raise ConfigError(f"{where} has {len(v)} characters; at most {self.max_len}")
            return
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ConfigError(f"{where} = {_num(v)} is outside the allowed range {self.describe()}")


def _num(x: float) -> str:
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return f"{x:.6g}"


def default_bound(tp: Any) -> Bound | None:
    """The catch-all bound of a key the table below does not list."""
    if tp is float:
        return Bound(-1e6, 1e6)
    if tp is int:
        return Bound(-1_000_000_000, 1_000_000_000)
    if tp is str:
        return Bound()
    return None


def _b(lo: float | None, hi: float | None, unit: str = "", **kw: Any) -> Bound:
    return Bound(lo, hi, unit, **kw)


ANGLE = _b(-100.0, 100.0, "rad")
CURVATURE = _b(-100.0, 100.0, "1/m")  # a 1 cm radius: far beyond any joint limit
POSITION = _b(-1000.0, 1000.0, "m")
SIZE = _b(1e-3, 100.0, "m")
DURATION = _b(1e-3, 3600.0, "s")
SEED = _b(0, 2**63 - 1)
WHEELS = _b(1, 40)
TERRAIN_KINDS = ("flat", "belly-box", "belly-boxes", "step", "step-field", "valley-field",
                 "belly-random", "belly-double-random")  # fmt: skip
PHASE_MODES = ("shape_shift", "local")
METHODS = ("shape-shift", "paper", "auto", "auto-single")

BOUNDS: dict[str, Bound] = {
    # [sensors] (sensing.spec)
    "SensorSpec.preset": Bound(choices=("datasheet", "perfect")),
    "SensorSpec.seed": SEED,
    "RangeSensorSpec.mount_position": _b(-1.0, 1.0, "m"),
    "RangeSensorSpec.mount_pitch": _b(-math.pi / 2, math.pi / 2, "rad"),
    "RangeSensorSpec.fov_horizontal": _b(0.01, 3.0, "rad"),
    "RangeSensorSpec.fov_vertical": _b(0.01, 3.0, "rad"),
    "RangeSensorSpec.zones_horizontal": _b(1, 64),
    "RangeSensorSpec.zones_vertical": _b(1, 64),
    "RangeSensorSpec.min_range": _b(0.0, 10.0, "m"),
    "RangeSensorSpec.max_range": _b(0.01, 20.0, "m"),
    "RangeSensorSpec.rate": _b(0.5, 200.0, "Hz"),
    "RangeSensorSpec.latency": _b(0.0, 1.0, "s"),
    "RangeSensorSpec.noise_a": _b(0.0, 0.2, "m"),
    "RangeSensorSpec.noise_b": _b(0.0, 0.5),
    "RangeSensorSpec.dropout": _b(0.0, 1.0),
    "RangeSensorSpec.resolution": _b(0.0, 0.1, "m"),
    "ImuSpec.gyro_noise": _b(0.0, 0.1, "rad/s/√Hz"),
    "ImuSpec.gyro_bias_walk": _b(0.0, 0.01, "rad/s/√s"),
    "ImuSpec.gyro_bias_initial": _b(0.0, 0.1, "rad/s"),
    "ImuSpec.acc_noise": _b(0.0, 1.0, "m/s²/√Hz"),
    "ImuSpec.acc_bias_initial": _b(0.0, 1.0, "m/s²"),
    "ImuSpec.bandwidth": _b(1.0, 2000.0, "Hz"),
    "EncoderSpec.position_counts": _b(0, 1 << 20),
    "EncoderSpec.velocity_unit": _b(0.0, 100.0, "rpm"),
    "EncoderSpec.position_noise_counts": _b(0.0, 100.0),
    "ServoSpec.joint_torque_constant": _b(0.01, 20.0, "N·m/A"),
    "ServoSpec.wheel_torque_constant": _b(0.01, 20.0, "N·m/A"),
    "ServoSpec.current_unit": _b(0.0, 0.1, "A"),
    "ServoSpec.current_noise_units": _b(0.0, 1000.0),
    "FlowSensorSpec.mount_links": _b(1, 80),
    "FlowSensorSpec.mount_position": _b(-1.0, 1.0, "m"),
    "FlowSensorSpec.min_range": _b(0.0, 1.0, "m"),
    "FlowSensorSpec.max_range": _b(0.001, 10.0, "m"),
    "FlowSensorSpec.radians_per_count": _b(1e-5, 0.1, "rad"),
    "FlowSensorSpec.max_flow_rate": _b(0.1, 100.0, "rad/s"),
    "FlowSensorSpec.noise_counts": _b(0.0, 100.0),
    "FlowSensorSpec.noise_fraction": _b(0.0, 1.0),
    # robot (kinematics.robot.RobotParams)
    "RobotParams.n_wheels": _b(2, 40),
    "RobotParams.link_length": _b(0.005, 2.0, "m"),
    "RobotParams.yaw_limit": _b(0.01, math.pi, "rad"),
    "RobotParams.pitch_limit": _b(0.01, math.pi, "rad"),
    "RobotParams.wheel_radius": _b(0.002, 1.0, "m"),
    "RobotParams.wheel_offset": _b(0.002, 2.0, "m"),
    "RobotParams.joint_speed_limit": _b(0.01, 100.0, "rad/s"),
    "RobotParams.wheel_speed_limit": _b(0.1, 100.0, "rad/s"),
    "RobotParams.name": Bound(max_len=100),
    # [sim] (sim.model.SimParams)
    "SimParams.timestep": _b(1e-4, 0.02, "s"),
    "SimParams.link_mass": _b(1e-3, 100.0, "kg"),
    "SimParams.wheel_mass": _b(1e-3, 100.0, "kg"),
    "SimParams.link_width": _b(1e-3, 2.0, "m"),
    "SimParams.link_height": _b(1e-3, 2.0, "m"),
    "SimParams.link_fill": _b(0.05, 1.0),
    "SimParams.wheel_width": _b(1e-3, 2.0, "m"),
    "SimParams.joint_kp": _b(1e-3, 1e5, "N·m/rad"),
    "SimParams.joint_kv": _b(1e-4, 1e4, "N·m·s/rad"),
    "SimParams.joint_torque": _b(1e-3, 1e4, "N·m"),
    "SimParams.joint_damping": _b(0.0, 1e3, "N·m·s/rad"),
    "SimParams.joint_armature": _b(0.0, 10.0, "kg·m²"),
    "SimParams.wheel_kv": _b(1e-4, 1e4, "N·m·s/rad"),
    "SimParams.wheel_torque": _b(1e-3, 1e4, "N·m"),
    "SimParams.wheel_armature": _b(1e-6, 10.0, "kg·m²"),
    "SimParams.wheel_friction": _b(1e-4, 10.0),
    "SimParams.belly_friction": _b(1e-4, 10.0),
    "SimParams.head_wheel_friction": _b(1e-4, 10.0),
    "SimParams.floor_friction": _b(1e-4, 10.0),
    "SimParams.impratio": _b(1.0, 100.0),
    "SimParams.robot_condim": _b(3, 6),
    # curve spec
    "CurveFile.roll": ANGLE,
    "CurveFile.s_head": POSITION,
    "CurveFile.segments": Bound(max_items=1000),
    "ConstantSegment.length": SIZE,
    "ConstantSegment.kappa_y": CURVATURE,
    "ConstantSegment.kappa_p": CURVATURE,
    "ConstantSegment.roll": ANGLE,
    "HelixSegment.length": SIZE,
    "HelixSegment.curvature": CURVATURE,
    "HelixSegment.torsion": CURVATURE,
    "HelixSegment.phase": ANGLE,
    "HelixSegment.roll": ANGLE,
    "SegmentType.type": Bound(choices=("constant", "helix")),
    # preview spec and [local] tables
    "PreviewFile.duration": DURATION,
    "PreviewFile.period": _b(1e-3, 1.0, "s"),
    "PartTable.front_wheel": WHEELS,
    "PartTable.rear_wheel": WHEELS,
    "MorePartTable.front_wheel": WHEELS,
    "MorePartTable.rear_wheel": WHEELS,
    "MorePartTable.target_point": _b(-10.0, 10.0, "m"),
    "joint_angles": _b(-math.pi, math.pi, "rad"),
    "LocalSettings.target_point": _b(-10.0, 10.0, "m"),
    "LocalSettings.gain": _b(1e-6, 1e4),
    "LocalSettings.k_v": _b(-1e3, 0.0),
    "LocalSettings.T": DURATION,
    "LocalSettings.sigma_eps": _b(1e-6, 1.0),
    "LocalSettings.damping_max": _b(0.0, 10.0),
    "LocalSettings.safety_band": _b(1e-3, 2 * math.pi, "rad"),
    "LocalSettings.switch_back_after": DURATION,
    "LocalSettings.weights": _b(0.0, 1e3),
    "LocalSettings.psi_th": _b(1e-3, math.pi, "rad"),
    # scenario
    "ScenarioFile.name": Bound(max_len=200),
    "ScenarioFile.period": _b(1e-3, 1.0, "s"),
    "StartTable.head_position": POSITION,
    "StartTable.head_yaw": ANGLE,
    "StartTable.head_roll": _b(-2 * math.pi, 2 * math.pi, "rad"),
    "StartTable.settle": _b(0.0, 60.0, "s"),
    "Phase.name": Bound(max_len=200),
    "Phase.mode": Bound(choices=PHASE_MODES),
    "Phase.duration": DURATION,
    "Phase.v_c": _b(-2.0, 2.0, "m/s"),
    "Phase.kappa_y": CURVATURE,
    "Phase.kappa_p": CURVATURE,
    "Phase.front_wheel": WHEELS,
    "Phase.rear_wheel": WHEELS,
    "Success.resume_ratio": _b(0.0, 2.0),
    "Success.stuck_ratio": _b(0.0, 1.0),
    "Success.clear_x": POSITION,
    "TerrainTable.kind": Bound(choices=TERRAIN_KINDS),
    "TerrainTable.boxes": Bound(max_items=2000),
    "Box.x": POSITION,
    "Box.y": POSITION,
    "Box.length": SIZE,
    "Box.width": SIZE,
    "Box.height": _b(1e-3, 10.0, "m"),
    "Box.name": Bound(max_len=100),
    "single_step.x": POSITION,
    "single_step.height": _b(1e-3, 10.0, "m"),
    "single_step.depth": SIZE,
    "single_step.width": SIZE,
    "belly_box.x": POSITION,
    "belly_box.length": SIZE,
    "belly_box.width": SIZE,
    "belly_box.height": _b(1e-3, 10.0, "m"),
    "random_step_field.seed": SEED,
    "random_step_field.x0": POSITION,
    "random_step_field.rows": _b(1, 200),
    "random_step_field.cols": _b(1, 200),
    "random_step_field.cell": _b(0.01, 10.0, "m"),
    "random_step_field.step": _b(1e-3, 10.0, "m"),
    "random_step_field.max_difference": _b(0.0, 100.0, "m"),
    "random_step_field.max_level": _b(0, 1000),
    "random_valley_field.seed": SEED,
    "random_valley_field.x0": POSITION,
    "random_valley_field.rows": _b(1, 200),
    "random_valley_field.cols": _b(1, 200),
    "random_valley_field.cell": _b(0.01, 10.0, "m"),
    "random_valley_field.unit": _b(1e-3, 10.0, "m"),
    "random_valley_field.max_level": _b(1, 1000),
    "random_valley_field.valley_probability": _b(0.0, 1.0),
    "random_valley_field.post_probability": _b(0.0, 1.0),
    "random_belly_obstacles.seed": SEED,
    "random_belly_obstacles.link_length": _b(0.005, 2.0, "m"),
    "random_belly_obstacles.first_joint": _b(1, 79),
    "random_belly_obstacles.last_joint": _b(1, 79),
    "random_belly_obstacles.two_probability": _b(0.0, 1.0),
    "random_belly_obstacles.min_height": _b(1e-3, 10.0, "m"),
    "random_belly_obstacles.max_height": _b(1e-3, 10.0, "m"),
    "random_belly_obstacles.min_length": _b(1e-3, 10.0, "m"),
    "random_belly_obstacles.max_length": _b(1e-3, 10.0, "m"),
    "random_belly_obstacles.width": SIZE,
    "belly_boxes.joints": _b(1, 79, max_items=20),
    "belly_boxes.height": SIZE,
    "belly_boxes.length": SIZE,
    "belly_boxes.width": SIZE,
    "belly_boxes.link_length": _b(0.005, 2.0, "m"),
    "random_double_belly.seed": SEED,
    "random_double_belly.link_length": _b(0.005, 2.0, "m"),
    "random_double_belly.front_joints": _b(1, 79, max_items=2),
    "random_double_belly.rear_joints": _b(1, 79, max_items=2),
    "random_double_belly.min_height": _b(1e-3, 10.0, "m"),
    "random_double_belly.max_height": _b(1e-3, 10.0, "m"),
    "random_double_belly.min_length": _b(1e-3, 10.0, "m"),
    "random_double_belly.max_length": _b(1e-3, 10.0, "m"),
    "random_double_belly.width": SIZE,
    # [autonomy] (drivers.settings.AutonomySettings and its nested tables)
    "AutonomySettings.knowledge": Bound(choices=("onboard", "oracle", "blind")),
    "AutonomySettings.method": Bound(choices=METHODS),
    "AutonomySettings.time_limit": _b(0.1, 3600.0, "s"),
    "AutonomySettings.max_recoveries": _b(0, 100),
    "AutonomySettings.local_duration": _b(0.05, 3600.0, "s"),
    "AutonomySettings.settle_window": _b(0.05, 60.0, "s"),
    "AutonomySettings.settle_tolerance": _b(1e-5, 1.0, "m"),
    "AutonomySettings.blank_after_resume": _b(0.0, 600.0, "s"),
    "AutonomySettings.clear_margin": _b(-100.0, 100.0, "m"),
    "AutonomySettings.max_rightings": _b(0, 100),
    "AutonomySettings.tip_hold": _b(0.01, 60.0, "s"),
    "AutonomySettings.goal_x": POSITION,
    "AutonomySettings.wheel_contact_tolerance": _b(1e-4, 0.2, "m"),
    "AutonomySettings.belly_contact_force": _b(1e-3, 1e4, "N"),
    "AutonomySettings.calibration_time": _b(0.0, 60.0, "s"),
    "AutonomySettings.goal_allowance": _b(0.0, 2.0),
    "RightingSettings.curvature": _b(0.01, 20.0, "1/m"),
    "RightingSettings.bend_time": _b(0.05, 60.0, "s"),
    "RightingSettings.roll_rate": _b(0.01, 10.0, "rad/s"),
    "RightingSettings.max_lead": _b(0.01, math.pi, "rad"),
    "RightingSettings.upright_tolerance": _b(1e-3, 1.5, "rad"),
    "RightingSettings.settle_time": _b(0.05, 60.0, "s"),
    "RightingSettings.attempts": _b(1, 20),
    "RightingSettings.timeout": _b(0.1, 600.0, "s"),
    "StuckRule.window": _b(0.05, 600.0, "s"),
    "StuckRule.progress_ratio": _b(1e-3, 0.999),
    "StuckRule.belly_force": _b(1e-3, 1e4, "N"),
    "StuckRule.saturation_level": _b(1e-3, 1.0),
    "StuckRule.saturation_fraction": _b(1e-3, 1.0),
    "StuckRule.max_roll": _b(1e-3, math.pi, "rad"),
    "StuckRule.belly_share": _b(1e-3, 1.0),
    "StuckRule.share_window": _b(0.05, 600.0, "s"),
    "StuckRule.slip_ratio": _b(0.0, 100.0),
    "StuckRule.fit_residual": _b(1e-3, 1e6),
    "StuckRule.contact_dwell": _b(0.0, 10.0, "m"),
    "PlannerSettings.spans": _b(3, 40, max_items=20),
    "PlannerSettings.heights": _b(1e-3, 2.0, "m", max_items=20),
    "PlannerSettings.min_clearance": _b(1e-4, 2.0, "m"),
    "PlannerSettings.max_candidates": _b(1, 1000),
    "PlannerSettings.min_support_margin": _b(-1.0, 1.0, "m"),
    "PlannerSettings.end_wheel_reach": _b(0.0, 1.0, "m"),
    "PlannerSettings.max_multi_candidates": _b(0, 1000),
    "PlannerSettings.durations": _b(0.5, 600.0, "s", max_items=10),
    "OperatorSettings.speed": _b(1e-4, 2.0, "m/s"),
    "OperatorSettings.lookahead": _b(1e-3, 10.0, "m"),
    "OperatorSettings.clearance": _b(0.0, 1.0, "m"),
    "OperatorSettings.slope": _b(1e-3, 100.0),
    "OperatorSettings.plateau": _b(0.0, 10.0, "m"),
    "OperatorSettings.track": _b(1e-3, 5.0, "m"),
    "OperatorSettings.max_curvature_fraction": _b(1e-3, 1.0),
    "OperatorSettings.resolution": _b(1e-4, 1.0, "m"),
    "OperatorSettings.lane": _b(-10.0, 10.0, "m"),
    "OperatorSettings.lane_range": _b(0.0, 10.0, "m"),
    "OperatorSettings.weave_amplitude": _b(0.0, 1.0, "m"),
    "OperatorSettings.weave_wavelength": _b(0.05, 10.0, "m"),
    "OperatorSettings.slow_force_angle": _b(0.0, 1.5, "rad"),
    "OperatorSettings.min_speed_fraction": _b(0.01, 1.0),
    "OperatorSettings.roll_compensation": _b(0.0, 2.0),
    "OperatorSettings.lane_height_weight": _b(0.0, 100.0),
    "OperatorSettings.horizon": _b(0.05, 20.0, "m"),
    "OperatorSettings.behind": _b(0.0, 10.0, "m"),
    "OperatorSettings.replan_interval": _b(0.01, 60.0, "s"),
    "OperatorSettings.lane_hysteresis": _b(0.01, 1.0),
    "OperatorSettings.lane_tolerance": _b(0.0, 1.0, "m"),
    "OperatorSettings.pitch_delay_links": _b(0.0, 10.0, "links"),
    "OperatorSettings.stop_distance": _b(0.0, 5.0, "m"),
    "OperatorSettings.slow_distance": _b(1e-3, 10.0, "m"),
    "OperatorSettings.unknown_speed_fraction": _b(0.0, 1.0),
    "OperatorSettings.scan_timeout": _b(0.01, 60.0, "s"),
}

MAX_PRISMS = 4000
"""Most step-field prisms (``rows × cols``); each is a MuJoCo geom."""
MAX_ESTIMATE_S = 1800.0
"""Longest estimated computing time of one run or preview [s] a loader accepts."""
PHYSICS_STEP_S = 70e-6
"""Measured cost of one physics step of the 9-wheel twin (≈ 70 µs flat, 84 µs on a
step field; 284 µs with 20 wheels: roughly quadratic in the wheels)."""
CONTROL_STEP_S = 1e-3
"""Cost of one control period (controller, logging) of a 9-joint deforming part [s]."""


def estimate_sim_seconds(
    n_wheels: int, sim_seconds: float, timestep: float, period: float
) -> float:
    """Computing time of a twin run [s]: physics steps plus control periods."""
    scale = (n_wheels / 9.0) ** 2
    return (sim_seconds / timestep) * PHYSICS_STEP_S * scale + (
        sim_seconds / period
    ) * CONTROL_STEP_S * scale


def estimate_preview_seconds(n_c: int, duration: float, period: float) -> float:
    """Computing time of a kinematic preview [s]: one local-control step per period."""
    return (duration / period) * CONTROL_STEP_S * (n_c / 9.0) ** 2


def check_estimate(what: str, seconds: float, hint: str) -> None:
    """Refuse a run whose estimate exceeds :data:`MAX_ESTIMATE_S`."""
    if seconds > MAX_ESTIMATE_S:
        raise ConfigError(
            f"{what} would take about {seconds / 60:.0f} min of computing "
            f"(bound {MAX_ESTIMATE_S / 60:.0f} min): {hint}"
        )


def add_bounds(bounds: dict[str, Bound]) -> None:
    """Register the bounds of a layer's own settings (``"Class.field"`` keys).

    Layers below ``config`` cannot be imported here (that would point upward), so
    a settings module that the TOML reader reads declares its ranges with this.
    """
    for key in bounds:
        if key in BOUNDS and BOUNDS[key] != bounds[key]:
            raise ValueError(f"bound {key} declared twice with different ranges")
    BOUNDS.update(bounds)
