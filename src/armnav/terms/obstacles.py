"""The obstacle barrier term B = sum_ik beta_k / W_ik (MATH.md section 8), beyond the paper.

Every link i (the segment [P_{i-1}, P_i] of eq. 1) keeps clear of every obstacle k (a disk,
centre o_k, radius R_k = radius + safety) through the clearance function

    W_ik = (d_ik^2 - R_k^2) / 2,    d_ik = distance from o_k to link i's segment,

and B joins the bracket of L_p (eq. 8). L_p grows without bound as any W_ik -> 0+, so a run
that starts clear stays clear while dL_p/dt <= 0.

A task-space term: its gradient and Hessian are taken with respect to the joint positions
P_{i-1} = A, P_i = B of each link, and :mod:`armnav.terms.chain_rule` turns them into joint
space for any chain (a revolute joint turns what follows it, a prismatic one stretches its
link: the closest point moves with the link's length, MATH.md section 10). The closest
point is Q = (1 - s*) A + s* B, s* the projection of o_k clamped to [0, 1]; with
f(A, B, s) = |Q - o|^2 / 2 and d^2/2 = min_s f (Danskin), e = Q - o, u = B - A:

    dW/dA = (1 - s*) e,   dW/dB = s* e,
    d2W/d(A, B)^2 = f_PP - [0 < s* < 1] f_Ps f_sP / |u|^2,
    f_PP = [(1-s)^2 I, s(1-s) I; s(1-s) I, s^2 I],   f_Ps = (-e + (1 - s) u, e + s u)

(the last part is -f_ps f_ss^-1 f_sp, present where the projection is interior; at the
clamps Q is a joint). B's Hessian is sum 2 beta/W^3 dW dW^T - beta/W^2 d2W: per link a
4 x 4 block over (A, B). It is not separable in the joint states, so with obstacles the
compiled path solves its linear systems densely.

Costs: value, gradient and the blocks O(n m); the chain rule adds O(n) and O(n^2).

Moving obstacles (MATH.md section 11) are a second term of this module (``value_grad_moving``,
``hess_dense_moving``, ``pack_moving``; ``moving_obstacles`` in :data:`armnav.terms.TERMS`): the
same barrier, with the centre o_k(t) a function of the time t the term is given, computed here
(:func:`center`) so that every caller (each integrator, the proof checks, the figures) sees the
same o(t). It is piecewise linear: knots (t_j, x_j, y_j) from t = 0, linear in between, and
after the last knot o = p_last + v (t - t_last) (v = 0 for a path: it holds its last point; v
the velocity of an obstacle given one, whose single knot is its centre at t = 0). The gradient
and Hessian are over q at fixed t, as the controller needs; d/dt at fixed q, which Rodas4 needs
for a non-autonomous right-hand side, is taken by the kernel (``integrators/_rodas_kernel``).
Fixed obstacles stay in the first term, whose code knows nothing of time.

Parameters: ``pack``: ``[m, then cx, cy, R, beta for each fixed obstacle]``; ``pack_moving``:
``[m, then R, beta for each moving obstacle, then one offset per obstacle (from the term's
start) to its record [K, vx, vy, t_1, x_1, y_1, ..., t_K, x_K, y_K]]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_chain = globals().get("_CHAIN")   # kernels.clearances injects a chain built for more joint types
if _chain is None:
    from . import chain_rule as _chain

_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)
# With moving obstacles the margin is W_ik - CONTACT R_k^2 (about d_ik - R_k > CONTACT R_k):
# an obstacle that comes that close has outrun the arm, and the run ends there (a contact, the
# clearance lost) instead of integrating a squeeze of the barrier into ever smaller steps.
CONTACT = 1e-6


@njit(inline="always", **_JIT)
def center(tp, r, t):
    """o(t) and o'(t) of the motion record at tp[r:] (module docstring): linear between knots,
    o'(t) the velocity of the piece that starts at or before t (right-sided at a knot). Before
    the first knot (t < 0) a path holds its first point; one knot is a constant velocity."""
    nk = int(tp[r])
    b = r + 3
    last = b + 3 * (nk - 1)
    if nk == 1 or t >= tp[last]:
        vx, vy = tp[r + 1], tp[r + 2]
        return tp[last + 1] + vx * (t - tp[last]), tp[last + 2] + vy * (t - tp[last]), vx, vy
    if t < tp[b]:
        return tp[b + 1], tp[b + 2], 0.0, 0.0
    lo = 0
    hi = nk - 1   # t_lo <= t < t_hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tp[b + 3 * mid] <= t:
            lo = mid
        else:
            hi = mid
    j0 = b + 3 * lo
    j1 = b + 3 * hi
    span = tp[j1] - tp[j0]
    vx = (tp[j1 + 1] - tp[j0 + 1]) / span
    vy = (tp[j1 + 2] - tp[j0 + 2]) / span
    s = t - tp[j0]
    return tp[j0 + 1] + vx * s, tp[j0 + 2] + vy * s, vx, vy


@njit(inline="always", **_JIT)
def closest(ax, ay, ux, uy, inv_uu, ox, oy, rr):
    """The closest point Q of a link (from (ax, ay) along (ux, uy), inv_uu = 1/|u|^2) to a
    disk's centre o: (W = (|Q - o|^2 - rr^2) / 2, 1/W, e = Q - o, s*, whether s* is interior),
    the geometry every pair formula below starts from."""
    sp = ((ox - ax) * ux + (oy - ay) * uy) * inv_uu
    interior = 0.0 < sp < 1.0
    sp = min(1.0, max(0.0, sp))
    ex = ax + sp * ux - ox
    ey = ay + sp * uy - oy
    w = 0.5 * (ex * ex + ey * ey - rr * rr)
    return w, 1.0 / w, ex, ey, sp, interior


@njit(inline="always", **_JIT)
def link_point(ax, ay, ux, uy, inv_uu, ox, oy, rr, beta):
    """One link against one disk (o, R = rr): (psi = beta / W, W, c = dpsi/dW, e = Q - o, s*),
    so that dpsi/dA = c (1 - s*) e, dpsi/dB = c s* e and dpsi/do = -c e."""
    w, iw, ex, ey, sp, _ = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
    qq = beta * iw
    return qq, w, -qq * iw, ex, ey, sp


@njit(inline="always", **_JIT)
def _pair_value_grad(i, ax, ay, ux, uy, inv_uu, ox, oy, rr, beta, gp):
    """Link i (from (ax, ay) along (ux, uy)) against one obstacle (centre, R, beta): beta / W
    and W, and gp += its gradient over the link's ends."""
    qq, w, c, ex, ey, sp = link_point(ax, ay, ux, uy, inv_uu, ox, oy, rr, beta)
    gp[0, i] += c * (1.0 - sp) * ex
    gp[1, i] += c * (1.0 - sp) * ey
    gp[0, i + 1] += c * sp * ex
    gp[1, i + 1] += c * sp * ey
    return qq, w


