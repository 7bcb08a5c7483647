"""Local body shape control of several deforming parts at once (beyond the paper;
docs/method.md §4c).

Parts ``P_1 .. P_m`` lie head to tail with at least one joint between neighbours.
Each part keeps the paper's primary task in its own Σ_base (Eq. 6-16): its control
point follows its own target trajectory. The tasks are stacked, so J is
block-diagonal, ``J = diag(J_1, .., J_m)``, and so are J† and ``I - J†J``:
``u_j = J_j†(ν_j + K e_j) + k_v (I - J_j†J_j) η_j`` (Eq. 7-9 per part). The parts
are coupled through one evaluation function over all deforming joints:

``V = a1 V1 + a2 Σ_j 1/det(J_j J_j^T) + a3 Σ_j |p_mj - p_stj|²``

with V1 of Eq. 19 taken over every deforming joint, and each part's middle joint
``p_mj`` and target ``p_stj`` expressed in Σ_base of the *first* part, which stays
fixed in the world while the leading part is held. A target is given in its part's
Σ_base at the switch and kept fixed in the world from then on: the joints between
parts follow the stored curve (as the paper's trailing part), so every part behind
the first slides toward the head by the contractions ahead of it, and its target
stays over its obstacle rather than sliding with it. ``η = ∇V`` is analytic and
tested against finite differences.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.control import kernels as _kernels
from snakeshape.control.evaluation import (
    EvaluationWeights,
    trace_terms,
    v1_and_grad,
    v2_and_grad,
)
from snakeshape.control.local_control import (
    LocalSettings,
    LocalStep,
    control_law,
    damped_pinv,
    pose_error,
)
from snakeshape.control.trajectory import TargetTrajectory
from snakeshape.errors import SnakeshapeError
from snakeshape.kinematics.deforming import DeformingPart, chain_kinematics, part_state
from snakeshape.kinematics.so3 import cross_rows

Point = tuple[float, float, float]


def check_parts(parts: Sequence[DeformingPart]) -> tuple[DeformingPart, ...]:
    """The parts head to tail, checked: one robot, no shared joint, one joint at least
    between neighbours (so the parts between can follow the curve)."""
    ps = tuple(parts)
    if not ps:
        raise SnakeshapeError("local control needs at least one deforming part")
    for p in ps:
        if not isinstance(p, DeformingPart):
            raise SnakeshapeError(f"parts must be DeformingPart values, got {p!r}")
        if p.robot != ps[0].robot:
            raise SnakeshapeError("the deforming parts were made for different robots")
    if len(ps) > 1 and any(p.tail for p in ps):
        raise SnakeshapeError(
            "a part ending at the tail wheel (wheels "
            + ", ".join(f"{p.front_wheel}-{p.rear_wheel}" for p in ps if p.tail)
            + ") is for one-part control only, not several parts at once"
        )
    for prev, nxt in zip(ps, ps[1:], strict=False):
        if nxt.front_wheel <= prev.rear_wheel:
            raise SnakeshapeError(
                f"deforming parts must be disjoint and ordered head to tail: wheels "
                f"{prev.front_wheel}-{prev.rear_wheel} then {nxt.front_wheel}-{nxt.rear_wheel} "
                f"(the second front-end wheel must be > {prev.rear_wheel})"
            )
    return ps


def check_targets(targets: Sequence[ArrayLike], m: int) -> tuple[Point, ...]:
    """``m`` target points of 3 finite numbers each."""
    out = []
    if len(targets) != m:
        raise SnakeshapeError(f"need one target point per deforming part ({m}), got {len(targets)}")
    for i, t in enumerate(targets):
        try:
            p = np.asarray(t, dtype=float)
        except (TypeError, ValueError):
            raise SnakeshapeError(f"target point {i + 1} must be 3 numbers, got {t!r}") from None
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SnakeshapeError(f"target point {i + 1} must be 3 finite numbers, got {t!r}")
        out.append((float(p[0]), float(p[1]), float(p[2])))
    return tuple(out)


class ChainLayout:
    """Where the parts sit on the chain that starts at the first part's joint 2a_1.

    Attributes:
        start, stop: 0-based slice of the full joint vector covered by the chain
            (joint 2a_1 .. joint 2b_m).
        offsets: chain index of each part's first joint.
        middles: chain index of each part's middle joint.
        deforming: 0-based full-vector indices of all deforming joints, head to tail.
        chain_deforming: the same, as chain indices.
        spans: each part's slice of ``deforming``.
    """

    def __init__(self, parts: Sequence[DeformingPart]):
        self.start = parts[0].first_joint - 1
        self.stop = parts[-1].last_joint
        self.offsets = [p.first_joint - parts[0].first_joint for p in parts]
        self.middles = [o + p.middle_index for o, p in zip(self.offsets, parts, strict=True)]
        self.deforming = np.concatenate(
            [np.arange(p.joint_slice.start, p.joint_slice.stop) for p in parts]
        )
        self.chain_deforming = self.deforming - self.start
        ends = np.cumsum([p.n_c for p in parts])
        #: each part's slice of the deforming joints (head to tail)
        self.spans = [slice(int(e) - p.n_c, int(e)) for e, p in zip(ends, parts, strict=True)]


def world_targets(
    parts: Sequence[DeformingPart], psi: np.ndarray, targets: Sequence[Point]
) -> np.ndarray:
    """Each part's target, given in its own Σ_base at ``psi``, expressed in Σ_base of the
    first part: ``o_j + B_j p_j``, with ``o_j``, ``B_j`` joint 2a_j's position and the
    frame after the joint ahead of it on the chain from joint 2a_1 (docs/method.md §4c)."""
    lay = ChainLayout(parts)
    r, _, frames = chain_kinematics(psi[lay.start : lay.stop], True, parts[0].robot.link_length)
    out = np.empty((len(parts), 3))
    for j, (off, p) in enumerate(zip(lay.offsets, targets, strict=True)):
        B = np.eye(3) if off == 0 else frames[off - 1]
        out[j] = r[off] + B @ np.asarray(p, dtype=float)
    return out


def v3_multi_and_grad(
    r: np.ndarray, axes: np.ndarray, middles: Sequence[int], targets: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """``V3 = Σ_j |r_mj - p_stj|²`` on the chain and ``∂V3/∂ψ_k`` for every chain joint.

    ``∂V3/∂ψ_k = 2 Σ_{j: m_j > k} (r_mj - p_stj) · (a_k × (r_mj - r_k))``: joint k
    turns every point behind it about its axis. Returns (V3, per-part distances,
    gradient over the chain's joints).
    """
    g = np.zeros(axes.shape[0])
    d = np.empty(len(middles))
    V3 = 0.0
    for j, m in enumerate(middles):
        diff = r[m] - targets[j]
        d2 = float(diff @ diff)
        V3 += d2
        d[j] = math.sqrt(d2)
        g[:m] += 2.0 * (cross_rows(axes[:m], r[m] - r[:m]) @ diff)
    return V3, d, g


def joint_and_target_terms(
    layout: ChainLayout, psi: np.ndarray, targets: np.ndarray, weights: EvaluationWeights,
    link_length: float,
) -> tuple[float, float, np.ndarray, np.ndarray]:  # fmt: skip
    """V1 over all deforming joints, V3 over all parts on the chain from joint 2a_1, each
    part's distance, and ``a1 ∇V1 + a3 ∇V3`` over the deforming joints (head to tail)."""
    r, axes, _ = chain_kinematics(psi[layout.start : layout.stop], True, link_length)
    V1, g1 = v1_and_grad(psi[layout.deforming], weights.psi_th)
    V3, d, g3c = v3_multi_and_grad(r, axes, layout.middles, targets)
    return V1, V3, d, weights.a1 * g1 + weights.a3 * g3c[layout.chain_deforming]


def multi_evaluation(
    parts: Sequence[DeformingPart],
    psi: np.ndarray,
    targets: np.ndarray,
    weights: EvaluationWeights,
) -> tuple[float, np.ndarray]:
    """V of the module doc and ∇V over the deforming joints (head to tail), undamped.

    ``targets`` are the world-fixed targets in the first part's Σ_base
    (:func:`world_targets`). For tests and previews; the controller computes the
    same terms with its damped J†.
    """
    lay = ChainLayout(parts)
    V1, V3, _, g = joint_and_target_terms(lay, psi, targets, weights, parts[0].robot.link_length)
    V = weights.a1 * V1 + weights.a3 * V3
    if weights.a2 != 0.0:
        for p, span in zip(parts, lay.spans, strict=True):
            V2, g2 = v2_and_grad(part_state(p, psi[p.joint_slice]))  # Eq. 20 per part, §5
            if not math.isfinite(V2):
                return math.inf, np.zeros(lay.deforming.size)
            V += weights.a2 * V2
            g[span] += weights.a2 * g2
    return V, g


class MultiLocalController:
    """Eq. 7-9 for several deforming parts in one step (module doc).

    Args:
        parts: the deforming parts, head to tail (:func:`check_parts`).
        targets: one shape target point per part, each in its own Σ_base at the switch.
        settings: gains, weights, T and the rest shared by all parts
            (``target_point`` and ``extra_targets`` are not used).
        psi0: full joint vector (2n-1,) at the switch.
    """

    backend = "numpy"

    def __init__(
        self,
        parts: Sequence[DeformingPart],
        targets: Sequence[ArrayLike],
        settings: LocalSettings,
        psi0: ArrayLike,
    ):
        self.parts = check_parts(parts)
        self.targets = check_targets(targets, len(self.parts))
        self.settings = settings
        self.part = self.parts[0]
        psi = np.asarray(psi0, dtype=float)
        self.layout = ChainLayout(self.parts)
        self.trajectories = [
            TargetTrajectory(part_state(p, psi[p.joint_slice]), settings.T) for p in self.parts
        ]
        #: targets fixed in the world, in the first part's Σ_base
        self.world_targets = world_targets(self.parts, psi, self.targets)
        self._K = settings.K
        self._speed_limit = self.part.robot.joint_speed_limit
        self.n_deforming = int(self.layout.deforming.size)
        #: the compiled rollout's inputs (params, trajectories, world targets), when numba is
        #: installed (``SnakeController.rollout_local`` then runs in one kernel call)
        self.compiled = _kernels.AVAILABLE
        if self.compiled:
            w = settings.weights
            params = _kernels.make_params(
                self.part.robot.link_length, self._K, settings.k_v, w.a1, w.a2, w.a3,
                w.psi_th, settings.sigma_eps, settings.damping_max, self._speed_limit,
            )  # fmt: skip
            trs = np.concatenate([_kernels.make_trajectory(tr) for tr in self.trajectories])
            self.kernel_inputs = (params, trs, np.ascontiguousarray(self.world_targets))

    def step(self, psi: ArrayLike, t: float) -> LocalStep:
        """Joint speeds of all deforming joints (head to tail) at the full joint vector
        ``psi`` (measured) and time ``t`` since the switch.

        ``error`` stacks the parts' 6-vectors; ``state`` is the first part's;
        ``d_c`` the largest of the parts' distances (each in ``d_c_parts``); V2 the sum.
        """
        s = self.settings
        w = s.weights
        q = np.asarray(psi, dtype=float)
        V1, V3, d, eta = joint_and_target_terms(self.layout, q, self.world_targets, w,
                                                self.part.robot.link_length)  # fmt: skip
        m = len(self.parts)
        err = np.empty(6 * m)
        u_ctrl = np.empty(self.n_deforming)
        u_evl = np.empty(self.n_deforming)
        V2 = 0.0
        smin, lam = math.inf, 0.0
        first = None
        for j, (p, span) in enumerate(zip(self.parts, self.layout.spans, strict=True)):
            st = part_state(p, q[p.joint_slice])
            first = st if first is None else first
            e, nu = pose_error(st, self.trajectories[j].at(t), self._K)
            err[6 * j : 6 * j + 6] = e
            pv = damped_pinv(st.J, s.sigma_eps, s.damping_max)
            V2 += pv.V2
            smin = min(smin, pv.sigma_min)
            lam = max(lam, pv.damping)
            ej = eta[span]
            if w.a2 != 0.0:
                ej = ej + w.a2 * (-2.0 * pv.V2_damped * trace_terms(st, pv.G))
            law = control_law(pv.G, st.J, nu, ej, s.k_v, math.inf)  # Eq. 7-9 for this part
            u_ctrl[span], u_evl[span] = law.u_ctrl, law.u_evl
        u = u_ctrl + u_evl
        peak = float(np.max(np.abs(u)))
        if not math.isfinite(peak):
            raise SnakeshapeError("local control produced a non-finite joint speed")
        scale = 1.0
        if peak > self._speed_limit:
            scale = self._speed_limit / peak
            u = u * scale
        V = w.a1 * V1 + w.a3 * V3 + (w.a2 * V2 if w.a2 != 0.0 else 0.0)
        assert first is not None
        return LocalStep(u, err, first, V, V1, V2, V3, float(np.max(d)), smin, lam, scale,
                         u_ctrl, u_evl, tuple(float(x) for x in d))  # fmt: skip
