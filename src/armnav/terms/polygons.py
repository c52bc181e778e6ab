"""The convex-polygon barrier term (MATH.md section 12), beyond the paper: every joint P_1..P_n
keeps clear of every polygon K, and every vertex of K keeps clear of every link, through

    W = (d(P_k, K)^2 - R^2) / 2   and   W = (d(V_j, [P_{i-1}, P_i])^2 - R^2) / 2,

each as beta psi(W) (:mod:`armnav.terms.barrier`, with its range). The distance of a link and a
convex polygon that do not overlap is the smallest of these (section 12), so keeping each
positive keeps the link outside; summing them is smooth where that minimum is not. A wall is the
polygon of two vertices (:mod:`armnav.terms.walls` packs it so).

A task-space term (:mod:`armnav.terms`): with Q the polygon's nearest point to P_k (one point
even where two edges tie, at their shared vertex), dW/dP_k = P_k - Q and
d2W/dP_k^2 = I - [Q interior to its edge] u u^T / |u|^2; a vertex against a link is the disk
of section 9 (:func:`armnav.terms.obstacles.closest`, :func:`~armnav.terms.obstacles.link_blocks`).
So its Hessian is point blocks only. A pair whose bounding boxes, grown by R + range, are apart
is skipped (exactly 0 there). The margin is the smallest W evaluated; a joint inside a polygon
or a link properly crossing an edge (a jumped step) makes it <= 0.

Parameters (``pack``): ``[m, then per polygon V, R, beta, k, pad, xmin, xmax, ymin, ymax,
x_1, y_1, .., x_V, y_V]`` (counter-clockwise, k = 1/W_c or 0, pad = R + range, the box of
the vertices). Cost: O(n m V) without culling.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .barrier import (_JIT, add_link_grad, barrier, boxes_meet, crossing, inverse_range, link_box, outside,
                      point_segment, point_segment_distance)
from .obstacles import closest, link_blocks

HEAD = 9   # V, R, beta, k, pad, xmin, xmax, ymin, ymax


@njit(inline="always", **_JIT)
def nearest(x, y, tp, b, nv):
    """The polygon at tp[b:] (its record) against the point (x, y): (W's d^2 signed: negative
    inside, e = P - Q, the nearest edge's (ux, uy, 1/|u|^2) and whether Q is interior to it)."""
    v0 = b + HEAD
    ne = nv if nv >= 3 else 1
    best = np.inf
    bex = bey = bux = buy = binv = 0.0
    bint = False
    inside = nv >= 3
    for e in range(ne):
        cx, cy = tp[v0 + 2 * e], tp[v0 + 2 * e + 1]
        f = (e + 1) % nv
        ux, uy = tp[v0 + 2 * f] - cx, tp[v0 + 2 * f + 1] - cy
        inv = 1.0 / (ux * ux + uy * uy)
        dd, ex, ey, interior = point_segment(x, y, cx, cy, ux, uy, inv)
        if ux * (y - cy) - uy * (x - cx) <= 0.0:
            inside = False
        if dd < best:
            best, bex, bey, bux, buy, binv, bint = dd, ex, ey, ux, uy, inv, interior
    return (-best if inside else best), bex, bey, bux, buy, binv, bint


@njit(inline="always", **_JIT)
def _apart(lo_x, hi_x, lo_y, hi_y, tp, b, pad):
    """Whether the box [lo, hi] and the polygon's box grown by pad are apart."""
    return (lo_x > tp[b + 6] + pad or hi_x < tp[b + 5] - pad
            or lo_y > tp[b + 8] + pad or hi_y < tp[b + 7] - pad)


@njit(inline="always", **_JIT)
def _arm_box(px, py, n):
    """The bounding box of P_0..P_n (x0, x1, y0, y1) and whether every coordinate is finite."""
    x0 = x1 = px[0]
    y0 = y1 = py[0]
    finite = abs(x0) < np.inf and abs(y0) < np.inf
    for p in range(1, n + 1):
        x, y = px[p], py[p]
        finite = finite and abs(x) < np.inf and abs(y) < np.inf
        x0, x1 = min(x0, x), max(x1, x)
        y0, y1 = min(y0, y), max(y1, y)
    return x0, x1, y0, y1, finite


@njit(inline="always", **_JIT)
def _arm_apart(box, tp, b, pad):
    """Whether the whole arm (its box, from :func:`_arm_box`) is so far from the shape's box that
    every joint and link test of the shape would skip it: apart by more than pad and a margin of
    1e-12 of the coordinates' size, far above the rounding by which a link's own box (start +
    (end - start), less pad) can differ from the joints' (MATH.md section 12: a term beyond its
    range is exactly 0, so skipping the shape changes nothing)."""
    x0, x1, y0, y1, finite = box
    if not finite:
        return False
    sx0, sx1, sy0, sy1 = tp[b + 5], tp[b + 6], tp[b + 7], tp[b + 8]
    tol = 1e-12 * (abs(x0) + abs(x1) + abs(y0) + abs(y1) + abs(sx0) + abs(sx1) + abs(sy0) + abs(sy1) + pad)
    return (x0 - pad - sx1 > tol or sx0 - (x1 + pad) > tol
            or y0 - pad - sy1 > tol or sy0 - (y1 + pad) > tol)


@njit(**_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """The term's value (returned with its margin) and gp += its gradient over the points."""
    n = q.shape[0]
    m = int(tp[o])
    total = 0.0
    margin = np.inf
    b = o + 1
    box = _arm_box(px, py, n)
    for _ in range(m):
        nv = int(tp[b])
        rr, beta, k, pad = tp[b + 1], tp[b + 2], tp[b + 3], tp[b + 4]
        if _arm_apart(box, tp, b, pad):   # every pair of this shape beyond its range
            b += HEAD + 2 * nv
            continue
        r2 = rr * rr
        for p in range(1, n + 1):   # the joints against the polygon
            x, y = px[p], py[p]
            if _apart(x, x, y, y, tp, b, pad):
                continue
            dd, ex, ey, _, _, _, _ = nearest(x, y, tp, b, nv)
            w = 0.5 * (dd - r2)
            if not w >= margin:
                margin = w
            v, d1, _ = barrier(w, beta, k)
            total += v
            gp[0, p] += d1 * ex
            gp[1, p] += d1 * ey
        v0 = b + HEAD
        ne = nv if nv >= 3 else 1
        for i in range(n):          # the vertices against the links
            ax, ay, ux, uy, inv_uu, lo_x, hi_x, lo_y, hi_y = link_box(px, py, i, pad)
            if _apart(lo_x, hi_x, lo_y, hi_y, tp, b, 0.0):
                continue
            for j in range(nv):
                vx, vy = tp[v0 + 2 * j], tp[v0 + 2 * j + 1]
                if outside(vx, vy, lo_x, hi_x, lo_y, hi_y):
                    continue
                w, _, ex, ey, sp, _ = closest(ax, ay, ux, uy, inv_uu, vx, vy, rr)
                if not w >= margin:
                    margin = w
                v, d1, _ = barrier(w, beta, k)
                total += v
                add_link_grad(gp, i, d1, sp, ex, ey)
            for e in range(ne):     # a jumped step: the link across an edge
                f = (e + 1) % nv
                if crossing(ax, ay, ax + ux, ay + uy, tp[v0 + 2 * e], tp[v0 + 2 * e + 1],
                            tp[v0 + 2 * f], tp[v0 + 2 * f + 1]):
                    margin = min(margin, -0.5 * r2)
        b += HEAD + 2 * nv
    return total, margin


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """hb += scale * the term's Hessian over the points (blocks of :mod:`armnav.terms`)."""
    n = q.shape[0]
    m = int(tp[o])
    b = o + 1
    box = _arm_box(px, py, n)
    for _ in range(m):
        nv = int(tp[b])
        rr, beta, k, pad = tp[b + 1], tp[b + 2] * scale, tp[b + 3], tp[b + 4]
        if _arm_apart(box, tp, b, pad):
            b += HEAD + 2 * nv
            continue
        for p in range(1, n + 1):
            x, y = px[p], py[p]
            if _apart(x, x, y, y, tp, b, pad):
                continue
            dd, ex, ey, ux, uy, inv, interior = nearest(x, y, tp, b, nv)
            _, d1, d2 = barrier(0.5 * (dd - rr * rr), beta, k)
            hi = d1 * inv if interior else 0.0   # d2W = I - [interior] u u^T / |u|^2
            hb[p, 0] += d2 * ex * ex + d1 - hi * ux * ux
            hb[p, 1] += d2 * ex * ey - hi * ux * uy
            hb[p, 2] += d2 * ey * ey + d1 - hi * uy * uy
        v0 = b + HEAD
        for i in range(n):
            ax, ay, ux, uy, inv_uu, lo_x, hi_x, lo_y, hi_y = link_box(px, py, i, pad)
            if _apart(lo_x, hi_x, lo_y, hi_y, tp, b, 0.0):
                continue
            for j in range(nv):
                vx, vy = tp[v0 + 2 * j], tp[v0 + 2 * j + 1]
                if outside(vx, vy, lo_x, hi_x, lo_y, hi_y):
                    continue
                w, _, ex, ey, sp, interior = closest(ax, ay, ux, uy, inv_uu, vx, vy, rr)
                _, d1, d2 = barrier(w, beta, k)
                link_blocks(i, d1, d2, -d1 * inv_uu if interior else 0.0, ex, ey, ux, uy, 1.0 - sp, sp, hb)
        b += HEAD + 2 * nv


_CCW_MEMO: dict = {}   # vertices' (shape, bytes) -> their counter-clockwise copy (read-only)
_CCW_MEMO_MAX = 4096


def convex_ccw(vertices) -> np.ndarray:
    """The vertices (V, 2), V >= 3, counter-clockwise; ValueError naming what is wrong when they
    are not a convex polygon (a repeated vertex, three in a line, a turn the other way, or a
    polygon that winds round more than once). A pure function of the vertices' values,
    remembered: the scenario checks each polygon when it is built, and every run packs it
    again (its ~15 NumPy calls cost ~0.1 ms a polygon, a tenth of the paper example's run)."""
    v = np.asarray(vertices, float)
    key = (v.shape, v.tobytes())
    got = _CCW_MEMO.get(key)
    if got is None:
        got = _convex_ccw(v).copy()
        got.flags.writeable = False
        if len(_CCW_MEMO) >= _CCW_MEMO_MAX:
            _CCW_MEMO.clear()
        _CCW_MEMO[key] = got
    return got.copy()


def _convex_ccw(v) -> np.ndarray:
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
        raise ValueError(f"a polygon needs 3 or more finite [x, y] vertices, got {v.tolist()!r}")
    d = np.roll(v, -1, axis=0) - v
    with np.errstate(over="ignore"):   # far out, the edges overflow: then the test below says so
        d = d / np.max(np.abs(d))      # the tests are of signs and ratios: scaled, no square overflows
    if not np.all(np.isfinite(d)):
        raise ValueError(f"a polygon's edges must be finite in float64 (they overflow), got {v.tolist()!r}")
    turn = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    if np.any(np.abs(turn) <= 1e-12):
        raise ValueError(f"a polygon's vertices must not repeat or lie three in a line, got {v.tolist()!r}")
    if not (np.all(turn > 0) or np.all(turn < 0)):
        raise ValueError(f"a polygon must be convex, got {v.tolist()!r}")
    nxt = np.roll(d, -1, axis=0)
    exterior = np.arctan2(turn, d[:, 0] * nxt[:, 0] + d[:, 1] * nxt[:, 1])   # the turn at each vertex
    if abs(abs(float(np.sum(exterior))) - 2 * np.pi) > 1e-6:
        raise ValueError(f"a polygon must not cross itself (it winds round more than once), got {v.tolist()!r}")
    if np.all(turn < 0):
        v = v[::-1].copy()
    return v


def records(shapes, radius, beta, rho) -> np.ndarray:
    """Packed records of ``pack`` for vertex arrays (V, 2) (V = 2: a segment, else convex and
    counter-clockwise), one R (safety) and beta each, one range rho (inf: none)."""
    out = [np.array([float(len(shapes))])]
    for v, rr, bb in zip(shapes, np.broadcast_to(radius, (len(shapes),)), np.broadcast_to(beta, (len(shapes),))):
        v = np.asarray(v, float)
        k = inverse_range(float(rho), float(rr))
        out.append(np.array([v.shape[0], rr, bb, k, rr + rho, v[:, 0].min(), v[:, 0].max(),
                             v[:, 1].min(), v[:, 1].max()], float))
        out.append(v.ravel())
    return np.concatenate(out)


def pack(polygons, safety=0.0, beta=1.0, rho=np.inf) -> np.ndarray:
    """The term's parameters for convex polygons (each (V, 2), either orientation); empty
    (inactive) if none."""
    if len(polygons) == 0:
        return np.zeros(0)
    return records([convex_ccw(v) for v in polygons], safety, beta, rho)


# -- the run's clearances (the result's, not the controller's) ----------------------------------

@njit(inline="always", **_JIT)
def _side(p0, p1, q0, q1, r0, r1):   # the sign of (q - p) x (r - p), as core.clearance.inside_convex
    return (q0 - p0) * (r1 - p1) - (q1 - p1) * (r0 - p0)


@njit(inline="always", **_JIT)
def _inside(px, py, vertices, nv):
    """Whether (px, py) is strictly inside the convex polygon (nv >= 3 vertices, either
    orientation), as core.clearance.inside_convex decides it (done at the first side that
    settles it)."""
    pos, neg = True, True
    for t in range(nv):
        u = (t + 1) % nv
        c = _side(vertices[t, 0], vertices[t, 1], vertices[u, 0], vertices[u, 1], px, py)
        pos = pos and c > 0
        neg = neg and c < 0
        if not (pos or neg):
            return False
    return True


@njit(cache=True, error_model="numpy")
def shape_clearances_many(points, vertices):
    """:func:`armnav.core.clearance.shape_clearances` of every pose at once, compiled (the same
    bits): points (k, n+1, 2), vertices (V, 2) -> (k, n). A run's every sample against a polygon
    or a wall, which in NumPy cost more than the run itself."""
    k, m = points.shape[0], points.shape[1]
    n = m - 1
    nv = vertices.shape[0]
    ne = nv if nv >= 3 else 1
    out = np.empty((k, n))
    dp = np.empty(m)
    for s in range(k):
        for j in range(m):   # each joint to the shape, 0 inside a polygon
            px, py = points[s, j, 0], points[s, j, 1]
            d = np.inf
            for t in range(ne):
                u = (t + 1) % nv
                d = min(d, point_segment_distance(px, py, vertices[t, 0], vertices[t, 1], vertices[u, 0], vertices[u, 1]))
            if nv >= 3 and _inside(px, py, vertices, nv):
                d = 0.0
            dp[j] = d
        for i in range(n):   # link i: its moving ends, the shape's vertices against it, a crossing
            ax, ay, bx, by = points[s, i, 0], points[s, i, 1], points[s, i + 1, 0], points[s, i + 1, 1]
            dv = np.inf
            for t in range(nv):
                dv = min(dv, point_segment_distance(vertices[t, 0], vertices[t, 1], ax, ay, bx, by))
            cross = False
            for t in range(ne):
                u = (t + 1) % nv
                c0, c1, e0, e1 = vertices[t, 0], vertices[t, 1], vertices[u, 0], vertices[u, 1]
                if crossing(ax, ay, bx, by, c0, c1, e0, e1):
                    cross = True
            before = dp[i] if i >= 1 else np.inf
            out[s, i] = 0.0 if cross else min(min(dp[i + 1], before), dv)
    return out


@njit(inline="always", **_JIT)
def _joint_gap(points, s, j, vertices, ne, nv):
    """Joint j of pose s to the shape's edges (shape_clearances_many's dp before its inside test)."""
    px, py = points[s, j, 0], points[s, j, 1]
    d = np.inf
    for t in range(ne):
        u = (t + 1) % nv
        d = min(d, point_segment_distance(px, py, vertices[t, 0], vertices[t, 1], vertices[u, 0], vertices[u, 1]))
    return d


@njit(cache=True, error_model="numpy")
def shape_nearest_many(points, vertices, safety, tol):
    """Per pose, what a run's result keeps of :func:`shape_clearances_many`'s row (k, n): its
    smallest value, the smallest of the row less ``safety``, the first link where that is
    smallest and the link's clearance there -> (gap, safe, item, gap_at), (k,) each: the same
    bits as NumPy's min, min and argmin of the table and ``safe = gap - safety``.

    Culled, for finite poses and shapes with coordinates up to 1e100 (the caller's check; ``tol``
    = 1e-12 times their largest magnitude): link i's computed clearance is a minimum of computed
    point-to-segment distances between a point of the link's bounding box and one of the shape's
    box (or 0 by a sign test), each within 30 eps of that magnitude of the true distance of two
    points of the boxes, so at least b_i = (the distance of the boxes) - tol. A link with
    b_i - safety > (the smallest clearance found so far) - safety is then neither the row's
    minimum nor tied with it once ``safety`` is taken off (x - safety rounds monotonically in x),
    and its distances are skipped. The sign tests (a joint inside a polygon, a link crossing an
    edge: clearance 0) run for every link: near-degenerate ones are not bounded by the boxes."""
    k, m = points.shape[0], points.shape[1]
    n = m - 1
    nv = vertices.shape[0]
    ne = nv if nv >= 3 else 1
    vx0, vx1, vy0, vy1 = np.inf, -np.inf, np.inf, -np.inf
    for t in range(nv):
        vx0, vx1 = min(vx0, vertices[t, 0]), max(vx1, vertices[t, 0])
        vy0, vy1 = min(vy0, vertices[t, 1]), max(vy1, vertices[t, 1])
    gap, safe, gap_at = np.empty(k), np.empty(k), np.empty(k)
    item = np.empty(k, np.int64)
    inside = np.zeros(m, np.bool_)
    dp = np.empty(m)
    known = np.zeros(m, np.bool_)
    bound, d, side = np.empty(n), np.empty(n), np.empty(nv)
    zero, seen = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    for s in range(k):
        for j in range(m):   # shape_clearances_many's inside test, every joint
            known[j] = False
            inside[j] = nv >= 3 and _inside(points[s, j, 0], points[s, j, 1], vertices, nv)
        first, low = 0, np.inf
        for i in range(n):   # barrier.crossing of every link and edge, and each link's bound
            ax, ay, bx, by = points[s, i, 0], points[s, i, 1], points[s, i + 1, 0], points[s, i + 1, 1]
            for t in range(nv):   # crossing's d1, d2: each vertex's side of the link's line, once
                side[t] = (bx - ax) * (vertices[t, 1] - ay) - (by - ay) * (vertices[t, 0] - ax)
            cross = False
            for t in range(ne):
                u = (t + 1) % nv
                if side[t] * side[u] < 0.0:   # the edge straddles the line: does the link straddle the edge's?
                    cx, cy, dx, dy = vertices[t, 0], vertices[t, 1], vertices[u, 0], vertices[u, 1]
                    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
                    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
                    if d3 * d4 < 0.0 and boxes_meet(ax, ay, bx, by, cx, cy, dx, dy):
                        cross = True
                        break
            zero[i] = cross or inside[i + 1] or (i >= 1 and inside[i])
            seen[i] = False
            gx = max(max(vx0 - max(ax, bx), min(ax, bx) - vx1), 0.0)   # the boxes' gaps
            gy = max(max(vy0 - max(ay, by), min(ay, by) - vy1), 0.0)
            b = math.sqrt(gx * gx + gy * gy) - tol
            bound[i] = -np.inf if zero[i] else b
            if bound[i] < low:
                first, low = i, bound[i]
        best = np.inf
        for r in range(n + 1):   # the most promising link first, then the rest in order
            i = first if r == 0 else r - 1
            if (r > 0 and i == first) or (bound[i] - safety > best - safety):
                continue
            if zero[i]:
                v = 0.0
            else:
                ax, ay, bx, by = points[s, i, 0], points[s, i, 1], points[s, i + 1, 0], points[s, i + 1, 1]
                dv = np.inf
                for t in range(nv):
                    dv = min(dv, point_segment_distance(vertices[t, 0], vertices[t, 1], ax, ay, bx, by))
                for j in (i, i + 1):
                    if j >= 1 and not known[j]:
                        dp[j] = _joint_gap(points, s, j, vertices, ne, nv)
                        known[j] = True
                before = dp[i] if i >= 1 else np.inf
                v = min(min(dp[i + 1], before), dv)
            d[i], seen[i] = v, True
            best = min(best, v)
        g, sf, at = np.inf, np.inf, 0
        for i in range(n):
            if seen[i]:
                g = min(g, d[i])
                if d[i] - safety < sf:
                    sf, at = d[i] - safety, i
        gap[s], safe[s], item[s], gap_at[s] = g, sf, at, d[at]
    return gap, safe, item, gap_at
