"""snakeshape: shape-based control of articulated wheeled snake robots.

Shape shift control along backbone curves (paper Eq. 1-5), local body shape control
with a null-space evaluation function (Eq. 6-23), curve reconstruction (Eq. 17), the
kinematic preview, and (in :mod:`snakeshape.sim`) a MuJoCo digital twin.
"""

from snakeshape.autonomy.preview import preview
from snakeshape.control.controller import Command, Mode, SnakeController
from snakeshape.control.evaluation import EvaluationWeights, evaluate
from snakeshape.control.local_control import LocalController, LocalSettings
from snakeshape.control.shape_shift import ShapeShift, joint_angles, wheel_speed_factors
from snakeshape.errors import ConfigError, SimulationError, SnakeshapeError
from snakeshape.interface import GroundTruth, Reading, RobotInterface, validate_command
from snakeshape.kinematics.curve import Constant, Curve, FunctionPiece, Helix, arc, straight
from snakeshape.kinematics.deforming import DeformingPart, part_state
from snakeshape.kinematics.fit import fit_error
from snakeshape.kinematics.reconstruct import reconstruct_track
from snakeshape.kinematics.robot import RobotParams, forward_kinematics, preset_robot
from snakeshape.kinematics.track import CurvatureTrack
from snakeshape.loop import Driver, HeadCommand, Observer, run_loop
from snakeshape.results import Cause, EventKind, Outcome, RunMetrics

__version__ = "0.4.0"

__all__ = [
    "Cause",
    "Command",
    "ConfigError",
    "Constant",
    "CurvatureTrack",
    "Curve",
    "DeformingPart",
    "Driver",
    "EvaluationWeights",
    "EventKind",
    "FunctionPiece",
    "GroundTruth",
    "HeadCommand",
    "Helix",
    "LocalController",
    "LocalSettings",
    "Mode",
    "Observer",
    "Outcome",
    "Reading",
    "RobotInterface",
    "RobotParams",
    "RunMetrics",
    "ShapeShift",
    "SimulationError",
    "SnakeController",
    "SnakeshapeError",
    "arc",
    "evaluate",
    "fit_error",
    "forward_kinematics",
    "joint_angles",
    "part_state",
    "preset_robot",
    "preview",
    "reconstruct_track",
    "run_loop",
    "straight",
    "validate_command",
    "wheel_speed_factors",
]  # fmt: skip
