"""Settings of the field supervisor (TOML table ``[autonomy]``) and its methods."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from snakeshape.autonomy.planner import PlannerSettings
from snakeshape.autonomy.righting import RightingSettings
from snakeshape.autonomy.stuck import StuckRule
from snakeshape.config.reader import read_dataclass
from snakeshape.config.specs import local_settings_from_table  # noqa: F401  (registers [local])
from snakeshape.drivers.operator import OperatorSettings
from snakeshape.errors import SnakeshapeError, require_positive
from snakeshape.knowledge.belief import KNOWLEDGE_MODES

METHODS = ("shape-shift", "paper", "auto")
"""The methods a study compares by default."""
ALL_METHODS = (*METHODS, "auto-single")
"""Every method: ``auto-single`` is the automatic planner with one deforming part only
(no plans of several parts), for comparison."""
FIELD_RIGHTING = RightingSettings(attempts=6, timeout=60.0)
"""Righting on a field: more attempts than on flat ground (lying across prisms, an
attempt can end still rolled)."""


@dataclass(frozen=True)
class AutonomySettings:
    """How the supervisor runs a field (TOML table ``[autonomy]``).

    Attributes (beyond the method, limits and nested tables):
        self_righting: run :class:`~snakeshape.autonomy.righting.RightingMotion` when
            tipped (every method), then resume; False ends the run tipped over.
        max_rightings: righting motions per run.
        tip_hold: the body-wide roll must stay beyond ``rule.max_roll`` this long [s]
            to count as tipped over.
        goal_x: the mission: the x the tail must pass [m]; None: the field's far edge plus
            ``clear_margin`` (given to the robot as its mission when the run is assembled).
        knowledge: what the robot knows: ``onboard`` (sensed map and estimated pose),
            ``oracle`` (the twin's exact terrain and pose: an upper bound) or ``blind``
            (no range sensor: flat ground assumed, estimated pose).
        wheel_contact_tolerance: a wheel counts as in contact when its lowest point
            (FK from the joint angles, head IMU and head position) is less than this
            above the terrain map [m].
        belly_contact_force: a link counts as in contact above this underside force [N].
        goal_allowance: the robot drives on until its believed tail is past the goal by
            this fraction of the distance it believes it drove, plus twice the pose
            estimate's σ along x (wheel odometry over-reads when wheels slip; a robot that
            stops where it believes the goal is stops short) [-].
        calibration_time: the robot stands still this long at the start, so the pose
            estimator learns the gyro's bias (a gyro is calibrated at rest) [s]; 0: none.
        hold_position_in_local: local body shape control holds the leading part (the
            head stays by the controller's design), so the pose estimate's position is
            held while it runs; wheel odometry would count the trailing part's rolling
            and the spinning of wheels on a high-centred body as travel.
        local_duration: the longest local body shape control phase [s] (the paper
            switches back at about 15 s, with T = 10 s).
        end_local_when_settled: with an automatic method (``auto``, ``auto-single``),
            local control ends earlier once the motion is over: after the target
            trajectory's duration T, as soon as every part's distance to its target
            d_c (from the measured joint angles) has changed by less than
            ``settle_tolerance`` over ``settle_window``. The paper's setting keeps its
            fixed ``local_duration``.
        settle_window: see ``end_local_when_settled`` [s].
        settle_tolerance: see ``end_local_when_settled`` [m].
        undo_travel_when_stuck: a stuck report says the body did not move over the
            readings it rests on (the detector's window): the travel wheel odometry
            counted then was the wheels' spin, and the pose estimate is put back
            (knowledge sources that can: the onboard one). Spinning wheels that agree
            with each other pass the odometry's own slip test.
    """

    method: str = "auto"
    knowledge: str = "onboard"
    time_limit: float = 150.0
    max_recoveries: int = 4
    local_duration: float = 15.0
    blank_after_resume: float = 2.0
    clear_margin: float = 0.05
    self_righting: bool = True
    max_rightings: int = 3
    tip_hold: float = 0.5
    goal_x: float | None = None
    wheel_contact_tolerance: float = 0.012
    belly_contact_force: float = 0.5
    calibration_time: float = 2.0
    goal_allowance: float = 0.1
    hold_position_in_local: bool = True
    end_local_when_settled: bool = True
    undo_travel_when_stuck: bool = True
    settle_window: float = 0.5
    settle_tolerance: float = 0.002
    rule: StuckRule = field(default_factory=StuckRule)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    operator: OperatorSettings = field(default_factory=OperatorSettings)
    righting: RightingSettings = field(default_factory=lambda: FIELD_RIGHTING)

    def __post_init__(self) -> None:
        check_method(self.method)
        check_knowledge(self.knowledge)
        require_positive("time_limit", self.time_limit)
        require_positive("local_duration", self.local_duration)
        require_positive("settle_window", self.settle_window)
        require_positive("settle_tolerance", self.settle_tolerance)
        if self.max_recoveries < 0:
            raise SnakeshapeError(f"max_recoveries must be ≥ 0, got {self.max_recoveries}")
        if self.max_rightings < 0:
            raise SnakeshapeError(f"max_rightings must be ≥ 0, got {self.max_rightings}")
        require_positive("tip_hold", self.tip_hold)
        require_positive("wheel_contact_tolerance", self.wheel_contact_tolerance)
        require_positive("belly_contact_force", self.belly_contact_force)


def check_knowledge(mode: str) -> str:
    if mode not in KNOWLEDGE_MODES:
        raise SnakeshapeError(
            f"unknown knowledge mode {mode!r}; known modes: {list(KNOWLEDGE_MODES)}"
        )
    return mode


def check_method(method: str) -> str:
    if method not in ALL_METHODS:
        raise SnakeshapeError(f"unknown method {method!r}; known methods: {list(ALL_METHODS)}")
    return method


def autonomy_settings_from_table(table: Any, where: str = "autonomy") -> AutonomySettings:
    """``[autonomy]`` with its ``[autonomy.rule]``, ``.operator``, ``.planner``,
    ``.planner.local`` and ``.righting`` tables, every key type- and range-checked
    (ConfigError naming it)."""
    return read_dataclass(AutonomySettings, table, where)
