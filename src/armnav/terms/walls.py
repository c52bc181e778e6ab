"""The wall barrier term (MATH.md section 12): a wall is a segment [C, D], the polygon of two
vertices and one edge, so its value, gradient and Hessian are :mod:`armnav.terms.polygons`'
(every joint P_1..P_n against the segment, both ends against every link, each as beta psi(W)
with its range). Only the packing differs: no convexity, no inside. Walls given as a polyline
(the horn's channel) share their ends: such an end is a vertex of both, so it is kept from each
link twice (twice the weight there, the same domain).

Parameters (``pack``): those of :mod:`armnav.terms.polygons`, V = 2 per wall.
"""

from __future__ import annotations

import numpy as np

from .polygons import hess_dense, records, value_grad   # noqa: F401  (the term's two functions)


def segments(walls) -> np.ndarray:
    """The walls as an (m, 2, 2) array; ValueError for a wall that is not two distinct finite points."""
    out = []
    for w in walls:
        s = np.asarray(w, float)
        if s.shape != (2, 2) or not np.all(np.isfinite(s)):
            raise ValueError(f"a wall is two [x, y] points, got {np.asarray(w).tolist()!r}")
        if np.hypot(*(s[1] - s[0])) <= 1e-12 * max(1.0, float(np.max(np.abs(s)))):
            raise ValueError(f"a wall must have a length > 0, got {s.tolist()!r}")
        out.append(s)
    return np.array(out).reshape(-1, 2, 2)


def pack(walls, safety=0.0, beta=1.0, rho=np.inf) -> np.ndarray:
    """The term's parameters for wall segments ((2, 2) each); empty (inactive) if none."""
    s = segments(walls)
    if s.shape[0] == 0:
        return np.zeros(0)
    return records(list(s), safety, beta, rho)
