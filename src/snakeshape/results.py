"""Typed results of a run, shared by scripted and field runs, with one JSON form.

:class:`RunMetrics` is what ``metrics.json`` holds (``to_json``) and what a study
trial stores; callers branch on its enums (:class:`Outcome`, :class:`Cause`,
:class:`EventKind`), never on the text of a message. ``from_json`` reads it back.
"""

from __future__ import annotations

import dataclasses
import enum
from dataclasses import dataclass, field
from typing import Any

from snakeshape.errors import SnakeshapeError
from snakeshape.io import from_plain_float, to_plain


class Outcome(enum.StrEnum):
    """How a run ended."""

    SUCCEEDED = "succeeded"  # a scripted run met its success criteria
    CROSSED = "crossed"  # a field run got its tail past the field
    FAILED = "failed"
    ERROR = "error"  # the run stopped on an error or an interrupt


class Cause(enum.StrEnum):
    """Why a run failed (the paper's Fig. 12 cases and the others seen in the twin)."""

    TWO_STUCK_POINTS = "two stuck points"
    NEW_STUCK_TRAILING = "new stuck point in the trailing part"
    TIPPED_OVER = "tipped over"
    TIME_LIMIT = "stuck at the time limit"
    RECOVERIES_EXHAUSTED = "recoveries exhausted"
    NO_PROGRESS = "too little progress"
    NOT_CLEARED = "tail did not pass the obstacle"
    BELIEVED_CROSSED = "stopped short: the pose estimate believed the tail had crossed"
    SIMULATION_ERROR = "simulation error"
    HARDWARE_FAULT = "hardware fault"
    INTERRUPTED = "interrupted"
    RUN_ERROR = "run error"  # any other failure (e.g. a log that could not be written)


class EventKind(enum.StrEnum):
    """What happened at an event of a run."""

    STUCK = "stuck"
    RECOVER = "recover"
    RESUME = "resume"
    NO_PLAN = "no feasible plan"
    TIPPED = "tipped over"
    RIGHTING = "righting"
    RIGHTED = "righted"
    CROSSED = "crossed"


def describe_error(exc: BaseException) -> tuple[str, Cause]:
    """The text and the cause a run records for the exception that ended it."""
    from snakeshape.errors import SimulationError

    if isinstance(exc, KeyboardInterrupt):  # Ctrl-C, or SIGTERM (signals.Terminated)
        return (str(exc) or "interrupted"), Cause.INTERRUPTED
    if type(exc).__name__ in ("HardwareFault", "BusError"):  # snakeshape.hardware
        return f"{type(exc).__name__}: {exc}", Cause.HARDWARE_FAULT
    cause = Cause.SIMULATION_ERROR if isinstance(exc, SimulationError) else Cause.RUN_ERROR
    return f"{type(exc).__name__}: {exc}", cause


@dataclass(frozen=True)
class Event:
    """One event: time [s], kind, and a short human-readable detail."""

    t: float
    kind: EventKind
    detail: str = ""

    @property
    def what(self) -> str:
        return f"{self.kind.value} {self.detail}".strip()


@dataclass(frozen=True)
class PhaseMetrics:
    """One phase (scripted) or one stretch of one mode (field)."""

    name: str
    mode: str
    start_s: float
    end_s: float
    progress_m: float  # head travel along its driven path
    com_progress_m: float | None  # centre-of-mass travel (ground truth; None on hardware)
    commanded_m: float
    stuck: bool

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def progress_ratio(self) -> float | None:
        return self.progress_m / self.commanded_m if self.commanded_m > 0 else None


@dataclass(frozen=True)
class StuckPointRecord:
    front_wheel: int
    rear_wheel: int
    force_N: float


@dataclass(frozen=True)
class EpisodeRecord:
    """A stuck event and what the supervisor did about it."""

    t: float
    points: tuple[StuckPointRecord, ...]
    progress_ratio: float
    plan: str | None  # the plan executed, described; None when none was


@dataclass(frozen=True)
class LocalMetrics:
    """Local body shape control over the run (the paper's Fig. 9 quantities)."""

    max_position_error_m: float
    max_position_error_after_1s_m: float | None
    max_orientation_error_rad: float
    d_c_initial_m: float
    d_c_final_m: float
    v2_max: float


