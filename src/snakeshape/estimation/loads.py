"""Where the body rests: contact loads estimated from servo torques (a virtual belly sensor).

A robot without belly sensors (the paper's) still measures every joint's torque
(servo current × torque constant), every wheel motor's torque, its joint angles
and, through the attitude estimate, the direction of gravity. Quasi-static
equilibrium of the chain links them to the forces the ground exerts on it:

* **Gravity model.** Link ``k`` (mass ``m_l``) has its centre of mass at its
  midpoint, wheel pair ``j`` (mass ``2 m_w``) at its axle (pair 0, the head's
  dummy, at the head point; pair ``j`` at pitch joint ``2j``; the tail pair at the
  tail point). The head link is the root, so joint ``i`` carries everything on its
  tail side (links ``i+1 .. 2n``). Its torque about its axis ``a_i`` at ``P_i``
  (yaw joints: link ``i``'s z; pitch joints: its y) balances the moments of the
  tail side's external forces:

  ``τ_i = - Σ_{tail side} ((p - P_i) × F) · a_i``,

  with ``F = -m g ẑ`` at each centre of mass, the wheel tractions
  ``F_j = (τ_j,l + τ_j,r) / r_w · t_j`` (measured motor torques, along the pair's
  rolling direction ``t_j``, at its ground point ``axle - r_w ẑ``), and unknown
  vertical support forces ``f_s ẑ`` at the wheel pairs' ground points and under
  each link (``belly_depth`` below its midpoint).
* **Whole-body equilibrium.** ``Σ f_s = W`` (the robot's weight) and the moments
  of all forces about the head point vanish (the two horizontal components).
* **Which supports can carry load.** A wheel pair lifted off the ground cannot:
  its lowest point is compared with the robot's height map where the map knows the
  ground, else with the lower convex hull of all wheel pairs' lowest points along
  the body (tolerance ``lift_tolerance``). With ``lift_per_wheel`` (an option, off
  by default) the lowest point of each of its two wheels (``±l_w`` along the axle)
  is compared with the map under that wheel, known clearances measured from their
  own lower hull along the body, else with the lower hull of the pairs' lower
  wheels; a pair with either wheel down may carry load. Every link's underside may
  carry load.
* **Solve.** Each row is scaled by its noise (``torque_sigma`` for joint torques,
  ``force_sigma`` for the equilibrium rows), a ridge row ``f_k / belly_prior`` per
  link prefers the wheels where both explain the torques, and the support forces
  solve a non-negative least-squares problem (:func:`~snakeshape.estimation.nnls.nnls`).

Without the lift test the problem is not identifiable: a load on link 9 and one on
the wheel pair at joint 8 next to it produce nearly the same joint torques; with
it, the measured shape (the sag of the body around a high-centre point) says
which wheels hang in the air, and the torques say how much the belly carries.
The **traction ratio** is how much of the grounded wheels' friction the motors
use: ``Σ |τ_j| / (μ r_w Σ f_j)``; near 1 the wheels slip (they push against
something that does not give), near 0 they roll freely or spin in the air.

Derivatives of the model are linear in the forces; ``tests/estimation/test_loads.py``
checks the joint torques against MuJoCo's for static poses. Equations and limits:
``docs/estimation.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from snakeshape.errors import check_number_fields
from snakeshape.estimation.nnls import nnls
from snakeshape.estimation.odometry import body_arc, lower_hull_heights
from snakeshape.kinematics.robot import BodyPose, RobotParams, wheel_ground_points
from snakeshape.mapping.heightmap import HeightMap

GRAVITY = 9.81

#: ``"LoadSettings.<field>": (lo, hi, unit)``: the allowed range of each setting.
LOAD_BOUNDS: dict[str, tuple[float, float, str]] = {
    "LoadSettings.link_mass": (1e-3, 100.0, "kg"),
    "LoadSettings.wheel_mass": (0.0, 100.0, "kg"),
    "LoadSettings.belly_depth": (0.0, 1.0, "m"),
    "LoadSettings.torque_sigma": (1e-4, 100.0, "N·m"),
    "LoadSettings.force_sigma": (1e-3, 1e4, "N"),
    "LoadSettings.lift_tolerance": (1e-4, 0.2, "m"),
    "LoadSettings.friction": (0.05, 5.0, ""),
    "LoadSettings.belly_prior": (0.1, 1e4, "N"),
}


@dataclass(frozen=True)
class LoadSettings:
    """The body's masses and the load estimate's noise model (TOML ``[loads]``).

    Attributes:
        link_mass: one link with its servo [kg] (the robot's weighed parts).
        wheel_mass: one wheel [kg].
        belly_depth: a link's underside below its joint line [m] (half its height).
        torque_sigma: joint torque error (servo current noise × K_t, friction,
            unmodelled dynamics) [N·m].
        force_sigma: error of the weight balance [N].
        lift_tolerance: a wheel pair more than this above the ground is lifted [m].
        friction: nominal wheel-ground friction coefficient (traction ratio).
        belly_prior: scale of the prior on each link's underside force [N]: where
            grounded wheels and links explain the torques equally well, the wheels
            carry the load (a ridge term ``(f_k / belly_prior)²`` per link).
        lift_per_wheel: the lift test per wheel (see module doc; off: under each
            pair's centre, as up to 0.12; measured in docs/stuck-detection.md, "0.13").
    """

    link_mass: float = 0.3
    wheel_mass: float = 0.05
    belly_depth: float = 0.035
    torque_sigma: float = 0.1
    force_sigma: float = 2.0
    lift_tolerance: float = 0.006
    friction: float = 1.0
    belly_prior: float = 10.0
    lift_per_wheel: bool = False

    def __post_init__(self) -> None:
        check_number_fields(self, LOAD_BOUNDS, "loads")


class LoadEstimate(NamedTuple):
    """The period's estimated ground forces on the body (vertical) [N].

    Attributes:
        belly: support force under each link (2n,).
        wheels: support force on each wheel pair (n+1,); pair 0 is the head's dummy.
        grounded: which wheel pairs may touch the ground (n+1,).
        traction_ratio: motor torque of the grounded active pairs over their friction
            limit (NaN when none carries load).
        residual: the weighted fit residual (about 1 per row when the model holds).
    """

    belly: np.ndarray
    wheels: np.ndarray
    grounded: np.ndarray
    traction_ratio: float
    residual: float

    @property
    def belly_load(self) -> float:
        """Total force under the links [N]."""
        return float(np.sum(self.belly))

    @property
    def belly_share(self) -> float:
        """The share of the supported weight the links' undersides carry (NaN when
        nothing carries load): the high-centring test's statistic."""
        carried = self.belly_load + float(np.sum(self.wheels))
        return self.belly_load / carried if carried > 1e-9 else math.nan


class LoadEstimator:
    """Estimates contact loads for one robot (arrays sized once; see module doc)."""

    def __init__(self, robot: RobotParams, settings: LoadSettings | None = None):
        self.robot = robot
        self.settings = s = settings or LoadSettings()
        n, nl, nj = robot.n_wheels, robot.n_links, robot.n_joints
        self._n, self._nl, self._nj = n, nl, nj
        # the link each body / support belongs to: links 1..2n, wheel pairs 0..n
        pair_link = np.concatenate([[1], 2 * np.arange(1, n + 1)])
        self._link_of_mass = np.concatenate([np.arange(1, nl + 1), pair_link])
        self._mass = np.concatenate([np.full(nl, s.link_mass), np.full(n + 1, 2.0 * s.wheel_mass)])
        self.weight = float(np.sum(self._mass)) * GRAVITY
        self._link_of_support = np.concatenate([pair_link, np.arange(1, nl + 1)])
        joints = np.arange(1, nj + 1)
        # tail side of joint i: bodies on links i+1 .. 2n
        self._tail_mass = self._link_of_mass[None, :] >= joints[:, None] + 1
        self._tail_support = self._link_of_support[None, :] >= joints[:, None] + 1
        self._tail_traction = pair_link[None, 1:] >= joints[:, None] + 1
        self._yaw = (joints % 2 == 1)[:, None]
        # the least-squares system, sized once: joint rows, 3 equilibrium rows, and the
        # prior's ridge rows (constant) on the links' forces
        ns = n + 1 + nl
        self._rows = np.zeros((nj + 3 + nl, ns))
        self._rows[nj] = 1.0 / s.force_sigma
        self._rows[nj + 3 :, n + 1 :] = np.eye(nl) / s.belly_prior
        self._rhs = np.zeros(nj + 3 + nl)
        self._keep = np.ones(ns, dtype=bool)

    def joint_axes(self, body: BodyPose) -> np.ndarray:
        """Each joint's axis in the world (2n-1, 3): link i's z (yaw) or y (pitch)."""
        rots = body.link_rotations[: self._nj]
        return np.where(self._yaw, rots[:, :, 2], rots[:, :, 1])

    def _centres(self, body: BodyPose) -> np.ndarray:
        P, n = body.points, self._n
        return np.vstack([0.5 * (P[:-1] + P[1:]), P[0], P[2 * np.arange(1, n + 1)]])

    @staticmethod
    def _levers(axes: np.ndarray, joints: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """``a_i × (p - P_i)`` for every joint i and point p (nj, m, 3)."""
        return np.cross(axes[:, None, :], pts[None, :, :] - joints[:, None, :])

    @staticmethod
    def _torques(lever: np.ndarray, tail: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """``-Σ_tail ((p - P_i) × F) · a_i = -Σ_tail F · (a_i × (p - P_i))``."""
        return -np.sum(np.where(tail, np.einsum("ijk,jk->ij", lever, forces), 0.0), axis=1)

    def _gravity(self, axes: np.ndarray, joints: np.ndarray, centres: np.ndarray) -> np.ndarray:
        f = np.zeros_like(centres)
        f[:, 2] = -self._mass * GRAVITY
        return self._torques(self._levers(axes, joints, centres), self._tail_mass, f)

    def gravity_torques(self, body: BodyPose) -> np.ndarray:
        """Joint torques that hold the body at ``body`` against gravity alone, the head
        held (2n-1,) [N·m] (what MuJoCo's ``qfrc_bias`` is at rest)."""
        joints = body.points[1 : self._nj + 1]
        return self._gravity(self.joint_axes(body), joints, self._centres(body))

    def estimate(
        self,
        body: BodyPose,
        joint_torques: np.ndarray,
        wheel_torques: np.ndarray,
        ground: HeightMap | None = None,
    ) -> LoadEstimate:
        """Loads for the body at ``body`` (world frame, z up) with measured torques."""
        s, n, nj = self.settings, self._n, self._nj
        r = self.robot.wheel_radius
        P, rots = body.points, body.link_rotations
        axes, joints, centres = self.joint_axes(body), P[1 : nj + 1], self._centres(body)
        pair_pts = centres[self._nl :]  # pair 0 at the head point, pair j at joint 2j
        pair_low = pair_pts.copy()
        pair_low[:, 2] -= r
        if s.lift_per_wheel:
            grounded = self._grounded_wheels(wheel_ground_points(self.robot, body), ground)
        else:
            grounded = self._grounded(pair_pts, pair_low, ground)
        # rolling direction of active pair j: link 2j's x, horizontal
        t = rots[2 * np.arange(1, n + 1) - 1][:, :, 0].copy()
        t[:, 2] = 0.0
        t /= np.maximum(np.linalg.norm(t, axis=1), 1e-9)[:, None]
        tw = np.asarray(wheel_torques, dtype=float).reshape(n, 2)
        traction = (tw.sum(axis=1) / r)[:, None] * t  # (n, 3) forward force on the body
        tau_g = self._gravity(axes, joints, centres)
        tau_t = self._torques(self._levers(axes, joints, pair_low[1:]), self._tail_traction,
                              traction)  # fmt: skip
        supports = np.vstack([pair_low, centres[: self._nl]])
        supports[n + 1 :, 2] -= s.belly_depth
        lever_s = self._levers(axes, joints, supports)
        rows, rhs = self._rows, self._rhs
        # joint rows: the supports' torques; then Σ f = W and the horizontal moments
        # about the head point vanish (d × f ẑ = f (d_y, -d_x, 0)); the prior rows stay
        np.divide(np.where(self._tail_support, -lever_s[:, :, 2], 0.0), s.torque_sigma,
                  out=rows[:nj])  # fmt: skip
        d_s, d_m = supports - P[0], centres - P[0]
        rows[nj + 1] = d_s[:, 1] / s.force_sigma
        rows[nj + 2] = -d_s[:, 0] / s.force_sigma
        grav = -self._mass * GRAVITY
        m_g = np.array([np.sum(grav * d_m[:, 1]), -np.sum(grav * d_m[:, 0])])
        m_t = np.cross(pair_low[1:] - P[0], traction).sum(axis=0)[:2]
        tau = np.asarray(joint_torques, dtype=float)
        rhs[:nj] = (tau - tau_g - tau_t) / s.torque_sigma
        rhs[nj] = self.weight / s.force_sigma
        rhs[nj + 1 : nj + 3] = (-m_g - m_t) / s.force_sigma
        keep = self._keep
        keep[: n + 1] = grounded
        f = np.zeros(len(supports))
        f[keep], _ = nnls(rows[:, keep], rhs)
        m = nj + 3  # the fit: joint and equilibrium rows, not the prior's
        res = float(np.linalg.norm(rows[:m] @ f - rhs[:m]))
        wheels, belly = f[: n + 1], f[n + 1 :]
        carried = float(np.sum(wheels[1:]))
        ratio = math.nan
        if carried > 1e-6:
            pushed = float(np.sum(np.abs(tw.sum(axis=1)) * (wheels[1:] > 0)))
            ratio = pushed / (s.friction * r * carried)
        return LoadEstimate(belly, wheels, grounded, ratio, res / math.sqrt(m))

    def _grounded(
        self, pair_pts: np.ndarray, pair_low: np.ndarray, ground: HeightMap | None
    ) -> np.ndarray:
        """Wheel pairs whose centre's lowest point may touch the ground (see module doc)."""
        tol = self.settings.lift_tolerance
        z = pair_low[:, 2]
        known = np.zeros(len(z), dtype=bool)
        clear = np.zeros(len(z))
        if ground is not None:
            h = np.asarray(ground.heights(pair_low[:, 0], pair_low[:, 1]), dtype=float)
            known = np.isfinite(h)
            clear[known] = z[known] - h[known]
        out = np.zeros(len(z), dtype=bool)
        if known.any():
            out[known] = clear[known] - float(np.min(clear[known])) <= tol
        if not known.all():
            hull = lower_hull_heights(body_arc(pair_pts), z)
            out[~known] = (z - hull <= tol)[~known]
        return out

    def _grounded_wheels(self, wheel_low: np.ndarray, ground: HeightMap | None) -> np.ndarray:
        """Wheel pairs that may touch the ground with ``lift_per_wheel``: either wheel's
        lowest point (``wheel_low``, (n+1, 2, 3): left, right) near the ground under it."""
        tol = self.settings.lift_tolerance
        z = wheel_low[..., 2]
        known = np.zeros(z.shape, dtype=bool)
        clear = np.zeros(z.shape)
        if ground is not None:
            h = np.asarray(ground.heights(wheel_low[..., 0], wheel_low[..., 1]), dtype=float)
            known = np.isfinite(h)
            clear[known] = z[known] - h[known]
        touch = np.zeros(z.shape, dtype=bool)
        arc = body_arc(wheel_low.mean(axis=1))
        if known.any():
            # clearances against the map, measured from their own lower hull along the
            # body: an error of the estimated pitch tilts them all alike
            pk = known.any(axis=1)
            lowest = np.where(known, clear, np.inf).min(axis=1)[pk]
            hull_k = np.interp(arc, arc[pk], lower_hull_heights(arc[pk], lowest))
            touch[known] = (clear - hull_k[:, None] <= tol)[known]
        if not known.all():  # as the odometry's contact test: each pair's lower wheel
            hull = lower_hull_heights(arc, z.min(axis=1))
            touch[~known] = (z - hull[:, None] <= tol)[~known]
        return np.asarray(touch.any(axis=1))
