"""Local body shape control law (paper Eq. 7-11, docs/method.md §4).

``u = J†(ν_d + K e) + k_v (I - J†J) η`` (Eq. 7-9), η = ∇V (Eq. 10), with the pose
error on SO(3): ``e = [p_d - p; log(R_d R^T)^∨]`` and the feed-forward
``ν_d = [ṗ_d; R_e^T ω_d]``, under which the position error obeys Eq. 11 exactly and
the orientation error decays as exp(-K t).

J† is a damped pseudo-inverse ``J^T (J J^T + λ² I)^{-1}`` with λ² =
λ_max² (1 - (σ_min/ε)²) when the smallest singular value σ_min < ε and 0 otherwise,
so a straight (rank-4) part gives a finite, continuous command. The joint speeds
are scaled down together when one would pass the servo speed limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control import kernels as _kernels
from snakeshape.control.evaluation import EvaluationWeights, evaluate
from snakeshape.control.trajectory import TargetPoint, TargetTrajectory
from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.kinematics.deforming import DeformingPart, PartState, part_state
from snakeshape.kinematics.so3 import log_so3


@dataclass(frozen=True)
class LocalSettings:
    """Settings of local body shape control (paper Sect. 4 values by default).

    Attributes:
        target_point: shape target point p_st in Σ_base [m].
        gain: K, a scalar (K = gain·I6) or 6 diagonal entries.
        k_v: null-space gain (≤ 0; the paper uses -4).
        weights: evaluation-function weights (Eq. 18).
        T: duration of the target trajectory [s] (Eq. 15).
        sigma_eps: σ_min below which damping starts.
        damping_max: λ at a singular configuration.
        safety_band: largest |ψ_cmd - ψ_measured| kept [rad] (docs/method.md §4b).
        switch_back_after: seconds after which the controller resumes shape shift
            by itself (None: only when told).
        extra_targets: further shape target points ``((joint, (x, y, z)), ...)``:
            joint numbers (1-based, whole body) inside the deforming part, points in
            Σ_base. V3 becomes Σ of squared distances (beyond the paper: one arch
            over two stuck points).
    """

    target_point: tuple[float, float, float] = (0.25, 0.0, 0.25)
    gain: float | tuple[float, ...] = 10.0
    k_v: float = -4.0
    weights: EvaluationWeights = field(default_factory=EvaluationWeights)
    T: float = 10.0
    sigma_eps: float = 0.02
    damping_max: float = 0.05
    safety_band: float = 0.35
    switch_back_after: float | None = 15.0
    extra_targets: tuple[tuple[int, tuple[float, float, float]], ...] = ()

    def __post_init__(self) -> None:
        tp = np.asarray(self.target_point, dtype=float)
        if tp.shape != (3,):
            raise SnakeshapeError(f"target_point must be 3 numbers, got {self.target_point!r}")
        require_finite("target_point", tp)
        object.__setattr__(self, "target_point", tuple(float(x) for x in tp))
        K = (
            np.broadcast_to(np.asarray(self.gain, dtype=float), (6,))
            if np.ndim(self.gain) == 0
            else np.asarray(self.gain, dtype=float)
        )
        if K.shape != (6,) or not np.all(np.isfinite(K)) or np.any(K <= 0):
            raise SnakeshapeError(f"gain must be > 0 (a scalar or 6 values), got {self.gain!r}")
        require_finite("k_v", self.k_v)
        if self.k_v > 0:
            raise SnakeshapeError(f"k_v must be ≤ 0 (Eq. 23 needs k_v < 0), got {self.k_v}")
        require_positive("T", self.T)
        require_positive("sigma_eps", self.sigma_eps)
        require_finite("damping_max", self.damping_max)
        if self.damping_max < 0:
            raise SnakeshapeError(f"damping_max must be ≥ 0, got {self.damping_max}")
        require_positive("safety_band", self.safety_band)
        if self.switch_back_after is not None:
            require_positive("switch_back_after", self.switch_back_after)
        if not isinstance(self.weights, EvaluationWeights):
            raise SnakeshapeError("weights must be an EvaluationWeights")
        extras = []
        for item in self.extra_targets:
            try:
                joint, point = item
                pt = np.asarray(point, dtype=float)
            except (TypeError, ValueError):
                raise SnakeshapeError(
                    f"extra_targets entries must be (joint, (x, y, z)), got {item!r}"
                ) from None
            if pt.shape != (3,) or not np.all(np.isfinite(pt)) or int(joint) != joint:
                raise SnakeshapeError(
                    f"extra_targets entry {item!r}: need an integer joint and 3 finite coordinates"
                )
            extras.append((int(joint), tuple(float(x) for x in pt)))
        object.__setattr__(self, "extra_targets", tuple(extras))

    @property
    def K(self) -> np.ndarray:
        return np.broadcast_to(np.asarray(self.gain, dtype=float), (6,)).copy()


class LocalStep(NamedTuple):
    """One evaluation of the control law.

    Attributes:
        u: joint speeds of the deforming part [rad/s] (after speed limiting).
        error: e = [e_p; e_o] (6,).
        state: kinematics at the configuration.
        V, V1, V2, V3, d_c: evaluation function terms (V2 undamped, inf if singular).
        sigma_min: smallest singular value of J.
        damping: λ used in J†.
        speed_scale: factor (≤ 1) applied to keep within the speed limit.
        u_ctrl, u_evl: the two components of Eq. 7 before speed limiting.
        d_c_parts: each part's distance to its target with several parts
            (:mod:`snakeshape.control.multi_part`); empty for one part.
    """

    u: np.ndarray
    error: np.ndarray
    state: PartState
    V: float
    V1: float
    V2: float
    V3: float
    d_c: float
    sigma_min: float
    damping: float
    speed_scale: float
    u_ctrl: np.ndarray
    u_evl: np.ndarray
    d_c_parts: tuple[float, ...] = ()


class LocalController:
    """The control law of Eq. 7-9 for one deforming part and one target trajectory.

    Args:
        backend: ``"numpy"``, ``"numba"`` (compiled, needs ``snakeshape[fast]``) or
            ``"auto"`` (numba when installed). Both compute the same u.
    """

    def __init__(
        self,
        part: DeformingPart,
        settings: LocalSettings,
        psi_c0: ArrayLike,
        backend: str = "auto",
    ):
        self.part = part
        self.settings = settings
        psi0 = np.asarray(psi_c0, dtype=float)
        self.trajectory = TargetTrajectory(part_state(part, psi0), settings.T, part.tail)
        self._K = settings.K
        self._target = np.asarray(settings.target_point, dtype=float)
        self._speed_limit = part.robot.joint_speed_limit
        #: extra shape target points as (index in the part, point in Σ_base)
        self.extra_targets: list[tuple[int, np.ndarray]] = []
        for joint, point in settings.extra_targets:
            k = joint - part.first_joint
            if not 1 <= k < part.n_c:
                raise SnakeshapeError(
                    f"extra target joint {joint} must lie in the deforming part "
                    f"({part.first_joint + 1}..{part.last_joint})"
                )
            self.extra_targets.append((k, np.asarray(point, dtype=float)))
        if backend not in ("auto", "numpy", "numba"):
            raise SnakeshapeError(f"backend must be auto, numpy or numba, got {backend!r}")
        if backend == "numba" and not _kernels.AVAILABLE:
            raise SnakeshapeError("backend 'numba' needs numba: pip install 'snakeshape[fast]'")
        self.backend = "numba" if backend != "numpy" and _kernels.AVAILABLE else "numpy"
        if self.backend == "numba":
            w = settings.weights
            #: the compiled kernel's inputs (params, trajectory, targets), built once
            self.kernel_inputs = (_kernels.make_params(
                part.robot.link_length, self._K, settings.k_v, w.a1, w.a2, w.a3, w.psi_th,
                settings.sigma_eps, settings.damping_max, self._speed_limit, part.tail,
            ), _kernels.make_trajectory(self.trajectory), _kernels.make_targets(
                [part.middle_index] + [k for k, _ in self.extra_targets],
                [self._target] + [p for _, p in self.extra_targets],
            ))  # fmt: skip

    def _step_compiled(self, psi_c: np.ndarray, t: float) -> LocalStep:
        o = _kernels.local_step(psi_c, *self.kernel_inputs, t)
        if not math.isfinite(o.peak):
            raise SnakeshapeError("local control produced a non-finite joint speed")
        st = PartState(o.r, o.axes, o.frames, o.p, o.frames[-1], o.J)
        return LocalStep(o.u, o.error, st, o.V, o.V1, o.V2, o.V3, o.d_c, o.sigma_min,
                         o.damping, o.speed_scale, o.u_ctrl, o.u_evl)  # fmt: skip

    def step(self, psi_c: ArrayLike, t: float) -> LocalStep:
        """The joint speeds u at configuration ``psi_c`` and time ``t`` since the switch."""
        s = self.settings
        psi_c = np.asarray(psi_c, dtype=float)
        if self.backend == "numba":
            if psi_c.shape != (self.part.n_c,):
                raise SnakeshapeError(f"psi_c must have shape ({self.part.n_c},)")
            return self._step_compiled(np.ascontiguousarray(psi_c), float(t))
        st = part_state(self.part, psi_c)
        e, nu = pose_error(st, self.trajectory.at(t), self._K)
        pv = damped_pinv(st.J, s.sigma_eps, s.damping_max)
        ev = evaluate(st, psi_c, self.part.middle_index, self._target, s.weights,
                      extra_targets=self.extra_targets,
                      pinv=(pv.G, pv.V2, pv.V2_damped))  # fmt: skip
        law = control_law(pv.G, st.J, nu, ev.grad, s.k_v, self._speed_limit)
        if not math.isfinite(law.peak):
            raise SnakeshapeError("local control produced a non-finite joint speed")
        return LocalStep(law.u, e, st, ev.V, ev.V1, pv.V2, ev.V3, ev.d_c, pv.sigma_min,
                         pv.damping, law.speed_scale, law.u_ctrl, law.u_evl)  # fmt: skip


class DampedPinv(NamedTuple):
    """Damped pseudo-inverse J† = G^T, G = (J J^T + λ² I)^{-1} J, and what it yields.

    Attributes:
        G: (6, n_c).
        sigma_min: smallest singular value of J.
        damping: λ.
        V2: 1/det(J J^T) (Eq. 20), inf if singular.
        V2_damped: 1/det(J J^T + λ² I).
    """

    G: np.ndarray
    sigma_min: float
    damping: float
    V2: float
    V2_damped: float


def damped_pinv(J: np.ndarray, sigma_eps: float, damping_max: float) -> DampedPinv:
    """J† from the eigen-decomposition of J J^T, λ² = λ_max² (1 - (σ_min/ε)²) below ε."""
    w, Q = np.linalg.eigh(J @ J.T)
    sig_min = math.sqrt(max(float(w[0]), 0.0))
    lam2 = 0.0
    if sig_min < sigma_eps:
        lam2 = damping_max**2 * (1.0 - (sig_min / sigma_eps) ** 2)
    wd = w + lam2
    if wd[0] <= 1e-300:  # exactly singular and no damping allowed
        wd = np.maximum(wd, 1e-12)
    G = ((Q / wd) @ Q.T) @ J
    det = float(np.prod(w))
    V2 = 1.0 / det if det > 1e-300 else math.inf
    return DampedPinv(G, sig_min, math.sqrt(lam2), V2, 1.0 / float(np.prod(wd)))


def pose_error(
    state: PartState, target: TargetPoint, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``e = [p_d - p; log(R_d R^T)^∨]`` and ``ν = [ṗ_d; R_e^T ω_d] + K e`` (Eq. 7-9)."""
    e = np.empty(6)
    e[:3] = target.p - state.p
    R_e = target.R @ state.R.T
    e[3:] = log_so3(R_e)
    nu = np.empty(6)
    nu[:3] = target.v
    nu[3:] = R_e.T @ target.omega
    nu += K * e
    return e, nu


class ControlLaw(NamedTuple):
    """u after the speed limit, its two parts before it, the factor and max |u| before it."""

    u: np.ndarray
    u_ctrl: np.ndarray
    u_evl: np.ndarray
    speed_scale: float
    peak: float


def control_law(
    G: np.ndarray, J: np.ndarray, nu: np.ndarray, eta: np.ndarray, k_v: float, speed_limit: float
) -> ControlLaw:
    """``u = J†ν + k_v (I - J†J) η`` with J† = G^T (Eq. 7-9), scaled to ``speed_limit``."""
    u_ctrl = G.T @ nu
    u_evl = k_v * (eta - G.T @ (J @ eta))
    u = u_ctrl + u_evl
    peak = float(np.max(np.abs(u)))
    scale = 1.0
    if peak > speed_limit:
        scale = speed_limit / peak
        u = u * scale
    return ControlLaw(u, u_ctrl, u_evl, scale, peak)
