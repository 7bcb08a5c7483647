"""Contact loads in every belief: a knowledge source wrapped with the load estimate."""

from __future__ import annotations

import time

import numpy as np

from snakeshape.estimation.loads import LoadEstimator, LoadSettings
from snakeshape.interface import Reading
from snakeshape.kinematics.robot import RobotParams
from snakeshape.knowledge.belief import Belief, KnowledgeSource


class WithLoads:
    """``source``'s beliefs with :class:`~snakeshape.estimation.loads.LoadEstimate` added.

    The loads are estimated from the joint servos' present currents
    (× ``joint_torque_constant``), the wheel motors' torques, the believed body
    (measured angles at the estimated attitude) and the belief's height map, on every
    robot: the stuck detector's high-centring test reads them; where belly sensors
    measure the forces under the links, those locate the stuck points
    (:meth:`~snakeshape.knowledge.Belief.belly_forces` prefers them).

    Args:
        source: the knowledge source (onboard, blind, oracle).
        robot: robot parameters.
        joint_torque_constant: the joint servos' torque per ampere [N·m/A].
        settings: the body's masses and the noise model.
    """

    def __init__(
        self,
        source: KnowledgeSource,
        robot: RobotParams,
        joint_torque_constant: float,
        settings: LoadSettings | None = None,
    ):
        self.source = source
        self.mode = source.mode
        self.estimator = LoadEstimator(robot, settings)
        self.kt = float(joint_torque_constant)
        self._tau = np.zeros(robot.n_joints)
        self._cost = 0.0
        self._n = 0

    def _with_loads(self, b: Belief, reading: Reading) -> Belief:
        t0 = time.perf_counter()
        np.multiply(reading.joint_currents, self.kt, out=self._tau)
        loads = self.estimator.estimate(b.body, self._tau, reading.wheel_torques, b.ground)
        self._cost += time.perf_counter() - t0
        self._n += 1
        return b._replace(loads=loads)

    def start(self, reading: Reading) -> Belief:
        return self._with_loads(self.source.start(reading), reading)

    def update(self, k: int, reading: Reading) -> Belief:
        return self._with_loads(self.source.update(k, reading), reading)

    def summary(self) -> dict[str, object]:
        out = dict(self.source.summary())
        if self._n:
            out["loads_ms_per_period"] = round(1e3 * self._cost / self._n, 3)
        return out

    def __getattr__(self, name: str) -> object:
        # the wrapped source's other attributes (its map, its estimator) stay reachable
        if name == "source":
            raise AttributeError(name)
        return getattr(self.source, name)
