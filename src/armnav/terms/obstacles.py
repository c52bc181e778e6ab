"""The obstacle barrier term B = sum_ik beta_k / W_ik (MATH.md section 8), beyond the paper.

Every link i (the segment [P_{i-1}, P_i] of eq. 1) keeps clear of every obstacle k (a disk,
centre o_k, radius R_k = radius + safety) through the clearance function

    W_ik = (d_ik^2 - R_k^2) / 2,    d_ik = distance from o_k to link i's segment,

and B joins the bracket of L_p (eq. 8). L_p grows without bound as any W_ik -> 0+, so a run
that starts clear stays clear while dL_p/dt <= 0.

A task-space term: its gradient and Hessian are taken with respect to the joint positions
P_{i-1} = A, P_i = B of each link, and :mod:`armnav.terms.chain` turns them into joint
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

Parameters (``pack``): ``[m, then cx, cy, R, beta for each obstacle]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .chain import positions

_JIT = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """B (returned with min_ik W_ik) and gp += dB/dP_k, O(n m); grad and diag are left alone
    (a task-space term: the chain rule is :func:`armnav.terms.chain.pull_back`)."""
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
            ox, oy, rr, beta = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            sp = min(1.0, max(0.0, ((ox - ax) * ux + (oy - ay) * uy) * inv_uu))
            ex = ax + sp * ux - ox
            ey = ay + sp * uy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            if not w >= wmin:
                wmin = w
            iw = 1.0 / w
            qq = beta * iw
            big_b += qq
            c = -qq * iw
            gp[0, i] += c * (1.0 - sp) * ex
            gp[1, i] += c * (1.0 - sp) * ey
            gp[0, i + 1] += c * sp * ex
            gp[1, i + 1] += c * sp * ey
    return big_b, wmin


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """hb += scale * d^2B/dP^2 as point blocks (module docstring; layout of
    :func:`armnav.terms.chain.pull_back_hess`), exact: O(n m)."""
    n = q.shape[0]
    m = int(tp[o])
    if m == 0:
        return
    for i in range(n):
        ax, ay = px[i], py[i]
        ux = px[i + 1] - ax
        uy = py[i + 1] - ay
        uu = ux * ux + uy * uy
        inv_uu = 1.0 / uu
        for k in range(m):
            b = o + 1 + 4 * k
            ox, oy, rr, beta = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            sp = ((ox - ax) * ux + (oy - ay) * uy) * inv_uu
            interior = 0.0 < sp < 1.0
            sp = min(1.0, max(0.0, sp))
            ex = ax + sp * ux - ox
            ey = ay + sp * uy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            iw = 1.0 / w
            c1 = -beta * iw * iw * scale
            c2 = -2.0 * c1 * iw
            s0 = 1.0 - sp
            # dW over (A_x, A_y, B_x, B_y), and f_Ps where the projection is interior
            g0, g1, g2, g3 = s0 * ex, s0 * ey, sp * ex, sp * ey
            if interior:
                ch = -c1 * inv_uu
                f0, f1 = -ex + s0 * ux, -ey + s0 * uy
                f2, f3 = ex + sp * ux, ey + sp * uy
            else:
                ch = 0.0
                f0 = f1 = f2 = f3 = 0.0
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
    sp = ((ox - ax) * ux + (oy - ay) * uy) * inv_uu
    interior = 0.0 < sp < 1.0
    sp = min(1.0, max(0.0, sp))
    ex = ax + sp * ux - ox
    ey = ay + sp * uy - oy
    w = 0.5 * (ex * ex + ey * ey - rr * rr)
    iw = 1.0 / w
    c1 = -beta * iw * iw
    c2 = -2.0 * c1 * iw
    ch = -c1 * inv_uu if interior else 0.0
    return beta * iw, w, c1, c2, ch, ex, ey, ux, uy, 1.0 - sp, sp


STRIDE = 4   # pack(): per obstacle (cx, cy, R, beta) after the count


@njit(inline="always", **_JIT)
def set_center(tp, o, k, x, y):
    """Move obstacle k of the term packed at tp[o:] to (x, y) (the disks of another arm's joints)."""
    b = o + 1 + STRIDE * k
    tp[b] = x
    tp[b + 1] = y


def pack_disks(centers, radii, betas) -> np.ndarray:
    """The parameters of disks (centre, R = radius + safety, beta), as :func:`pack` lays them out."""
    m = len(radii)
    if m == 0:
        return np.zeros(0)
    out = np.empty(1 + STRIDE * m)
    out[0] = m
    for k in range(m):
        out[1 + STRIDE * k:1 + STRIDE * (k + 1)] = (centers[k][0], centers[k][1], radii[k], betas[k])
    return out


def pack(model) -> np.ndarray:
    return pack_disks(model.obstacle_centers, model.obstacle_radii, model.obstacle_beta)   # empty: inactive


@njit(cache=True, error_model="numpy")
def clearances_many(phis, base, fixed, jt, centers, radii, safety):
    """Per row of phis (k, n), the joint states of the chain (fixed, jt): min_ik (d_ik - radius_k),
    the distance from the arm to the nearest obstacle boundary, and
    min_ik (d_ik - radius_k - safety_k) (> 0 iff every W_ik > 0). -> (k,), (k,)."""
    k, n = phis.shape
    m = centers.shape[0]
    gap = np.empty(k)
    safe = np.empty(k)
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    for r in range(k):
        positions(phis[r], base[0], base[1], fixed, jt, px, py)
        g = np.inf
        sf = np.inf
        for i in range(n):
            ux = px[i + 1] - px[i]
            uy = py[i + 1] - py[i]
            uu = ux * ux + uy * uy
            for j in range(m):
                sp = min(1.0, max(0.0, ((centers[j, 0] - px[i]) * ux + (centers[j, 1] - py[i]) * uy) / uu))
                d = math.hypot(px[i] + sp * ux - centers[j, 0], py[i] + sp * uy - centers[j, 1])
                g = min(g, d - radii[j])
                sf = min(sf, d - radii[j] - safety[j])
        gap[r] = g
        safe[r] = sf
    return gap, safe
