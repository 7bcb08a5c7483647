"""The belief of one period and the protocol of the sources that produce it."""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from snakeshape.estimation.loads import LoadEstimate
from snakeshape.estimation.pose import PoseEstimate
from snakeshape.interface import Reading
from snakeshape.kinematics.robot import BodyPose, RobotParams, forward_kinematics
from snakeshape.mapping.heightmap import HeightMap

KNOWLEDGE_MODES = ("onboard", "oracle", "blind")
"""``onboard``: sensed map + estimated pose (the default); ``oracle``: the twin's exact
terrain and pose (an upper bound, labelled so in every result); ``blind``: no range
sensor, flat ground assumed, estimated pose (the floor)."""


class Belief(NamedTuple):
    """What the robot knows after one reading: made once per period, read by every decision.

    Attributes:
        pose: the head's pose estimate.
        body: forward kinematics of the measured joint angles (clipped to the limits)
            placed at that pose.
        ground: the height map the robot has.
        mode: the knowledge mode that produced it (``KNOWLEDGE_MODES``).
        scan_age: seconds since a range scan last reached the map (0 where the map
            does not come from the range sensor: oracle, blind).
        loads: the contact loads estimated from the servos' torques
            (:mod:`snakeshape.estimation.loads`) for a robot without belly sensors;
            None with them (the reading's belly forces are measured) or when the
            source does not estimate them.
    """

    pose: PoseEstimate
    body: BodyPose
    ground: HeightMap
    mode: str
    scan_age: float = 0.0
    loads: LoadEstimate | None = None

    def shifted(self, d: np.ndarray) -> Belief:
        """The same belief with the head, and so the body, moved by ``d`` (3,) [m]."""
        pose = self.pose._replace(position=self.pose.position + d)
        return self._replace(pose=pose, body=shift_body(self.body, d))

    def belly_forces(self, reading: Reading) -> np.ndarray | None:
        """The force under each link: measured (belly sensors), else estimated, else None."""
        if reading.belly_forces is not None:
            return reading.belly_forces
        return None if self.loads is None else self.loads.belly


@runtime_checkable
class KnowledgeSource(Protocol):
    """Turns each period's reading into a :class:`Belief`."""

    mode: str

    def start(self, reading: Reading) -> Belief:
        """The belief at the start (before the first period)."""
        ...

    def update(self, k: int, reading: Reading) -> Belief:
        """The belief after period ``k - 1`` (``reading`` at time ``k * period``)."""
        ...

    def summary(self) -> dict[str, object]:
        """JSON-able figures of the source (e.g. its cost per period) for ``metrics.json``."""
        ...


def shift_body(body: BodyPose, d: np.ndarray) -> BodyPose:
    """``body`` translated by ``d`` (3,) [m]: FK moves with the head point, so a moved
    head needs no new FK."""
    return body._replace(points=body.points + d, wheel_centres=body.wheel_centres + d)


def place_body(robot: RobotParams, reading: Reading, pose: PoseEstimate) -> BodyPose:
    """FK of the measured joint angles, clipped to the limits, at the estimated head pose."""
    lim = robot.joint_limits
    psi = np.clip(reading.joint_angles, -lim, lim)
    return forward_kinematics(robot, psi, pose.position, pose.rotation)
