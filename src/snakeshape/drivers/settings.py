"""Settings of the field supervisor (TOML table ``[autonomy]``) and its methods."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from snakeshape.autonomy.planner import PlannerSettings
from snakeshape.autonomy.stuck import StuckRule
from snakeshape.config.reader import read_dataclass
from snakeshape.config.specs import local_settings_from_table  # noqa: F401  (registers [local])
from snakeshape.drivers.operator import OperatorSettings
from snakeshape.errors import SnakeshapeError, require_positive

METHODS = ("shape-shift", "paper", "auto")


@dataclass(frozen=True)
class AutonomySettings:
    """How the supervisor runs a field (TOML table ``[autonomy]``)."""

    method: str = "auto"
    time_limit: float = 150.0
    max_recoveries: int = 4
    local_duration: float = 15.0
    blank_after_resume: float = 2.0
    clear_margin: float = 0.05
    rule: StuckRule = field(default_factory=StuckRule)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    operator: OperatorSettings = field(default_factory=OperatorSettings)

    def __post_init__(self) -> None:
        check_method(self.method)
        require_positive("time_limit", self.time_limit)
        require_positive("local_duration", self.local_duration)
        if self.max_recoveries < 0:
            raise SnakeshapeError(f"max_recoveries must be ≥ 0, got {self.max_recoveries}")


def check_method(method: str) -> str:
    if method not in METHODS:
        raise SnakeshapeError(f"unknown method {method!r}; known methods: {list(METHODS)}")
    return method


def autonomy_settings_from_table(table: Any, where: str = "autonomy") -> AutonomySettings:
    """``[autonomy]`` with its ``[autonomy.rule]``, ``.operator``, ``.planner`` and
    ``.planner.local`` tables, every key type- and range-checked (ConfigError naming it)."""
    return read_dataclass(AutonomySettings, table, where)
