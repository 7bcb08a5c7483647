"""Non-negative least squares (Lawson and Hanson's active-set method).

``scipy.optimize.nnls`` solves the same problem; the core does not depend on SciPy
for one small solve a period (a few tens of unknowns), so the classic algorithm
(C. L. Lawson, R. J. Hanson, *Solving Least Squares Problems*, 1974, ch. 23) is
here, tested against exhaustive enumeration of the active sets.
"""

from __future__ import annotations

import numpy as np


def nnls(a: np.ndarray, b: np.ndarray, tol: float = 1e-10) -> tuple[np.ndarray, float]:
    """``argmin ||a x - b||`` subject to ``x ≥ 0``, and the residual norm.

    Bounded work: at most ``3 n`` inner iterations for ``n`` unknowns (the method
    converges in far fewer on well-posed problems).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[1]
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    w = a.T @ b
    budget = 3 * n
    while budget > 0 and not passive.all() and float(np.max(np.where(passive, -np.inf, w))) > tol:
        passive[int(np.argmax(np.where(passive, -np.inf, w)))] = True
        while budget > 0:
            budget -= 1
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(a[:, passive], b, rcond=None)[0]
            if bool(np.all(z[passive] > tol)):
                x = z
                break
            bad = passive & (z <= tol)
            step = x[bad] / np.maximum(x[bad] - z[bad], 1e-300)
            x = x + float(np.min(step)) * (z - x)
            passive &= x > tol
            x[~passive] = 0.0
        w = a.T @ (b - a @ x)
    return x, float(np.linalg.norm(a @ x - b))
