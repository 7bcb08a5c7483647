"""Target trajectory of the control point (paper Eq. 12-16, docs/method.md §4).

At t = 0, in Σ_base: ``p0`` = rear-end joint 2b, ``p_mid`` = joint 2b-1,
``p_end`` = joint 2b-2; ``R0`` = Σ_end, ``R_end`` = the frame at joint 2b-2 built
like Σ_end (a tail part: the tail point, joints 2n-1 and 2n-2). With τ = 2t/T
(Eq. 15) the position is piecewise linear p0 → p_mid → p_end (Eq. 13); the
orientation moves along the geodesic ``R_d = R0 exp(σ[φ]x)``, φ = log(R0^T R_end)^∨,
σ = min(t/T, 1): the SO(3) form of Eq. 14's linear interpolation. The rear end slides
forward along the original body by one wheel pitch (2l) in T.

The feed-forward (ṗ_d, ω_d) jumps at τ = 1 and τ = 2, and a control period that
starts there must use the segment that follows: a clock a round-off short of a
breakpoint would feed one period of the old velocity forward (an error of
Δt·Δv). Control loops therefore take t from a step count (k·Δt), and :func:`phase`
also snaps τ onto a breakpoint within ``BREAK_TOL``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from snakeshape.errors import require_positive
from snakeshape.kinematics.deforming import PartState
from snakeshape.kinematics.so3 import exp_so3, log_so3

BREAK_TOL = 1e-9
"""|τ - round(τ)| under which τ counts as on the breakpoint (relative round-off)."""


def phase(t: float, T: float) -> float:
    """τ = 2t/T (Eq. 15), snapped onto 1 or 2 within :data:`BREAK_TOL`."""
    tau = 2.0 * t / T
    k = round(tau)
    if 1 <= k <= 2 and abs(tau - k) < BREAK_TOL:
        return float(k)
    return tau


class TargetPoint(NamedTuple):
    """Desired pose and twist of the control point at one time (Σ_base)."""

    p: np.ndarray
    R: np.ndarray
    v: np.ndarray
    omega: np.ndarray


class TargetTrajectory:
    """Eq. 12-16 recorded from the part's configuration at the switch."""

    def __init__(self, state: PartState, T: float, tail: bool = False):
        """``tail``: the part ends at the tail point (``state.p`` one link past the last
        joint): p0 is the tail point, p_mid joint 2n-1, p_end joint 2n-2."""
        self.T = require_positive("T", T)
        r = np.vstack([state.r, state.p]) if tail else state.r
        self.p0 = r[-1].copy()
        self.p_mid = r[-2].copy()
        self.p_end = r[-3].copy()
        self.R0 = state.frames[-1].copy()
        # the frame at p_end built like Σ_end: B after the joint at p_end
        self.R_end = state.frames[-2 if tail else -3].copy()
        self.phi = log_so3(self.R0.T @ self.R_end)
        self._omega = self.R0 @ self.phi / self.T

    def at(self, t: float) -> TargetPoint:
        T = self.T
        tau = phase(t, T)
        if tau < 1.0:
            p = self.p0 + (self.p_mid - self.p0) * tau
            v = 2.0 * (self.p_mid - self.p0) / T
        elif tau < 2.0:
            p = self.p_mid + (self.p_end - self.p_mid) * (tau - 1.0)
            v = 2.0 * (self.p_end - self.p_mid) / T
        else:
            p = self.p_end
            v = np.zeros(3)
        sigma = min(0.5 * tau, 1.0)
        R = self.R0 @ exp_so3(sigma * self.phi)
        omega = self._omega if tau < 2.0 else np.zeros(3)
        return TargetPoint(p, R, v, omega)
