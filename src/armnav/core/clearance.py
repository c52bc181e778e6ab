"""Obstacle geometry (MATH.md section 8), beyond the paper: distances and clearances, vectorised.

The barrier term of L_p built on it (value, exact gradient, exact Hessian) is
:mod:`armnav.terms.obstacles`; this module serves the checks and reports (scenario
validation, the result's clearance, RK4's domain check).

Link i is the segment [P_{i-1}, P_i] of eq. 1; obstacle k a disk (centre o_k, radius
R_k = radius + safety). The point-segment distance is exact: the projection of o_k on the
link's line clamped to the segment. W_ik = (d_ik^2 - R_k^2) / 2 > 0 means link i is clear.
Vectorised over leading axes; m obstacles, n links.
"""

from __future__ import annotations

import numpy as np


def closest_points(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Closest point of each link segment to each obstacle centre.

    points (..., n+1, 2) joint positions, centers (m, 2) -> (..., n, m, 2).
    """
    a = points[..., :-1, None, :]                 # (..., n, 1, 2) P_{i-1}
    u = (points[..., 1:, :] - points[..., :-1, :])[..., :, None, :]  # (..., n, 1, 2)
    uu = np.sum(u * u, axis=-1, keepdims=True)
    s = np.clip(np.sum((centers - a) * u, axis=-1, keepdims=True) / uu, 0.0, 1.0)
    return a + s * u


def distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """d_ik: distance from obstacle centre k to link i's segment. (..., n+1, 2) -> (..., n, m)."""
    q = closest_points(points, centers)
    return np.sqrt(np.sum((q - centers) ** 2, axis=-1))


def clearance_functions(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """W_ik = (d_ik^2 - R_k^2) / 2 (MATH.md section 8). (..., n+1, 2) -> (..., n, m)."""
    q = closest_points(points, centers)
    return 0.5 * (np.sum((q - centers) ** 2, axis=-1) - radii**2)


def swept_slack(p0, p1, c0, c1, radii) -> np.ndarray:
    """How far a straight move stays from contact, per link i and disk k: with every joint point
    going straight from p0 to p1 (n+1, 2) and every centre from c0 to c1 (m, 2),
    ``(d0 + d1 - D) / 2`` with d0, d1 the clearances d_ik - R_k at the two ends and D the
    larger displacement of link i's two ends relative to the centre (seen from the centre the
    link's ends move straight, and the distance to a segment changes no faster than its ends
    move). > 0 where the move cannot have touched the disk; (n, m). A fixed-step integrator's
    step whose ends are both clear can still jump over one."""
    rel = np.linalg.norm((p1 - p0)[:, None, :] - (c1 - c0)[None, :, :], axis=-1)   # (n+1, m)
    reach = np.maximum(rel[:-1], rel[1:])
    return 0.5 * (distances(p0, c0) + distances(p1, c1) - 2.0 * radii - reach)


def track(obstacles, ts) -> np.ndarray:
    """o_k(t) of every obstacle (``armnav.Obstacle``, fixed or moving, MATH.md section 11) at
    each time: ts (k,) -> (k, m, 2). The same compiled o(t) the obstacle term of L_p uses
    (:func:`armnav.terms.obstacles.center`)."""
    ts = np.ascontiguousarray(np.atleast_1d(np.asarray(ts, float)))
    if not obstacles:
        return np.zeros((ts.size, 0, 2))
    if not any(ob.moving for ob in obstacles):
        centers = np.array([ob.center for ob in obstacles], float).reshape(-1, 2)
        return np.broadcast_to(centers, (ts.size,) + centers.shape)
    from ..terms.obstacles import centers_many, motion_records
    knots, vel = zip(*(ob.knots() for ob in obstacles))
    return centers_many(motion_records(knots, np.array(vel)), len(obstacles), ts)


def centers_at(model, ts) -> np.ndarray:
    """o_k(t) of a :class:`~armnav.run.model.Model`'s obstacles at each time: (k,) -> (k, m, 2)."""
    ts = np.ascontiguousarray(np.atleast_1d(np.asarray(ts, float)))
    if model.obstacle_motion is None:
        return np.broadcast_to(model.obstacle_centers, (ts.size,) + model.obstacle_centers.shape)
    from ..terms.obstacles import centers_many, motion_records
    return centers_many(motion_records(*model.obstacle_motion), model.m, ts)


def require_static(scenario, feature: str) -> None:
    """Refuse, before any work, a scenario with a moving obstacle for a feature that treats
    obstacles as fixed (one line naming the field and the feature)."""
    for k, ob in enumerate(getattr(scenario, "obstacles", ())):
        if ob.moving:
            from ..support.errors import ScenarioError
            field = "velocity" if ob.velocity is not None else "path"
            raise ScenarioError(f"`obstacles[{k}].{field}`: {feature} does not support moving obstacles yet; "
                                f"`armnav run`, sweep, tune, physics and armnav.simulate do")


def floor_clearance(eps, beta, radii, lmax):
    """The clearance the barriers' floor certifies (MATH.md section 8, eq. 8'): L >= eps beta_k
    / W_ik, so while L <= lmax every link keeps d_ik - R_k >= sqrt(R_k^2 + 2 eps beta_k / lmax)
    - R_k. eps, lmax scalars; beta, radii (m,) the gains and R_k = radius + safety -> the
    smallest over k (inf without obstacles)."""
    beta, radii = np.asarray(beta, float), np.asarray(radii, float)
    if beta.size == 0 or not lmax > 0:
        return float("inf") if beta.size == 0 else 0.0
    w = eps * beta / lmax
    return float(np.min(2.0 * w / (np.sqrt(radii * radii + 2.0 * w) + radii)))   # = sqrt(R^2 + 2w) - R, no cancellation


def geometry_floor_clearance(eps, geometry, lmax):
    """The clearance the floor certifies for the barriers of MATH.md section 12 while L <= lmax:
    each pair's eps beta psi(W) <= L and psi(W) >= 1 / (8 W) for W <= W_c / 2, so
    W >= min(W_c / 2, eps beta / (8 lmax)); as a clearance (less the safety R, or 2 x link
    radius for the self pairs) sqrt(R^2 + 2 W) - R, the box's linear W as it is. The smallest
    over every polygon, wall, the box and the self pairs (inf with none of them). ``lmax`` a
    number (-> float) or an array of them (-> an array, each entry the same bits as alone:
    a run's modes at once)."""
    lm = np.asarray(lmax, float)
    scalar = lm.ndim == 0
    lm = lm.reshape(-1)
    rho = float(geometry.range)
    out = []
    with np.errstate(invalid="ignore", divide="ignore"):   # lmax <= 0 or NaN: 0, set below
        def squared(beta, r, rho=rho):   # W = (d^2 - R^2) / 2 with the range rho beyond R: W_c = ((R + rho)^2 - R^2) / 2
            beta, r = np.asarray(beta, float).reshape(-1, 1), np.asarray(r, float).reshape(-1, 1)
            w = np.minimum(0.25 * ((r + rho) ** 2 - r * r), eps * beta / (8.0 * lm))
            return np.min(2.0 * w / (np.sqrt(r * r + 2.0 * w) + r), axis=0)   # = sqrt(R^2 + 2w) - R, no cancellation
        if len(geometry.polygons):
            out.append(squared(geometry.polygon_beta, geometry.polygon_safety))
        if len(geometry.walls):
            out.append(squared(geometry.wall_beta, geometry.wall_safety))
        if geometry.bounds is not None:
            out.append(np.minimum(0.5 * rho, eps * geometry.bounds_beta / (8.0 * lm)))
        if geometry.self_collision:
            out.append(squared(geometry.self_beta, 2.0 * geometry.link_radius, float(geometry.self_range)))
    best = np.min(np.stack(out), axis=0) if out else np.full(lm.shape, np.inf)
    best = np.where(lm > 0, best, 0.0)
    return float(best[0]) if scalar else best


def mode_spans(mode) -> list:
    """(start, stop) index ranges of the runs of equal mode in ``mode`` (k,), in order."""
    mode = np.asarray(mode)
    if mode.size == 0:
        return []
    cut = np.flatnonzero(mode[1:] != mode[:-1]) + 1
    edges = np.concatenate([[0], cut, [mode.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


# -- walls, convex polygons, the workspace box, the arm's own links (MATH.md section 12) ------------

def point_segment_distance(p, a, b) -> np.ndarray:
    """|P - Q|, Q the nearest point of the segment [A, B] to P; broadcast over leading axes,
    (..., 2) each -> (...). Written per coordinate (a reduction over an axis of 2 is numpy's
    slow case; the same arithmetic, the same bits)."""
    p, a, b = (np.asarray(v, float) for v in (p, a, b))
    ax, ay = a[..., 0], a[..., 1]
    ux, uy = b[..., 0] - ax, b[..., 1] - ay
    wx, wy = p[..., 0] - ax, p[..., 1] - ay
    uu = ux * ux + uy * uy
    s = np.clip((wx * ux + wy * uy) / np.where(uu > 0, uu, 1.0), 0.0, 1.0)
    ex, ey = wx - s * ux, wy - s * uy
    return np.sqrt(ex * ex + ey * ey)


def crossing(a, b, c, d) -> np.ndarray:
    """Whether the segments [A, B] and [C, D] properly cross (each one's ends strictly on both
    sides of the other's line, and their boxes meet: :func:`armnav.terms.barrier.boxes_meet`
    says why): (..., 2) each -> (...) bool."""
    a, b, c, d = (np.asarray(v, float) for v in (a, b, c, d))

    def side(p, q, r):   # the sign of (q - p) x (r - p)
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    def meet(k):         # the boxes' projections on axis k overlap
        return ((np.maximum(a[..., k], b[..., k]) >= np.minimum(c[..., k], d[..., k]))
                & (np.maximum(c[..., k], d[..., k]) >= np.minimum(a[..., k], b[..., k])))
    return (side(a, b, c) * side(a, b, d) < 0) & (side(c, d, a) * side(c, d, b) < 0) & meet(0) & meet(1)


def segment_distance(a, b, c, d) -> np.ndarray:
    """The distance of the segments [A, B] and [C, D]: 0 where they cross, else the smallest of
    the four endpoint-to-segment distances (MATH.md section 12). (..., 2) each -> (...)."""
    out = np.minimum(np.minimum(point_segment_distance(a, c, d), point_segment_distance(b, c, d)),
                     np.minimum(point_segment_distance(c, a, b), point_segment_distance(d, a, b)))
    return np.where(crossing(a, b, c, d), 0.0, out)


def self_distances(points) -> np.ndarray:
    """(..., n, n) the distance between links i and j (0-based) of one arm, inf for a link and
    itself or its neighbours (|i - j| < 2, which share a joint and are left free). points
    (..., n+1, 2). Each pair is measured once (i < j, the distance is symmetric) and written
    into both triangles."""
    p = np.asarray(points, float)
    n = p.shape[-2] - 1
    i, j = np.triu_indices(n, 2)
    a, b = p[..., :-1, :], p[..., 1:, :]
    out = np.full(p.shape[:-2] + (n, n), np.inf)
    if i.size:
        d = segment_distance(a[..., i, :], b[..., i, :], a[..., j, :], b[..., j, :])
        out[..., i, j] = d
        out[..., j, i] = d
    return out


def shape_clearances(points, vertices) -> np.ndarray:
    """How far each link of an arm keeps from a convex polygon (V >= 3 vertices, either
    orientation) or a wall (V = 2), as the barriers of MATH.md section 12 see it: (..., n) link
    i's distance to the shape counted from its moving points (P_i, P_{i-1} unless it is the base,
    which may sit on a wall) and the shape's vertices against the link; 0 where a link crosses
    an edge or has a joint inside the polygon. points (..., n+1, 2), vertices (V, 2)."""
    p = np.asarray(points, float)
    v = np.asarray(vertices, float)
    a, b = p[..., :-1, None, :], p[..., 1:, None, :]                    # (..., n, 1, 2)
    ne = len(v) if len(v) >= 3 else 1
    c, e = v[:ne], np.roll(v, -1, axis=0)[:ne]                          # the edges [c, e]
    dp = np.min(point_segment_distance(p[..., :, None, :], c, e), axis=-1)   # (..., n+1) joint to shape
    if len(v) >= 3:
        dp = np.where(inside_convex(p, v), 0.0, dp)
    dv = np.min(point_segment_distance(v, a, b), axis=-1)              # (..., n) vertices to link
    cross = np.any(crossing(a, b, c, e), axis=-1)
    before = np.concatenate([np.full(dp.shape[:-1] + (1,), np.inf), dp[..., 1:-1]], axis=-1)
    return np.where(cross, 0.0, np.minimum(np.minimum(dp[..., 1:], before), dv))


def inside_convex(points, vertices) -> np.ndarray:
    """Whether each point (..., 2) lies strictly inside the convex polygon (V, 2), either
    orientation -> (...) bool."""
    p = np.asarray(points, float)
    v = np.asarray(vertices, float)
    w = np.roll(v, -1, axis=0)
    cross = ((w[:, 0] - v[:, 0]) * (p[..., None, 1] - v[:, 1])
             - (w[:, 1] - v[:, 1]) * (p[..., None, 0] - v[:, 0]))    # (..., V)
    return np.all(cross > 0, axis=-1) | np.all(cross < 0, axis=-1)


def box_clearances(points, bounds) -> np.ndarray:
    """(..., n) how far each joint P_1..P_n is inside the box [[xmin, xmax], [ymin, ymax]]
    (negative outside): the smallest of its four distances to the sides. points (..., n+1, 2)."""
    p = np.asarray(points, float)[..., 1:, :]
    (x0, x1), (y0, y1) = np.asarray(bounds, float)
    return np.minimum(np.minimum(p[..., 0] - x0, x1 - p[..., 0]), np.minimum(p[..., 1] - y0, y1 - p[..., 1]))


CULL_FIT = 1e100   # coordinates up to this: no distance overflows (terms.polygons.shape_nearest_many's culling)


def nearest_rows(gap, safe) -> tuple:
    """A clearance table's row-wise summary, (k, ...) each -> (gap (k,), safe (k,), item (k,),
    gap_at (k,)): each row's smallest gap and safe, the first place (flat within the row) where
    safe is smallest and the gap there (NumPy's min and argmin: a NaN is the smallest)."""
    k = gap.shape[0]
    gap, safe = gap.reshape(k, -1), safe.reshape(k, -1)
    item = np.argmin(safe, axis=1)
    return gap.min(axis=1), safe.min(axis=1), item, gap[np.arange(k), item]


def geometry_nearest(points, geometry) -> list:
    """:func:`geometry_gaps` of a run's poses (k, n+1, 2) (``nearest_self``) as each row's
    summary, (kind, index, gap, safe, item, gap_at) per polygon, wall, the box and the self
    pairs (:func:`nearest_rows`): what a result keeps, the same bits. The polygons and walls,
    most of the cost, are culled per link (``terms.polygons.shape_nearest_many``) when the poses
    and the shapes are finite and within CULL_FIT; else summarised from the whole table."""
    flat = np.ascontiguousarray(points, dtype=float)
    shapes = [("polygon", k, v, geometry.polygon_safety[k]) for k, v in enumerate(geometry.polygons)]
    shapes += [("wall", k, w, geometry.wall_safety[k]) for k, w in enumerate(geometry.walls)]
    scale = float(np.max(np.abs(flat), initial=0.0))
    if shapes:
        scale = max(scale, max(float(np.max(np.abs(v))) for _, _, v, _ in shapes))
    out = []
    if shapes and scale <= CULL_FIT:   # False for inf and NaN
        from ..terms.polygons import shape_nearest_many
        tol = 1e-12 * scale
        for kind, k, v, r in shapes:
            out.append((kind, k, *shape_nearest_many(flat, np.ascontiguousarray(v, dtype=float), float(r), tol)))
        return out + [(kind, k, *nearest_rows(g, sf)) for kind, k, g, sf in
                      geometry_gaps(flat, geometry, nearest_self=True, shapes=False)]
    return [(kind, k, *nearest_rows(g, sf)) for kind, k, g, sf in geometry_gaps(flat, geometry, nearest_self=True)]


def geometry_gaps(points, geometry, nearest_self=False, shapes=True) -> list:
    """Every clearance of MATH.md section 12 at the poses ``points`` (..., n+1, 2), as
    (kind, index, gap, safe) per polygon, wall, the box and the arm's own links: ``gap`` the
    distance to the thing (..., n) per link (per joint P_1..P_n for the box; (..., n, n) per
    pair of links for self-collision, minus 2 x link radius), ``safe`` that less the safety
    the controller keeps (> 0 iff the barrier's W > 0). ``geometry``: a
    :class:`~armnav.run.model.Geometry`. ``nearest_self``: the self pairs' (..., n, n) holds
    only each pose's nearest pair (the first in flat order), inf elsewhere: the same smallest
    value and the same first place of it, compiled and culled (a run's every sample, O(n^2)
    pairs each, costs no more than the run). ``shapes`` False: the box and the self pairs only."""
    out = []
    clearances = shape_clearances
    if np.ndim(points) == 3:   # a run's samples: compiled, the same bits (NumPy's cost more than the run)
        from ..terms.polygons import shape_clearances_many
        flat = np.ascontiguousarray(points, dtype=float)

        def clearances(_, v):
            return shape_clearances_many(flat, np.ascontiguousarray(v, dtype=float))
    for k, v in enumerate(geometry.polygons if shapes else ()):
        d = clearances(points, v)
        out.append(("polygon", k, d, d - geometry.polygon_safety[k]))
    for k, w in enumerate(geometry.walls if shapes else ()):
        d = clearances(points, w)
        out.append(("wall", k, d, d - geometry.wall_safety[k]))
    if geometry.bounds is not None:
        d = box_clearances(points, geometry.bounds)
        out.append(("workspace", 0, d, d))
    if geometry.self_collision and nearest_self:
        from ..terms.self_collision import nearest_many
        p = np.asarray(points, float)
        n = p.shape[-2] - 1
        flat = np.ascontiguousarray(p.reshape((-1,) + p.shape[-2:]))
        best, where = nearest_many(flat, 2.0 * geometry.link_radius)
        d = np.full((flat.shape[0], n * n), np.inf)
        d[np.arange(flat.shape[0]), where] = best
        d = d.reshape(p.shape[:-2] + (n, n))
        out.append(("self", 0, d, d))
    elif geometry.self_collision:
        d = self_distances(points) - 2.0 * geometry.link_radius
        out.append(("self", 0, d, d))
    return out


def geometry_swept_slack(p0, p1, geometry) -> list:
    """How far a straight move of every joint point from p0 to p1 (n+1, 2) stays from contact
    with each polygon, wall and the arm's own links, as :func:`swept_slack` for disks: per link
    (and per pair of links) ``(s0 + s1 - D) / 2`` with s0, s1 the safe clearances at the two ends
    and D how far the link's points move (the larger displacement of its two ends; for a pair,
    the sum of both links'): a segment's distance to a fixed convex set, or to another segment,
    changes no faster than that. > 0 where the move cannot have touched; (kind, index, slack)
    per polygon or wall ((n,)) and self ((n, n)). The box needs none: a point moving straight
    between two points inside a convex box stays inside."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    move = np.linalg.norm(p1 - p0, axis=-1)
    reach = np.maximum(move[:-1], move[1:])                       # (n,) each link's largest move
    ends = dict(((kind, k), s) for kind, k, _, s in geometry_gaps(np.stack([p0, p1]), geometry))
    out = []
    for (kind, k), s in ends.items():
        if kind == "workspace":
            continue
        d = reach[:, None] + reach[None, :] if kind == "self" else reach
        out.append((kind, k, 0.5 * (s[0] + s[1] - d)))
    return out
