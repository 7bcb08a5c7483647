"""Local body shape control law (paper Eq. 7-11, METHOD §4).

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
from snakeshape.control.trajectory import TargetTrajectory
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
        safety_band: largest |ψ_cmd - ψ_measured| kept [rad] (METHOD §4b).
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
        self.trajectory = TargetTrajectory(part_state(part, psi0), settings.T)
        self._K = settings.K
        self._target = np.asarray(settings.target_point, dtype=float)
        self._speed_limit = part.robot.joint_speed_limit
        self._extras = []
        for joint, point in settings.extra_targets:
            k = joint - part.first_joint
            if not 1 <= k < part.n_c:
                raise SnakeshapeError(
                    f"extra target joint {joint} must lie in the deforming part "
                    f"({part.first_joint + 1}..{part.last_joint})"
                )
            self._extras.append((k, np.asarray(point, dtype=float)))
        if backend not in ("auto", "numpy", "numba"):
            raise SnakeshapeError(f"backend must be auto, numpy or numba, got {backend!r}")
        if backend == "numba" and not _kernels.AVAILABLE:
            raise SnakeshapeError("backend 'numba' needs numba: pip install 'snakeshape[fast]'")
        self.backend = "numba" if backend != "numpy" and _kernels.AVAILABLE else "numpy"
        self._t_idx = np.array([part.middle_index] + [k for k, _ in self._extras], dtype=np.int64)
        self._t_pts = np.array([self._target] + [p for _, p in self._extras], dtype=float)

    def _step_compiled(self, psi_c: np.ndarray, t: float) -> LocalStep:
        s, w, tr = self.settings, self.settings.weights, self.trajectory
        u, uc, ue, e, r, axes, frames, J, o = _kernels.local_step(
            psi_c, self.part.robot.link_length, self._K, float(s.k_v), float(w.a1),
            float(w.a2), float(w.a3), float(w.psi_th), float(s.sigma_eps),
            float(s.damping_max), float(self._speed_limit), self._t_idx, self._t_pts,
            tr.p0, tr.p_mid, tr.p_end, tr.R0, tr.phi, float(tr.T), float(t),
        )  # fmt: skip
        if not math.isfinite(o[8]):
            raise SnakeshapeError("local control produced a non-finite joint speed")
        st = PartState(r, axes, frames, r[-1], frames[-1], J)
        return LocalStep(u, e, st, o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], uc, ue)

    def step(self, psi_c: ArrayLike, t: float) -> LocalStep:
        """The joint speeds u at configuration ``psi_c`` and time ``t`` since the switch."""
        s = self.settings
        psi_c = np.asarray(psi_c, dtype=float)
        if self.backend == "numba":
            if psi_c.shape != (self.part.n_c,):
                raise SnakeshapeError(f"psi_c must have shape ({self.part.n_c},)")
            return self._step_compiled(np.ascontiguousarray(psi_c), float(t))
        st = part_state(self.part, psi_c)
        tgt = self.trajectory.at(t)
        e = np.empty(6)
        e[:3] = tgt.p - st.p
        R_e = tgt.R @ st.R.T
        e[3:] = log_so3(R_e)
        nu = np.empty(6)
        nu[:3] = tgt.v
        nu[3:] = R_e.T @ tgt.omega
        nu += self._K * e

        J = st.J
        A = J @ J.T
        w, Q = np.linalg.eigh(A)
        sig_min = math.sqrt(max(float(w[0]), 0.0))
        lam2 = 0.0
        if sig_min < s.sigma_eps:
            lam2 = s.damping_max**2 * (1.0 - (sig_min / s.sigma_eps) ** 2)
        wd = w + lam2
        if wd[0] <= 1e-300:  # exactly singular and no damping allowed
            wd = np.maximum(wd, 1e-12)
        A_inv = (Q / wd) @ Q.T
        G = A_inv @ J  # (6, n_c); J† = G^T
        det = float(np.prod(w))
        V2 = 1.0 / det if det > 1e-300 else math.inf
        pinv = (G, V2, 1.0 / float(np.prod(wd)))
        ev = evaluate(st, psi_c, self.part.middle_index, self._target, s.weights,
                      extra_targets=self._extras, pinv=pinv)  # fmt: skip
        eta = ev.grad

        u_ctrl = G.T @ nu
        u_evl = s.k_v * (eta - G.T @ (J @ eta))
        u = u_ctrl + u_evl
        peak = float(np.max(np.abs(u)))
        scale = 1.0
        if not math.isfinite(peak):
            raise SnakeshapeError("local control produced a non-finite joint speed")
        if peak > self._speed_limit:
            scale = self._speed_limit / peak
            u = u * scale
        return LocalStep(
            u, e, st, ev.V, ev.V1, V2, ev.V3, ev.d_c, sig_min, math.sqrt(lam2), scale, u_ctrl, u_evl
        )
