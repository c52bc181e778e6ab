"""The workspace-box barrier term (MATH.md section 12): every joint P_1..P_n stays inside the
box [xmin, xmax] x [ymin, ymax] (convex: then every link does; the base may sit on its edge),
through four linear clearances per joint,

    W = P_x - xmin - R,  xmax - P_x - R,  P_y - ymin - R,  ymax - P_y - R,

each as beta psi(W) with its range (:mod:`armnav.terms.barrier`, W_c = the range). dW/dP is
a unit vector and d2W = 0, so the Hessian is psi'' on one diagonal entry of a point block. A
side farther than the range costs a subtraction. Task space, O(n).

Parameters (``pack``): ``[xmin, xmax, ymin, ymax, R, beta, k]`` (k = 1/range or 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .barrier import _JIT, barrier, inverse_range


@njit(inline="always", **_JIT)
def _side(w, sign, beta, k, gp, axis, p):
    v, d1, _ = barrier(w, beta, k)
    gp[axis, p] += sign * d1
    return v


@njit(**_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """The term's value (with the smallest W) and gp += its gradient over the points."""
    n = q.shape[0]
    x0, x1, y0, y1, rr, beta, k = tp[o], tp[o + 1], tp[o + 2], tp[o + 3], tp[o + 4], tp[o + 5], tp[o + 6]
    total = 0.0
    margin = np.inf
    for p in range(1, n + 1):
        wl, wr = px[p] - x0 - rr, x1 - px[p] - rr
        wb, wt = py[p] - y0 - rr, y1 - py[p] - rr
        margin = min(margin, wl, wr, wb, wt)
        total += (_side(wl, 1.0, beta, k, gp, 0, p) + _side(wr, -1.0, beta, k, gp, 0, p)
                  + _side(wb, 1.0, beta, k, gp, 1, p) + _side(wt, -1.0, beta, k, gp, 1, p))
    return total, margin


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """hb += scale * the term's Hessian over the points (diagonal entries xx, yy)."""
    n = q.shape[0]
    x0, x1, y0, y1, rr, beta, k = tp[o], tp[o + 1], tp[o + 2], tp[o + 3], tp[o + 4], tp[o + 5] * scale, tp[o + 6]
    for p in range(1, n + 1):
        hb[p, 0] += barrier(px[p] - x0 - rr, beta, k)[2] + barrier(x1 - px[p] - rr, beta, k)[2]
        hb[p, 2] += barrier(py[p] - y0 - rr, beta, k)[2] + barrier(y1 - py[p] - rr, beta, k)[2]


def pack(bounds, safety=0.0, beta=1.0, rho=np.inf) -> np.ndarray:
    """The term's parameters for bounds [[xmin, xmax], [ymin, ymax]]; empty (inactive) for None."""
    if bounds is None:
        return np.zeros(0)
    b = np.asarray(bounds, float)
    if b.shape != (2, 2) or not np.all(np.isfinite(b)) or not (b[0, 0] < b[0, 1] and b[1, 0] < b[1, 1]):
        raise ValueError(f"`bounds` must be [[xmin, xmax], [ymin, ymax]] with min < max, got {np.asarray(bounds).tolist()!r}")
    return np.array([b[0, 0], b[0, 1], b[1, 0], b[1, 1], safety, beta, inverse_range(float(rho), linear=True)])