@dataclass(frozen=True)
class RunMetrics:
    """Everything a run reports; ``metrics.json`` is :meth:`to_json`."""

    scenario: str
    kind: str  # "scripted" | "field" | "console"
    outcome: Outcome
    success: bool
    failure_cause: Cause | None
    method: str | None
    seed: int | None
    sim_seconds: float
    wall_seconds: float
    time_s: float = 0.0  # time the loop ran (from its step count) [s]
    phases: tuple[PhaseMetrics, ...] = ()
    events: tuple[Event, ...] = ()
    episodes: tuple[EpisodeRecord, ...] = ()
    local: LocalMetrics | None = None
    head_distance_m: float = 0.0
    commanded_m: float = 0.0
    max_joint_ratio: float = 0.0
    max_joint_ratio_measured: float = 0.0
    # from the log's belly columns: the reading's, or the twin's ground truth on a robot
    # without belly sensors (an evaluation label); None without either (hardware)
    belly_contact_force_before_N: float | None = None
    belly_contact_force_after_N: float | None = None
    obstacle_force_before_N: float | None = None
    obstacle_force_after_N: float | None = None
    robot_weight_N: float | None = None
    tail_x_final_m: float | None = None
    tail_x_source: str | None = None  # "ground truth" (the twin) or "estimate" (hardware)
    goal_x_m: float | None = None
    tail_cleared_obstacle: bool | None = None
    roll_max_deg: float | None = None
    rate_limited_periods: int = 0
    error: str | None = None
    video: str | None = None
    video_error: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def stuck_events(self) -> int:
        return sum(1 for e in self.events if e.kind == EventKind.STUCK)

    @property
    def recoveries(self) -> int:
        return sum(1 for e in self.events if e.kind == EventKind.RECOVER)

    @property
    def real_time_factor(self) -> float:
        return self.sim_seconds / max(self.wall_seconds, 1e-9)

    def to_json(self) -> dict[str, Any]:
        """The documented JSON form (README, "metrics.json"); NaN is ``null``.

        ``extra`` entries are added at the top level; one that would shadow a field or a
        derived key is refused (:class:`~snakeshape.errors.SnakeshapeError`).
        """
        d: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name not in _NESTED:
                d[f.name] = to_plain(getattr(self, f.name))
        d["recovered"] = self.success  # the name of the 0.1 metrics
        d["crossed"] = self.outcome == Outcome.CROSSED
        d["stuck_events"] = self.stuck_events
        d["recoveries"] = self.recoveries
        d["real_time_factor"] = self.real_time_factor
        d["phases"] = [
            to_plain({**to_plain(p, False), "duration_s": p.duration_s,
                      "progress_ratio": p.progress_ratio})
            for p in self.phases
        ]  # fmt: skip
        d["events"] = [{"t": e.t, "kind": e.kind.value, "what": e.what} for e in self.events]
        d["episodes"] = [to_plain(e) for e in self.episodes]
        local = to_plain(self.local) if self.local is not None else {}
        for k in _LOCAL_KEYS:
            d[k] = local.get(k)
        clash = sorted(set(self.extra) & set(d))
        if clash:
            raise SnakeshapeError(f"RunMetrics.extra may not shadow the keys {clash}")
        d.update(to_plain(self.extra))
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> RunMetrics:
        """Read back :meth:`to_json` (unknown keys go to ``extra``).

        Raises :class:`~snakeshape.errors.SnakeshapeError` naming a missing or
        malformed key.
        """
        try:
            return cls._from_json(d)
        except (KeyError, TypeError, ValueError) as exc:
            raise SnakeshapeError(f"not a metrics.json of this version: {exc!r}") from None

    @classmethod
    def _from_json(cls, d: dict[str, Any]) -> RunMetrics:
        names = {f.name for f in dataclasses.fields(cls)}
        kw: dict[str, Any] = {}
        extra: dict[str, Any] = {}
        for k, v in d.items():
            if k in _DERIVED or k in _LOCAL_KEYS:
                continue
            if k in names:
                kw[k] = v
            else:
                extra[k] = v
        kw["outcome"] = Outcome(kw["outcome"])
        kw["failure_cause"] = Cause(kw["failure_cause"]) if kw.get("failure_cause") else None
        for k in ("sim_seconds", "wall_seconds", "time_s"):
            if k in kw:
                kw[k] = from_plain_float(kw[k])
        kw["phases"] = tuple(
            PhaseMetrics(
                p["name"],
                p["mode"],
                from_plain_float(p["start_s"]),
                from_plain_float(p["end_s"]),
                from_plain_float(p["progress_m"]),
                None if p["com_progress_m"] is None else from_plain_float(p["com_progress_m"]),
                from_plain_float(p["commanded_m"]),
                bool(p["stuck"]),
            )
            for p in kw.get("phases", ())
        )
        kw["events"] = tuple(
            Event(float(e["t"]), EventKind(e["kind"]), e["what"][len(e["kind"]) :].strip())
            for e in kw.get("events", ())
        )
        kw["episodes"] = tuple(
            EpisodeRecord(
                float(e["t"]),
                tuple(StuckPointRecord(**p) for p in e["points"]),
                from_plain_float(e["progress_ratio"]),
                e["plan"],
            )
            for e in kw.get("episodes", ())
        )
        if d.get("max_position_error_m") is not None:
            kw["local"] = LocalMetrics(**{k: d[k] for k in _LOCAL_KEYS})
        kw["extra"] = {**kw.get("extra", {}), **extra}
        return cls(**kw)


_NESTED = ("phases", "events", "episodes", "local", "extra")
_DERIVED = ("recovered", "crossed", "stuck_events", "recoveries", "real_time_factor")
_LOCAL_KEYS = tuple(f.name for f in dataclasses.fields(LocalMetrics))


def environment() -> dict[str, Any]:
    """What a run's figures depend on beyond its inputs: the control backend and versions."""
    import importlib.metadata as md

    from snakeshape.control import kernels

    def version(name: str) -> str | None:
        try:
            return md.version(name)
        except md.PackageNotFoundError:
            return None

    return {
        "control_backend": "numba" if kernels.AVAILABLE else "numpy",
        "numpy": version("numpy"),
        "mujoco": version("mujoco"),
        "numba": version("numba"),
        "snakeshape": version("snakeshape"),
    }
