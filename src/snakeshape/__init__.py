"""snakeshape: shape-based control of articulated wheeled snake robots.

Shape shift control along backbone curves (paper Eq. 1-5), local body shape control
with a null-space evaluation function (Eq. 6-23), curve reconstruction (Eq. 17), the
kinematic preview, and (in :mod:`snakeshape.sim`) a MuJoCo digital twin.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the types of the lazy exports, for type checkers and IDEs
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

#: Public name → the module that defines it. Imported on first use (PEP 562), so
#: ``import snakeshape.kinematics`` loads the kinematics layer and nothing above it.
_EXPORTS = {
    "Cause": "snakeshape.results",
    "Command": "snakeshape.control.controller",
    "ConfigError": "snakeshape.errors",
    "Constant": "snakeshape.kinematics.curve",
    "CurvatureTrack": "snakeshape.kinematics.track",
    "Curve": "snakeshape.kinematics.curve",
    "DeformingPart": "snakeshape.kinematics.deforming",
    "Driver": "snakeshape.loop",
    "EvaluationWeights": "snakeshape.control.evaluation",
    "EventKind": "snakeshape.results",
    "FunctionPiece": "snakeshape.kinematics.curve",
    "GroundTruth": "snakeshape.interface",
    "HeadCommand": "snakeshape.loop",
    "Helix": "snakeshape.kinematics.curve",
    "LocalController": "snakeshape.control.local_control",
    "LocalSettings": "snakeshape.control.local_control",
    "Mode": "snakeshape.control.controller",
    "Observer": "snakeshape.loop",
    "Outcome": "snakeshape.results",
    "Reading": "snakeshape.interface",
    "RobotInterface": "snakeshape.interface",
    "RobotParams": "snakeshape.kinematics.robot",
    "RunMetrics": "snakeshape.results",
    "ShapeShift": "snakeshape.control.shape_shift",
    "SimulationError": "snakeshape.errors",
    "SnakeController": "snakeshape.control.controller",
    "SnakeshapeError": "snakeshape.errors",
    "arc": "snakeshape.kinematics.curve",
    "evaluate": "snakeshape.control.evaluation",
    "fit_error": "snakeshape.kinematics.fit",
    "forward_kinematics": "snakeshape.kinematics.robot",
    "joint_angles": "snakeshape.control.shape_shift",
    "part_state": "snakeshape.kinematics.deforming",
    "preset_robot": "snakeshape.kinematics.robot",
    "preview": "snakeshape.autonomy.preview",
    "reconstruct_track": "snakeshape.kinematics.reconstruct",
    "run_loop": "snakeshape.loop",
    "straight": "snakeshape.kinematics.curve",
    "validate_command": "snakeshape.interface",
    "wheel_speed_factors": "snakeshape.control.shape_shift",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'snakeshape' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = "0.16.0"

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
