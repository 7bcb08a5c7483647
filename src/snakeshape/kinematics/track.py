"""Piecewise-constant curvature store: the curve shape shift control runs on.

A :class:`CurvatureTrack` holds κ_y(s), κ_p(s) as constant cells between edges,
plus their running integrals at the edges, so every Eq. 3 window integral is one
linear interpolation (exact for piecewise-constant curvature). Beyond its ends the
track continues with its end values (docs/method.md §3: a reversing head extends the tail
with its last value).

The head writes onto it (:meth:`write_head`), the tail end is dropped
(:meth:`drop_before`); storage is preallocated and compacted in place, so the
control loop does not allocate per step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from snakeshape.errors import SnakeshapeError, require_finite, require_positive
from snakeshape.kinematics.curve import Curve


class CurvatureTrack:
    """Piecewise-constant κ_y, κ_p on cells ``(edges[i], edges[i+1]]``."""

    def __init__(
        self,
        edges: ArrayLike,
        kappa_y: ArrayLike,
        kappa_p: ArrayLike,
        capacity: int = 4096,
    ):
        e = np.asarray(edges, dtype=float)
        ky = np.asarray(kappa_y, dtype=float)
        kp = np.asarray(kappa_p, dtype=float)
        if e.ndim != 1 or e.size < 2 or ky.shape != (e.size - 1,) or kp.shape != ky.shape:
            raise SnakeshapeError("track needs m+1 edges and m values of kappa_y and kappa_p")
        if np.any(np.diff(e) <= 0):
            raise SnakeshapeError("track edges must be strictly increasing")
        require_finite("track edges", e)
        require_finite("kappa_y", ky)
        require_finite("kappa_p", kp)
        cap = max(capacity, 2 * e.size)
        self._e = np.empty(cap)
        self._ky = np.empty(cap)
        self._kp = np.empty(cap)
        self._fy = np.empty(cap)
        self._fp = np.empty(cap)
        m = ky.size
        self._lo, self._hi = 0, m  # cells lo..hi-1, edges lo..hi
        self._e[: m + 1] = e
        self._ky[:m] = ky
        self._kp[:m] = kp
        d = np.diff(e)
        self._fy[0] = 0.0
        self._fp[0] = 0.0
        np.cumsum(ky * d, out=self._fy[1 : m + 1])
        np.cumsum(kp * d, out=self._fp[1 : m + 1])

    # ------------------------------------------------------------ builders
    @classmethod
    def constant(cls, s0: float, s1: float, kappa_y: float = 0.0, kappa_p: float = 0.0):
        """One cell of constant curvature on ``(s0, s1]``."""
        return cls([s0, s1], [kappa_y], [kappa_p])

    @classmethod
    def from_curve(cls, curve: Curve, s0: float, s1: float, ds: float) -> CurvatureTrack:
        """Sample ``curve`` on ``[s0, s1]`` with cells no wider than ``ds``.

        Constant pieces are copied exactly; other pieces get each cell's exact mean,
        so window integrals agree with the curve at every cell edge.
        """
        require_positive("ds", ds)
        if not s1 > s0:
            raise SnakeshapeError(f"track range needs s1 > s0, got ({s0}, {s1})")
        cuts = [s0, *[x for x in curve.edges if s0 < x < s1], s1]
        edges: list[float] = [s0]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            mid = 0.5 * (a + b)
            i = int(np.clip(np.searchsorted(curve.edges, mid) - 1, 0, len(curve.pieces) - 1))
            inside = curve.edges[0] <= mid <= curve.edges[-1]
            const = not callable(curve.roll) and (curve.pieces[i].is_constant or not inside)
            m = 1 if const else int(np.ceil((b - a) / ds))
            edges.extend(np.linspace(a, b, m + 1)[1:])
        e = np.array(edges)
        iy, ip = curve.window_integrals(e[:-1], e[1:])
        d = np.diff(e)
        return cls(e, iy / d, ip / d)

    # ------------------------------------------------------------- queries
    @property
    def edges(self) -> np.ndarray:
        return self._e[self._lo : self._hi + 1]

    @property
    def values(self) -> tuple[np.ndarray, np.ndarray]:
        return self._ky[self._lo : self._hi], self._kp[self._lo : self._hi]

    @property
    def s_start(self) -> float:
        return float(self._e[self._lo])

    @property
    def s_end(self) -> float:
        return float(self._e[self._hi])

    def kappa(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        s = np.atleast_1d(np.asarray(s, dtype=float))
        e = self.edges
        i = np.clip(np.searchsorted(e, s, side="left") - 1, 0, self._hi - self._lo - 1)
        return self._ky[self._lo + i], self._kp[self._lo + i]

    def buffers(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]:
        """The store as it is: edges, integrals ∫κ_y and ∫κ_p at the edges, cell curvatures
        κ_y and κ_p, and the live range (cells ``lo..hi-1``). Views: read only."""
        return self._e, self._fy, self._fp, self._ky, self._kp, self._lo, self._hi

    def cumulative(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Running integrals ``F(s)`` (relative to an arbitrary origin), extrapolated linearly.

        Beyond the head end the curve continues with its last curvature: a virtual
        edge past the largest query (in the buffer's spare slot) lets one
        interpolation pass cover it.
        """
        s = np.asarray(s, dtype=float)
        lo, hi = self._lo, self._hi
        top = hi + 1
        if not s.size:
            return s.copy(), s.copy()
        smax = float(np.maximum.reduce(s))
        if hi + 1 < self._e.size:
            e_hi = self._e[hi]
            if smax > e_hi:
                d = smax - e_hi
                self._e[hi + 1] = smax
                self._fy[hi + 1] = self._fy[hi] + self._ky[hi - 1] * d
                self._fp[hi + 1] = self._fp[hi] + self._kp[hi - 1] * d
                top = hi + 2
        e = self._e[lo:top]
        fy = np.interp(s, e, self._fy[lo:top])
        fp = np.interp(s, e, self._fp[lo:top])
        if float(np.minimum.reduce(s)) < e[0]:
            below = s < e[0]
            fy = np.where(below, self._fy[lo] + self._ky[lo] * (s - e[0]), fy)
            fp = np.where(below, self._fp[lo] + self._kp[lo] * (s - e[0]), fp)
        if smax > e[-1]:
            above = s > e[-1]
            fy = np.where(above, self._fy[hi] + self._ky[hi - 1] * (s - self._e[hi]), fy)
            fp = np.where(above, self._fp[hi] + self._kp[hi - 1] * (s - self._e[hi]), fp)
        return fy, fp

    def window_integrals(self, lo: ArrayLike, hi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Exact (∫κ_y, ∫κ_p) over each ``[lo_i, hi_i]``."""
        fy1, fp1 = self.cumulative(hi)
        fy0, fp0 = self.cumulative(lo)
        return fy1 - fy0, fp1 - fp0

    # ------------------------------------------------------------- updates
    def write_head(self, s_new: float, kappa_y: float, kappa_p: float) -> None:
        """Write constant curvature on ``(s_end, s_new]`` (the head advancing).

        If ``s_new`` is below the current end (the head moved back first), the
        part above ``s_new`` is cut away instead. Equal consecutive values merge.
        """
        if not np.isfinite(s_new) or not (np.isfinite(kappa_y) and np.isfinite(kappa_p)):
            raise SnakeshapeError("write_head needs finite s_new, kappa_y and kappa_p")
        end = self.s_end
        if s_new <= end:
            self.truncate_after(s_new)
            return
        hi = self._hi
        if self._ky[hi - 1] == kappa_y and self._kp[hi - 1] == kappa_p:
            d = s_new - end
            self._e[hi] = s_new
            self._fy[hi] += kappa_y * d
            self._fp[hi] += kappa_p * d
            return
        if hi + 1 >= self._e.size:
            self._compact()
            hi = self._hi
        d = s_new - end
        self._ky[hi] = kappa_y
        self._kp[hi] = kappa_p
        self._e[hi + 1] = s_new
        self._fy[hi + 1] = self._fy[hi] + kappa_y * d
        self._fp[hi + 1] = self._fp[hi] + kappa_p * d
        self._hi = hi + 1

    def truncate_after(self, s: float) -> None:
        """Drop everything above ``s`` (keeps at least one cell)."""
        if s >= self.s_end:
            return
        e = self.edges
        k = int(np.searchsorted(e, s, side="left"))  # first edge ≥ s
        k = max(k, 1)
        new_hi = self._lo + k
        if s <= e[0]:
            s = e[0] + 1e-12
        # the cell ending at edge new_hi keeps its value, shortened to end at s
        d = s - self._e[new_hi - 1]
        self._e[new_hi] = s
        self._fy[new_hi] = self._fy[new_hi - 1] + self._ky[new_hi - 1] * d
        self._fp[new_hi] = self._fp[new_hi - 1] + self._kp[new_hi - 1] * d
        self._hi = new_hi

    def drop_before(self, s: float) -> None:
        """Forget cells that end at or before ``s`` (integrals are unchanged)."""
        e = self._e
        while self._hi - self._lo > 1 and e[self._lo + 1] <= s:
            self._lo += 1

    def _compact(self) -> None:
        lo, hi = self._lo, self._hi
        m = hi - lo
        if lo == 0:  # genuinely full: grow once
            for name in ("_e", "_ky", "_kp", "_fy", "_fp"):
                old = getattr(self, name)
                new = np.empty(2 * old.size)
                new[: old.size] = old
                setattr(self, name, new)
            return
        for arr in (self._e, self._fy, self._fp):
            arr[: m + 1] = arr[lo : hi + 1].copy()
        for arr in (self._ky, self._kp):
            arr[:m] = arr[lo:hi].copy()
        self._lo, self._hi = 0, m

    def copy(self) -> CurvatureTrack:
        ky, kp = self.values
        return CurvatureTrack(self.edges.copy(), ky.copy(), kp.copy(), capacity=self._e.size)
