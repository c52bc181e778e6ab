"""The barrier of one pair with a range (MATH.md section 12), shared by the geometric terms of
issue 26 (:mod:`~armnav.terms.polygons`, :mod:`~armnav.terms.walls`,
:mod:`~armnav.terms.workspace`, :mod:`~armnav.terms.self_collision`):

    beta psi(W),  psi(W) = (1 - k W)^3 / W  for 0 < W < W_c = 1/k,  0 beyond,

1/W less the first three terms of its Taylor series at W_c, so psi, psi' and psi'' vanish there
(C^2 at the cut-off, the exact Jacobian stays exact). k = 0 is no range: psi = 1/W, the barrier
of section 8. The clearance W of a point and a segment is section 9's.
"""

from __future__ import annotations

import math

from numba import njit

_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)


def inverse_range(rho: float, radius: float = 0.0, linear: bool = False) -> float:
    """k = 1/W_c for a clearance range rho beyond the radius R (0: no range, rho = inf):
    W_c = ((R + rho)^2 - R^2)/2 for the squared-distance clearances, W_c = rho for the box's
    linear one."""
    if not rho > 0.0:
        raise ValueError(f"`range` must be > 0 (inf: none), got {rho!r}")
    if math.isinf(rho):
        return 0.0
    return 1.0 / rho if linear else 2.0 / (rho * (2.0 * radius + rho))


@njit(inline="always", **_JIT)
def barrier(w, beta, k):
    """(beta psi(W), beta psi'(W), beta psi''(W)) at W (module docstring); (0, 0, 0) at and
    beyond the cut-off W >= 1/k."""
    if k > 0.0 and w * k >= 1.0:
        return 0.0, 0.0, 0.0
    iw = 1.0 / w
    z = 1.0 - w * k
    z2 = z * z
    return (beta * z2 * z * iw,
            -beta * (3.0 * k * z2 * iw + z2 * z * iw * iw),
            beta * (6.0 * k * k * z * iw + 6.0 * k * z2 * iw * iw + 2.0 * z2 * z * iw * iw * iw))


@njit(inline="always", **_JIT)
def point_segment(x, y, cx, cy, ux, uy, inv_uu):
    """The point (x, y) against the segment from (cx, cy) along (ux, uy) (inv_uu = 1/|u|^2):
    (|P - Q|^2, e = P - Q, whether Q is interior), Q the segment's nearest point."""
    s = ((x - cx) * ux + (y - cy) * uy) * inv_uu
    interior = 0.0 < s < 1.0
    s = min(1.0, max(0.0, s))
    ex = x - cx - s * ux
    ey = y - cy - s * uy
    return ex * ex + ey * ey, ex, ey, interior


@njit(inline="always", **_JIT)
def point_segment_distance(x, y, ax, ay, bx, by):
    """|P - Q|, Q the segment [A, B]'s nearest point to P: :func:`armnav.core.clearance.point_segment_distance`'s
    arithmetic, step for step (the same bits): the run's clearances, not the barriers'."""
    ux, uy = bx - ax, by - ay
    wx, wy = x - ax, y - ay
    uu = ux * ux + uy * uy
    s = (wx * ux + wy * uy) / (uu if uu > 0.0 else 1.0)
    s = min(max(s, 0.0), 1.0)
    ex, ey = wx - s * ux, wy - s * uy
    return math.sqrt(ex * ex + ey * ey)   # IEEE sqrt, correctly rounded: np.sqrt's bits


@njit(inline="always", **_JIT)
def crossing(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether the segments [A, B] and [C, D] properly cross (each one's ends strictly on
    both sides of the other's line, and their boxes meet): a state outside every term's
    domain, which the point barriers alone cannot see once a step has jumped it."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return d1 * d2 < 0.0 and d3 * d4 < 0.0 and boxes_meet(ax, ay, bx, by, cx, cy, dx, dy)


@njit(inline="always", **_JIT)
def boxes_meet(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether the bounding boxes of [A, B] and [C, D] meet. Two segments that cross share a
    point, so theirs do; of two collinear segments apart (a straight arm's links, a link on the
    line of a far wall) the side products are rounding, of either sign, and this is what keeps
    them from crossing (about 1 in 200 straight arms at a random heading did)."""
    return (max(ax, bx) >= min(cx, dx) and max(cx, dx) >= min(ax, bx)
            and max(ay, by) >= min(cy, dy) and max(cy, dy) >= min(ay, by))


@njit(inline="always", **_JIT)
def link_box(px, py, i, pad):
    """Link i+1 = [P_i, P_{i+1}] (0-based point i): its start, its vector u, 1/|u|^2 and its
    bounding box grown by pad (lo_x, hi_x, lo_y, hi_y), what every pair starts from."""
    ax, ay = px[i], py[i]
    ux, uy = px[i + 1] - ax, py[i + 1] - ay
    return (ax, ay, ux, uy, 1.0 / (ux * ux + uy * uy), min(ax, ax + ux) - pad, max(ax, ax + ux) + pad,
            min(ay, ay + uy) - pad, max(ay, ay + uy) + pad)


@njit(inline="always", **_JIT)
def outside(x, y, lo_x, hi_x, lo_y, hi_y):
    """Whether the point is outside the box (a culled pair)."""
    return x < lo_x or x > hi_x or y < lo_y or y > hi_y


@njit(inline="always", **_JIT)
def add_link_grad(gp, i, d1, sp, ex, ey):
    """gp += the gradient over link i's ends (points i, i+1) of a barrier whose slope in W is
    d1, for the link's closest point at s* to a point o with e = Q - o (dW/dA = (1 - s*) e,
    dW/dB = s* e, MATH.md section 9)."""
    gp[0, i] += d1 * (1.0 - sp) * ex
    gp[1, i] += d1 * (1.0 - sp) * ey
    gp[0, i + 1] += d1 * sp * ex
    gp[1, i + 1] += d1 * sp * ey
