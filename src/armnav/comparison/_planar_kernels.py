"""OMPL's validity rules and the inverse kinematics of :mod:`armnav.comparison.planar`, compiled
(a planner calls the checker for every state along every motion: NumPy's per-call overhead on a
10-link chain is ~0.3 ms, these take a microsecond). Same rules as the NumPy reference
``World.valid_reference``, which the tests hold them to."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..terms.barrier import crossing

_JIT = dict(cache=True, error_model="numpy")


@njit(**_JIT)
def points(q, base, lengths, out):
    """P_0..P_n of relative angles q into out (n+1, 2) (eq. 1)."""
    out[0, 0], out[0, 1] = base[0], base[1]
    h = 0.0
    for i in range(q.shape[0]):
        h += q[i]
        out[i + 1, 0] = out[i, 0] + lengths[i] * math.cos(h)
        out[i + 1, 1] = out[i, 1] + lengths[i] * math.sin(h)


@njit(inline="always", **_JIT)
def _side(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(**_JIT)
def valid(q, base, lengths, bounds, edges, poly_start, self_collision, pts):
    """OMPL's rules: joints P_1..P_n strictly inside ``bounds`` (xmin, xmax, ymin, ymax; NaN: no
    box), outside every convex polygon (its edges ``edges[poly_start[k]:poly_start[k+1]]``), no
    link crossing any edge (the walls are the edges after the polygons'), no two links that are
    not neighbours crossing."""
    points(q, base, lengths, pts)
    n = q.shape[0]
    if not math.isnan(bounds[0]):
        for i in range(1, n + 1):
            if not (bounds[0] < pts[i, 0] < bounds[1] and bounds[2] < pts[i, 1] < bounds[3]):
                return False
    for k in range(poly_start.shape[0] - 1):
        for i in range(1, n + 1):
            pos, neg = 0, 0
            for e in range(poly_start[k], poly_start[k + 1]):
                s = _side(edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3], pts[i, 0], pts[i, 1])
                if s > 0.0:
                    pos += 1
                elif s < 0.0:
                    neg += 1
            m = poly_start[k + 1] - poly_start[k]
            if pos == m or neg == m:
                return False
    for i in range(n):
        for e in range(edges.shape[0]):
            if crossing(pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1], edges[e, 0], edges[e, 1], edges[e, 2],
                        edges[e, 3]):
                return False
    if self_collision:
        for i in range(n):
            for j in range(i + 2, n):
                if crossing(pts[i, 0], pts[i, 1], pts[i + 1, 0], pts[i + 1, 1], pts[j, 0], pts[j, 1], pts[j + 1, 0],
                            pts[j + 1, 1]):
                    return False
    return True


@njit(**_JIT)
def ik(q, base, lengths, goal, tol, iterations, damping, pts):
    """Damped least squares on eq. (1) in place from q to within tol / 2 of goal, the joints kept
    in [-pi, pi]; whether it got there."""
    n = q.shape[0]
    for _ in range(iterations):
        points(q, base, lengths, pts)
        ex, ey = goal[0] - pts[n, 0], goal[1] - pts[n, 1]
        if math.hypot(ex, ey) <= 0.5 * tol:
            return True
        # J = [-(X - P_j)_y ; (X - P_j)_x]; step = J^T (J J^T + lam^2 I)^-1 e
        a = b = c = damping * damping
        b = 0.0
        for j in range(n):
            jx, jy = -(pts[n, 1] - pts[j, 1]), pts[n, 0] - pts[j, 0]
            a += jx * jx
            b += jx * jy
            c += jy * jy
        det = a * c - b * b
        wx, wy = (c * ex - b * ey) / det, (a * ey - b * ex) / det
        for j in range(n):
            jx, jy = -(pts[n, 1] - pts[j, 1]), pts[n, 0] - pts[j, 0]
            q[j] = min(math.pi, max(-math.pi, q[j] + jx * wx + jy * wy))
    return False
