"""The one closed loop: robot ↔ controller, steered by a driver, watched by observers.

Every run goes through :func:`run_loop`, whatever steers it (scripted phases, the
field supervisor, a person at the console) and whatever the robot is (the MuJoCo
twin, hardware, a kinematic stand-in). One period::

    head = driver.decide(k, t, reading, controller)   # may switch the controller's mode
    cmd  = controller.step(reading.joint_angles, *head)
    robot.send(cmd.joint_targets, cmd.wheel_speeds); robot.advance()
    reading = robot.read()
    for o in observers: o.record(k + 1, reading, cmd, head, driver)

Every command is checked (:func:`~snakeshape.interface.validate_command`: finite,
within the joint limits) before it reaches any robot, the twin included.
The loop and the drivers use only :class:`~snakeshape.interface.RobotInterface`;
observers may also use :class:`~snakeshape.interface.GroundTruth` when the robot
provides it. Time is ``k * period`` (a step count), never a running sum.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from snakeshape.control.controller import Command, SnakeController
from snakeshape.interface import Reading, RobotInterface, validate_command
from snakeshape.results import describe_error


@dataclass(frozen=True)
class HeadCommand:
    """The operator's command for one period (shape shift; ignored in local mode).

    Attributes:
        v_c: head speed [m/s]; kappa_y, kappa_p: head curvature [1/m]; roll: rolling
            angle θ of Eq. 2 [rad].
    """

    v_c: float = 0.0
    kappa_y: float = 0.0
    kappa_p: float = 0.0
    roll: float = 0.0


HOLD = HeadCommand()


@dataclass(frozen=True)
class PhaseSpan:
    """Where a phase ran: its name, mode and first/last period index (end exclusive)."""

    name: str
    mode: str
    start_step: int
    end_step: int


@runtime_checkable
class Driver(Protocol):
    """Decides, once per period, what the robot does next.

    ``decide`` returns the head command for the period, or None to end the run; it
    may switch the controller (``start_local``, ``resume_shape_shift``). ``label``
    names the current phase or state (logged with every period).
    """

    @property
    def label(self) -> str: ...

    def start(self, reading: Reading, controller: SnakeController) -> None: ...

    def decide(
        self, k: int, t: float, reading: Reading, controller: SnakeController
    ) -> HeadCommand | None: ...


@runtime_checkable
class Observer(Protocol):
    """Sees every period after the robot moved; never changes the run."""

    def start(self, robot: RobotInterface, controller: SnakeController, reading: Reading) -> None:
        """Called once before the first period, with the first reading."""
        ...

    def record(
        self, k: int, reading: Reading, cmd: Command, head: HeadCommand, driver: Driver
    ) -> None:
        """Called after period ``k - 1`` with the reading at time ``k * period``."""
        ...

    def close(self, error: str | None) -> None:
        """Called once at the end, also after an error or an interrupt."""
        ...


@dataclass(frozen=True)
class LoopSummary:
    """How the loop ended: the number of periods run."""

    steps: int


def run_loop(
    robot: RobotInterface,
    controller: SnakeController,
    driver: Driver,
    observers: Sequence[Observer] = (),
    max_steps: int = 1_000_000,
) -> LoopSummary:
    """Run until the driver returns None or ``max_steps`` periods have passed.

    Errors and interrupts (Ctrl-C, SIGTERM turned into KeyboardInterrupt) close
    every observer with the error first, so logs, metrics and video keep what the
    run produced, then propagate.
    """
    period = robot.period
    k = 0
    error: str | None = None
    started: list[Observer] = []
    try:
        reading = robot.read()
        driver.start(reading, controller)
        for o in observers:
            o.start(robot, controller, reading)
            started.append(o)
        while k < max_steps:
            head = driver.decide(k, k * period, reading, controller)
            if head is None:
                break
            cmd = controller.step(
                reading.joint_angles, head.v_c, head.kappa_y, head.kappa_p, head.roll
            )
            # safety on every robot: nothing NaN, infinite, past a joint limit or past the
            # wheel speed limit goes out
            validate_command(robot.robot, cmd.joint_targets, cmd.wheel_speeds)
            robot.send(cmd.joint_targets, cmd.wheel_speeds)
            robot.advance()
            reading = robot.read()
            k += 1
            for o in observers:
                o.record(k, reading, cmd, head, driver)
    except BaseException as exc:
        error = describe_error(exc)[0]
        raise
    finally:
        _close_all(started, error)
    return LoopSummary(k)


def _close_all(observers: Sequence[Observer], error: str | None) -> None:
    """Close every observer even if one fails; then re-raise the first failure.

    During an error that is already propagating, a failure to close is only added
    to the others' error text (the original error stays the one raised).
    """
    first: BaseException | None = None
    for o in observers:
        try:
            o.close(error)
        except Exception as exc:  # e.g. the disk filled while writing the log
            if first is None:
                first = exc
            error = f"{error}; {type(exc).__name__}: {exc}" if error else str(exc)
    if first is not None and sys.exc_info()[1] is None:
        raise first