@njit(**_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """B (returned with min_ik W_ik) over the fixed obstacles and gp += dB/dP_k, O(n m); grad
    and diag are left alone (a task-space term: the chain rule is
    :func:`armnav.terms.chain_rule.pull_back`)."""
    n = q.shape[0]
    m = int(tp[o])
    if m == 0:
        return 0.0, np.inf
    big_b = 0.0
    wmin = np.inf
    for i in range(n):
        ax, ay = px[i], py[i]
        ux = px[i + 1] - ax
        uy = py[i + 1] - ay
        inv_uu = 1.0 / (ux * ux + uy * uy)
        for k in range(m):
            b = o + 1 + 4 * k
            qq, w = _pair_value_grad(i, ax, ay, ux, uy, inv_uu, tp[b], tp[b + 1], tp[b + 2], tp[b + 3], gp)
            if not w >= wmin:
                wmin = w
            big_b += qq
    return big_b, wmin


@njit(**_JIT)
def value_grad_moving(t, q, px, py, tp, o, grad, diag, gp):
    """value_grad over the moving obstacles, each where it is at t (its margin less
    CONTACT R_k^2). A term of its own: with its loop inside value_grad the fixed obstacles'
    path was 1.6x slower (measured), and a time-invariant run should not pay for motion."""
    n = q.shape[0]
    m = int(tp[o])
    if m == 0:
        return 0.0, np.inf
    big_b = 0.0
    wmin = np.inf
    for k in range(m):   # each centre o_k(t) once, then every link
        rr, beta = tp[o + 1 + 2 * k], tp[o + 2 + 2 * k]
        ox, oy, _, _ = center(tp, o + int(tp[o + 1 + 2 * m + k]), t)
        for i in range(n):
            ax, ay = px[i], py[i]
            ux = px[i + 1] - ax
            uy = py[i + 1] - ay
            qq, w = _pair_value_grad(i, ax, ay, ux, uy, 1.0 / (ux * ux + uy * uy), ox, oy, rr, beta, gp)
            w -= CONTACT * rr * rr
            if not w >= wmin:
                wmin = w
            big_b += qq
    return big_b, wmin


@njit(inline="always", **_JIT)
def _pair_hess(i, ax, ay, ux, uy, inv_uu, ox, oy, rr, beta, scale, hb):
    """hb += scale * the point blocks of beta / W for link i against one obstacle."""
    w, iw, ex, ey, sp, interior = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
    c1 = -beta * iw * iw * scale
    c2 = -2.0 * c1 * iw
    ch = -c1 * inv_uu if interior else 0.0
    link_blocks(i, c1, c2, ch, ex, ey, ux, uy, 1.0 - sp, sp, hb)


@njit(inline="always", **_JIT)
def link_blocks(i, c1, c2, ch, ex, ey, ux, uy, s0, sp, hb):
    """hb += the point blocks over link i's ends A = P_i, B = P_{i+1} of one pair, from the
    pieces of :func:`segment_disk` (layout of :func:`armnav.terms.chain_rule.pull_back_hess`)."""
    # dW over (A_x, A_y, B_x, B_y), and f_Ps (its part vanishes with ch where the projection is clamped)
    g0, g1, g2, g3 = s0 * ex, s0 * ey, sp * ex, sp * ey
    f0, f1 = -ex + s0 * ux, -ey + s0 * uy
    f2, f3 = ex + sp * ux, ey + sp * uy
    aa = c1 * s0 * s0
    ab = c1 * s0 * sp
    bb = c1 * sp * sp
    hb[i, 0] += c2 * g0 * g0 + aa + ch * f0 * f0
    hb[i, 1] += c2 * g0 * g1 + ch * f0 * f1
    hb[i, 2] += c2 * g1 * g1 + aa + ch * f1 * f1
    hb[i + 1, 0] += c2 * g2 * g2 + bb + ch * f2 * f2
    hb[i + 1, 1] += c2 * g2 * g3 + ch * f2 * f3
    hb[i + 1, 2] += c2 * g3 * g3 + bb + ch * f3 * f3
    # d2/dB dA: (Bx Ax, Bx Ay, By Ax, By Ay)
    hb[i + 1, 3] += c2 * g2 * g0 + ab + ch * f2 * f0
    hb[i + 1, 4] += c2 * g2 * g1 + ch * f2 * f1
    hb[i + 1, 5] += c2 * g3 * g0 + ch * f3 * f0
    hb[i + 1, 6] += c2 * g3 * g1 + ab + ch * f3 * f1


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """hb += scale * d^2B/dP^2 as point blocks (module docstring; layout of
    :func:`armnav.terms.chain_rule.pull_back_hess`), exact: O(n m)."""
    n = q.shape[0]
    m = int(tp[o])
    if m == 0:
        return
    for i in range(n):
        ax, ay = px[i], py[i]
        ux = px[i + 1] - ax
        uy = py[i + 1] - ay
        inv_uu = 1.0 / (ux * ux + uy * uy)
        for k in range(m):
            b = o + 1 + 4 * k
            _pair_hess(i, ax, ay, ux, uy, inv_uu, tp[b], tp[b + 1], tp[b + 2], tp[b + 3], scale, hb)


@njit(**_JIT)
def hess_dense_moving(t, q, px, py, tp, o, scale, hess, hb):
    """hess_dense over the moving obstacles, each where it is at t."""
    n = q.shape[0]
    m = int(tp[o])
    if m == 0:
        return
    for k in range(m):
        rr, beta = tp[o + 1 + 2 * k], tp[o + 2 + 2 * k]
        ox, oy, _, _ = center(tp, o + int(tp[o + 1 + 2 * m + k]), t)
        for i in range(n):
            ax, ay = px[i], py[i]
            ux = px[i + 1] - ax
            uy = py[i + 1] - ay
            _pair_hess(i, ax, ay, ux, uy, 1.0 / (ux * ux + uy * uy), ox, oy, rr, beta, scale, hb)


@njit(inline="always", **_JIT)
def segment_disk(ax, ay, bx, by, ox, oy, rr, beta):
    """One pair of the barrier: psi = beta / W for the segment [A, B] and the disk (o, R = rr),
    with o free too (another arm's joint, MATH.md section 11). Returns (psi, W, c1, c2, ch,
    ex, ey, ux, uy, s0, sp): with kappa = (s0, sp, -1) over (A, B, o), e = Q - o, u = B - A,

        dpsi/dP_r = c1 kappa_r e,
        d2psi/dP_r dP_c = c2 kappa_r kappa_c e e^T + c1 kappa_r kappa_c I + ch f_r f_c^T,
        f = (-e + s0 u, e + sp u, -u)   (ch = 0 where the projection is clamped),

    the formulas of the module docstring with o's row added (f sums to 0: translation)."""
    ux = bx - ax
    uy = by - ay
    inv_uu = 1.0 / (ux * ux + uy * uy)
    w, iw, ex, ey, sp, interior = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
    c1 = -beta * iw * iw
    c2 = -2.0 * c1 * iw
    ch = -c1 * inv_uu if interior else 0.0
    return beta * iw, w, c1, c2, ch, ex, ey, ux, uy, 1.0 - sp, sp


HEAD, STRIDE = 1, 4   # pack(): [m], then per fixed obstacle (cx, cy, R, beta)


@njit(inline="always", **_JIT)
def slot(o, k):
    """Where fixed obstacle k's (cx, cy, R, beta) starts in the term packed at tp[o:]."""
    return o + HEAD + STRIDE * k


@njit(inline="always", **_JIT)
def set_center(tp, o, k, x, y):
    """Move fixed obstacle k of the term packed at tp[o:] to (x, y): the disks of another
    arm's joints, written at every evaluation (:mod:`armnav.terms.composite`)."""
    b = slot(o, k)
    tp[b] = x
    tp[b + 1] = y


def moving_mask(model) -> np.ndarray:
    """(m,) bool: which obstacles move (none unless ``model.obstacle_motion``)."""
    motion = getattr(model, "obstacle_motion", None)
    mask = np.zeros(model.m, bool)   # obstacles past the motion records (other arms' disks) are fixed
    if motion is not None:
        mask[:len(motion[0])] = [np.asarray(kn).reshape(-1, 3).shape[0] > 1 or bool(np.any(np.asarray(v) != 0.0))
                                 for kn, v in zip(*motion)]
    return mask


def pack(model) -> np.ndarray:
    """The fixed obstacles: [m, then cx, cy, R, beta of each]; empty (inactive) if none."""
    keep = np.flatnonzero(~moving_mask(model))
    if keep.size == 0:
        return np.zeros(0)   # inactive: skipped
    out = np.empty(1 + 4 * keep.size)
    out[0] = keep.size
    for j, k in enumerate(keep):
        out[1 + 4 * j:5 + 4 * j] = (*model.obstacle_centers[k], model.obstacle_radii[k], model.obstacle_beta[k])
    return out


def pack_moving(model) -> np.ndarray:
    """The moving obstacles: [m, then R, beta of each, then their motion records
    (:func:`motion_records`, offsets from the term's start)]; empty (inactive) if none."""
    keep = np.flatnonzero(moving_mask(model))
    if keep.size == 0:
        return np.zeros(0)
    head = np.empty(1 + 2 * keep.size)
    head[0] = keep.size
    for j, k in enumerate(keep):
        head[1 + 2 * j:3 + 2 * j] = model.obstacle_radii[k], model.obstacle_beta[k]
    knots, vel = model.obstacle_motion
    return np.concatenate([head, motion_records([knots[k] for k in keep], np.asarray(vel)[keep], start=head.size)])


def motion_records(knots, velocities, start: int = 0) -> np.ndarray:
    """The motion part of the parameters (module docstring): one offset per obstacle, counted
    from ``start`` entries before this block, then each record [K, vx, vy, knots...].
    knots: one (K_k, 3) array of (t, x, y) per obstacle; velocities (m, 2), after the last knot."""
    m = len(knots)
    offs = np.empty(m)
    recs = []
    at = start + m
    for k, (kn, v) in enumerate(zip(knots, velocities)):
        kn = np.asarray(kn, float).reshape(-1, 3)
        offs[k] = at
        recs.append(np.concatenate([[kn.shape[0], v[0], v[1]], kn.ravel()]))
        at += recs[-1].size
    return np.concatenate([offs] + recs)


def time_dependence(model):
    """None when every centre is fixed; else the times where o(t) has a corner (its knots
    after t = 0), at which an integrator should end a step (``Term.time_dependence`` of the
    moving obstacles' term)."""
    motion = getattr(model, "obstacle_motion", None)
    if motion is None or model.m == 0 or not moving_mask(model).any():
        return None
    times = np.concatenate([np.asarray(kn, float).reshape(-1, 3)[:, 0] for kn in motion[0]])
    return np.unique(times[times > 0.0])


@njit(cache=True, error_model="numpy")
def centers_many(rec, m, ts):
    """o_k(t) of m motion records (``motion_records(..., start=0)``) at each time: ts (k,) -> (k, m, 2)."""
    out = np.empty((ts.shape[0], m, 2))
    for j in range(ts.shape[0]):
        for k in range(m):
            ox, oy, _, _ = center(rec, int(rec[k]), ts[j])
            out[j, k, 0] = ox
            out[j, k, 1] = oy
    return out


@njit(cache=_CACHE, error_model="numpy")
def clearances_many(phis, base, fixed, jt, centers, radii, safety):
    """Per row r of phis (k, n), the joint states of the chain (fixed, jt), against the
    obstacles where they are at that row's time, centers[r] (k, m, 2): min_ik (d_ik - radius_k),
    the distance from the arm to the nearest obstacle boundary, min_ik (d_ik - radius_k -
    safety_k) (> 0 iff every W_ik > 0), and where that margin is smallest: the link i and
    the obstacle k (0-based). -> (k,), (k,), (k,), (k,)."""
    k, n = phis.shape
    m = centers.shape[1]
    gap = np.empty(k)
    safe = np.empty(k)
    link = np.zeros(k, np.int64)
    which = np.zeros(k, np.int64)
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    for r in range(k):
        _chain.positions(phis[r], base[0], base[1], fixed, jt, px, py)
        g = np.inf
        sf = np.inf
        for i in range(n):
            ux = px[i + 1] - px[i]
            uy = py[i + 1] - py[i]
            uu = ux * ux + uy * uy
            for j in range(m):
                cx, cy = centers[r, j, 0], centers[r, j, 1]
                sp = min(1.0, max(0.0, ((cx - px[i]) * ux + (cy - py[i]) * uy) / uu))
                d = math.hypot(px[i] + sp * ux - cx, py[i] + sp * uy - cy)
                g = min(g, d - radii[j])
                if d - radii[j] - safety[j] < sf:
                    sf = d - radii[j] - safety[j]
                    link[r] = i
                    which[r] = j
        gap[r] = g
        safe[r] = sf
    return gap, safe, link, which
