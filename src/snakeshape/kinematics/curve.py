"""Backbone curves from curvature profiles κ_y(s), κ_p(s) (paper Eq. 1-2).

A :class:`Curve` is a chain of pieces joined end to end along ``s`` (``s`` grows
toward the head). Each piece knows its curvature and the exact integral of it
over any sub-interval, which is what Eq. 3 needs:

* :class:`Constant` (straight lines and arcs are constant curvature),
* :class:`Helix` (constant Frenet curvature κ and torsion τ; in the twist-free
  frame of Eq. 1 this is κ_y = κ cos(φ0 + τu), κ_p = -κ sin(φ0 + τu)),
* :class:`FunctionPiece` (any user callable, integrated by Gauss-Legendre).

Rolling (Eq. 2) rotates the curvature vector (κ_p, κ_y) by θ about e_r; θ may be a
constant, or a callable of ``s`` (then integrals fall back to quadrature).
Outside its pieces a curve continues with the curvature of its end pieces.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.kinematics.so3 import exp_so3, left_jacobian_so3

KappaFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


class CurvatureSource(Protocol):
    """Anything Eq. 3 can be evaluated on."""

    def kappa(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(κ_y(s), κ_p(s)) after rolling."""
        ...

    def window_integrals(self, lo: ArrayLike, hi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(∫κ_y, ∫κ_p) over each ``[lo_i, hi_i]``."""
        ...


class Piece(Protocol):
    @property
    def length(self) -> float: ...

    def kappa(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def integral(self, u0: float, u1: float) -> tuple[float, float]: ...

    @property
    def is_constant(self) -> bool: ...


@dataclass(frozen=True)
class Constant:
    """Constant curvature: a straight line (0, 0) or a circular arc."""

    length: float
    kappa_y: float = 0.0
    kappa_p: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", require_positive("segment length", self.length))
        require_finite("kappa_y", self.kappa_y)
        require_finite("kappa_p", self.kappa_p)

    @property
    def is_constant(self) -> bool:
        return True

    def kappa(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=float)
        return np.full(u.shape, self.kappa_y), np.full(u.shape, self.kappa_p)

    def integral(self, u0: float, u1: float) -> tuple[float, float]:
        d = u1 - u0
        return self.kappa_y * d, self.kappa_p * d


def straight(length: float) -> Constant:
    """A straight piece."""
    return Constant(length, 0.0, 0.0)


def arc(length: float, curvature: float, bend_angle: float = 0.0) -> Constant:
    """A circular arc of curvature κ bending toward ``bend_angle`` about e_r.

    ``bend_angle = 0`` turns left (κ_y = κ), ``π/2`` pitches up (κ_p = -κ).
    """
    return Constant(length, curvature * math.cos(bend_angle), -curvature * math.sin(bend_angle))


@dataclass(frozen=True)
class Helix:
    """Helix with Frenet curvature κ and torsion τ, phase φ0 at the piece's start."""

    length: float
    curvature: float
    torsion: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", require_positive("segment length", self.length))
        require_finite("curvature", self.curvature)
        require_finite("torsion", self.torsion)
        require_finite("phase", self.phase)

    @property
    def is_constant(self) -> bool:
        return self.torsion == 0.0

    def kappa(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ph = self.phase + self.torsion * np.asarray(u, dtype=float)
        return self.curvature * np.cos(ph), -self.curvature * np.sin(ph)

    def integral(self, u0: float, u1: float) -> tuple[float, float]:
        k, t, p = self.curvature, self.torsion, self.phase
        if abs(t * (u1 - u0)) < 1e-9:
            ky, kp = self.kappa(np.array(0.5 * (u0 + u1)))
            return float(ky) * (u1 - u0), float(kp) * (u1 - u0)
        a, b = p + t * u0, p + t * u1
        return k * (math.sin(b) - math.sin(a)) / t, k * (math.cos(b) - math.cos(a)) / t


@dataclass(frozen=True)
class FunctionPiece:
    """A user profile ``fn(u) -> (κ_y, κ_p)`` (vectorised over ``u``), integrated numerically.

    Integrals use 8-point Gauss-Legendre on sub-intervals no longer than ``step``:
    exact for polynomials of degree ≤ 15, ~1e-12 relative for smooth profiles.
    """

    length: float
    fn: KappaFn
    step: float = 0.02

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", require_positive("segment length", self.length))
        if not callable(self.fn):
            raise SnakeshapeError(f"fn must be callable, got {self.fn!r}")

    @property
    def is_constant(self) -> bool:
        return False

    def kappa(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = np.asarray(u, dtype=float)
        ky, kp = self.fn(u)
        ky = np.broadcast_to(np.asarray(ky, dtype=float), u.shape)
        kp = np.broadcast_to(np.asarray(kp, dtype=float), u.shape)
        if not (np.all(np.isfinite(ky)) and np.all(np.isfinite(kp))):
            raise SnakeshapeError("curvature function returned NaN or infinity")
        return ky, kp

    def integral(self, u0: float, u1: float) -> tuple[float, float]:
        return _gauss(self.kappa, u0, u1, self.step)


def _gauss(fn: KappaFn, u0: float, u1: float, step: float) -> tuple[float, float]:
    if u1 == u0:
        return 0.0, 0.0
    m = max(1, math.ceil(abs(u1 - u0) / step))
    edges = np.linspace(u0, u1, m + 1)
    half = 0.5 * (edges[1:] - edges[:-1])
    mid = 0.5 * (edges[1:] + edges[:-1])
    u = (mid[:, None] + half[:, None] * _GL_X[None, :]).ravel()
    w = (half[:, None] * _GL_W[None, :]).ravel()
    ky, kp = fn(u)
    return float(w @ ky), float(w @ kp)


class CurveFrames(NamedTuple):
    """Points and frames ``R = [e_r e_p e_y]`` of an integrated curve at samples ``s``."""

    s: np.ndarray
    points: np.ndarray
    rotations: np.ndarray


RollSpec = float | Callable[[np.ndarray], np.ndarray]


class Curve:
    """A backbone curve: pieces end to end from ``s_start`` toward the head.

    Args:
        pieces: the pieces, in order of increasing ``s`` (tail side first).
        s_start: arc length at the start of the first piece.
        roll: rolling angle θ of Eq. 2, a constant or a callable ``θ(s)``.
    """

    def __init__(self, pieces: Sequence[Piece], s_start: float = 0.0, roll: RollSpec = 0.0):
        if len(pieces) == 0:
            raise SnakeshapeError("a curve needs at least one segment")
        require_finite("s_start", s_start)
        if not callable(roll):
            require_finite("roll", roll)
        self.pieces: tuple[Piece, ...] = tuple(pieces)
        self.roll = roll
        lengths = np.array([p.length for p in self.pieces])
        self.edges = s_start + np.concatenate([[0.0], np.cumsum(lengths)])

    @property
    def s_start(self) -> float:
        return float(self.edges[0])

    @property
    def s_end(self) -> float:
        return float(self.edges[-1])

    @property
    def length(self) -> float:
        return self.s_end - self.s_start

    def with_roll(self, roll: RollSpec) -> Curve:
        """The same curve rolled by θ (Eq. 2)."""
        return Curve(self.pieces, self.s_start, roll)

    # ----------------------------------------------------------- evaluation
    def _raw_kappa(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        ky = np.empty(s.shape)
        kp = np.empty(s.shape)
        idx = np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, len(self.pieces) - 1)
        for i in np.unique(idx):
            m = idx == i
            p = self.pieces[i]
            u = np.clip(s[m] - self.edges[i], 0.0, p.length)
            ky[m], kp[m] = p.kappa(u)
        return ky, kp

    def _theta(self, s: np.ndarray) -> np.ndarray:
        if callable(self.roll):
            th = np.broadcast_to(np.asarray(self.roll(s), dtype=float), s.shape)
            if not np.all(np.isfinite(th)):
                raise SnakeshapeError("roll function returned NaN or infinity")
            return th
        return np.full(s.shape, float(self.roll))

    def kappa(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(κ_y, κ_p) at ``s`` after the rolling rotation of Eq. 2."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        ky, kp = self._raw_kappa(s)
        return roll_curvature(ky, kp, self._theta(s))

    def _raw_integral(self, a: float, b: float) -> tuple[float, float]:
        """∫_a^b of the unrolled curvature (a ≤ b), exact piece by piece."""
        iy = ip = 0.0
        e = self.edges
        n = len(self.pieces)
        # extension before the first piece / after the last one: end values
        if a < e[0]:
            top = min(b, e[0])
            ky, kp = self.pieces[0].kappa(np.array(0.0))
            iy += float(ky) * (top - a)
            ip += float(kp) * (top - a)
        if b > e[-1]:
            bot = max(a, e[-1])
            last = self.pieces[-1]
            ky, kp = last.kappa(np.array(last.length))
            iy += float(ky) * (b - bot)
            ip += float(kp) * (b - bot)
        lo_i = max(0, int(np.searchsorted(e, a, side="right")) - 1)
        hi_i = min(n - 1, int(np.searchsorted(e, b, side="left")) - 1)
        for i in range(lo_i, hi_i + 1):
            u0 = max(a, e[i]) - e[i]
            u1 = min(b, e[i + 1]) - e[i]
            if u1 > u0:
                dy, dp = self.pieces[i].integral(u0, u1)
                iy += dy
                ip += dp
        return iy, ip

    def window_integrals(self, lo: ArrayLike, hi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Exact (∫κ_y, ∫κ_p) over each window; quadrature if θ depends on s."""
        lo = np.atleast_1d(np.asarray(lo, dtype=float))
        hi = np.atleast_1d(np.asarray(hi, dtype=float))
        iy = np.empty(lo.shape)
        ip = np.empty(lo.shape)
        for k in range(lo.size):
            a, b = float(lo[k]), float(hi[k])
            sign = 1.0
            if b < a:
                a, b, sign = b, a, -1.0
            if callable(self.roll):
                y, p = self._integral_quadrature(a, b)
            else:
                y, p = self._raw_integral(a, b)
                ry, rp = roll_curvature(np.array(y), np.array(p), float(self.roll))
                y, p = float(ry), float(rp)
            iy[k], ip[k] = sign * y, sign * p
        return iy, ip

    def _integral_quadrature(self, a: float, b: float) -> tuple[float, float]:
        # split at piece edges so each sub-integral is smooth
        cuts = [a, *[x for x in self.edges if a < x < b], b]
        ty = tp = 0.0
        for u0, u1 in zip(cuts[:-1], cuts[1:], strict=True):
            y, p = _gauss(self.kappa, u0, u1, 0.01)
            ty += y
            tp += p
        return ty, tp

    # ----------------------------------------------------------- integration
    def frames(self, s: ArrayLike, step: float = 1e-3) -> CurveFrames:
        """Integrate Eq. 1 and return points and frames at sorted samples ``s``.

        ``c(s[0]) = 0`` and ``R(s[0]) = I``. Where the curvature is constant between
        two samples the step is the exact exponential ``R exp(Δ[ω]x)`` (docs/method.md §2);
        elsewhere sub-steps no longer than ``step`` use the exact integral of each
        sub-step's curvature (a second-order Magnus step).
        """
        s = np.asarray(s, dtype=float)
        if s.ndim != 1 or s.size < 1 or np.any(np.diff(s) < 0):
            raise SnakeshapeError("frames(s) needs a 1-D array of increasing arc lengths")
        pts = np.zeros((s.size, 3))
        rots = np.empty((s.size, 3, 3))
        R = np.eye(3)
        c = np.zeros(3)
        rots[0] = R
        constant_roll = not callable(self.roll)
        for k in range(1, s.size):
            # split the interval at piece edges
            cuts = [s[k - 1], *[x for x in self.edges if s[k - 1] < x < s[k]], s[k]]
            for a, b in zip(cuts[:-1], cuts[1:], strict=True):
                if b <= a:
                    continue
                mid = 0.5 * (a + b)
                i = int(np.clip(np.searchsorted(self.edges, mid) - 1, 0, len(self.pieces) - 1))
                inside = self.edges[0] <= mid <= self.edges[-1]
                exact = constant_roll and (self.pieces[i].is_constant or not inside)
                m = 1 if exact else max(1, math.ceil((b - a) / step))
                sub = np.linspace(a, b, m + 1)
                for u0, u1 in zip(sub[:-1], sub[1:], strict=True):
                    iy, ip = self.window_integrals([u0], [u1])
                    phi = np.array([0.0, ip[0], iy[0]])
                    c = c + (u1 - u0) * (R @ (left_jacobian_so3(phi) @ np.array([1.0, 0, 0])))
                    R = R @ exp_so3(phi)
            pts[k] = c
            rots[k] = R
        return CurveFrames(s, pts, rots)


def roll_curvature(
    kappa_y: ArrayLike, kappa_p: ArrayLike, theta: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2: rotate (κ_p, κ_y) by θ about the tangent. Returns (κ_y', κ_p')."""
    ky = np.asarray(kappa_y, dtype=float)
    kp = np.asarray(kappa_p, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    return s * kp + c * ky, c * kp - s * ky
