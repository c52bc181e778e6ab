"""The obstacle barrier term B = sum_ik beta_k / W_ik (MATH.md section 8), beyond the paper.

Every link i (the segment [P_{i-1}, P_i] of eq. 1) keeps clear of every obstacle k (a disk,
centre o_k, radius R_k = radius + safety) through the clearance function

    W_ik = (d_ik^2 - R_k^2) / 2,    d_ik = distance from o_k to link i's segment,

and B joins the bracket of L_p (eq. 8). L_p grows without bound as any W_ik -> 0+, so a run
that starts clear stays clear while dL_p/dt <= 0.

Exact derivatives. The closest point is q = P_{i-1} + s* u, u = P_i - P_{i-1}, s* the
projection of o_k clamped to [0, 1]. With f(phi, s) = |P_{i-1} + s u - o|^2 / 2 and
d^2/2 = min_s f, a point fixed on link i moves under joint j <= i as dq/dphi_j =
rot90(q - P_{j-1}), d^2q/dphi_j dphi_l = -(q - P_{max(j,l)-1}), so (Danskin):

    dW/dphi_j        = cross(q - P_{j-1}, e),  e = q - o        (j <= i, else 0)
    d2W/dphi_j dphi_l = dq_j . dq_l - e . (q - P_{max(j,l)-1}) - [0 < s* < 1] h_j h_l / |u|^2,
                       h_j = cross(q - P_{j-1}, u) + cross(u, e)

(the last part is -f_ps f_ss^-1 f_sp, present where the projection is interior; at the
clamps q is a joint, a fixed point of the arm). B's Hessian is
sum 2 beta/W^3 dW dW^T - beta/W^2 d2W. It is dense, so with obstacles the compiled path
solves its linear systems densely (the O(n) structured solve needs a diagonal term Hessian).

Costs per obstacle: value and gradient O(n) (suffix sums over the links), the Hessian O(n^2)
(suffix sums for the point part, one rank-1 update per link for the rest).

Parameters (``pack``): ``[m, then cx, cy, R, beta for each obstacle]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_JIT)
def _closest(px, py, i, ox, oy):
    """Closest point q of link i (0-based: [P_i, P_{i+1}] in the arrays) to o, its s*, u."""
    ux = px[i + 1] - px[i]
    uy = py[i + 1] - py[i]
    uu = ux * ux + uy * uy
    s = ((ox - px[i]) * ux + (oy - py[i]) * uy) / uu
    s = min(1.0, max(0.0, s))
    return px[i] + s * ux, py[i] + s * uy, s, ux, uy, uu


@njit(**_JIT)
def value_grad(phi, px, py, tp, o, grad):
    """B (returned with min_ik W_ik) and grad += dB/dphi, O(n m).

    dB/dphi_j = sum_{i>=j,k} c_ik cross(q_ik - P_{j-1}, e_ik), c_ik = -beta_k / W_ik^2, split
    as sum c cross(q, e) - cross(P_{j-1}, sum c e): suffix sums over the links.
    """
    n = phi.shape[0]
    m = int(tp[o])
    if m == 0:
        return 0.0, np.inf
    big_b = 0.0
    wmin = np.inf
    own = 0.0
    cex = 0.0
    cey = 0.0
    for i in range(n - 1, -1, -1):
        for k in range(m):
            b = o + 1 + 4 * k
            ox, oy, rr, beta = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            qx, qy, s, ux, uy, uu = _closest(px, py, i, ox, oy)
            ex = qx - ox
            ey = qy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            wmin = min(wmin, w)
            big_b += beta / w
            c = -beta / (w * w)
            own += c * (qx * ey - qy * ex)
            cex += c * ex
            cey += c * ey
        grad[i] += own - (px[i] * cey - py[i] * cex)
    return big_b, wmin


@njit(**_JIT)
def hess_diag(phi, px, py, tp, o, diag):
    """Nothing: B's Hessian is dense (hess_dense has all of it)."""
    return


@njit(**_JIT)
def hess_dense(phi, px, py, tp, o, scale, hess):
    """hess += scale * d^2B/dphi^2 (n, n), exact (module docstring); O(n^2) per obstacle."""
    n = phi.shape[0]
    m = int(tp[o])
    if m == 0:
        return
    # suffix sums over links i >= mx of c1 (point part): c1, c1 q, c1 q.q, c1 e, c1 e.q
    s0 = 0.0
    sqx = 0.0
    sqy = 0.0
    sqq = 0.0
    sex = 0.0
    sey = 0.0
    seq = 0.0
    for i in range(n - 1, -1, -1):
        for k in range(m):
            b = o + 1 + 4 * k
            ox, oy, rr, beta = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            qx, qy, s, ux, uy, uu = _closest(px, py, i, ox, oy)
            ex = qx - ox
            ey = qy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            c1 = -beta / (w * w) * scale
            c2 = 2.0 * beta / (w * w * w) * scale
            s0 += c1
            sqx += c1 * qx
            sqy += c1 * qy
            sqq += c1 * (qx * qx + qy * qy)
            sex += c1 * ex
            sey += c1 * ey
            seq += c1 * (ex * qx + ey * qy)
            # rank-1 parts: c2 g g^T and, where the projection is interior, -c1 h h^T / |u|^2
            ce = ux * ey - uy * ex
            interior = 0.0 < s < 1.0
            ch = -c1 / uu
            for j in range(i + 1):
                gj = (qx - px[j]) * ey - (qy - py[j]) * ex
                hj = (qx - px[j]) * uy - (qy - py[j]) * ux + ce
                for l in range(j + 1):
                    gl = (qx - px[l]) * ey - (qy - py[l]) * ex
                    v = c2 * gj * gl
                    if interior:
                        hl = (qx - px[l]) * uy - (qy - py[l]) * ux + ce
                        v += ch * hj * hl
                    hess[j, l] += v
                    if l != j:
                        hess[l, j] += v
        # point part for the entries with max(j, l) = i: sum_{links >= i} c1 (dq_j . dq_l -
        # e . (q - P_i)), dq_j . dq_l = q.q - q.(P_j + P_l) + P_j . P_l
        for j in range(i + 1):
            v = (sqq - (sqx * (px[i] + px[j]) + sqy * (py[i] + py[j])) + s0 * (px[i] * px[j] + py[i] * py[j])
                 - (seq - (sex * px[i] + sey * py[i])))
            hess[i, j] += v
            if j != i:
                hess[j, i] += v


def pack(model) -> np.ndarray:
    m = model.m
    out = np.empty(1 + 4 * m)
    out[0] = m
    for k in range(m):
        out[1 + 4 * k:5 + 4 * k] = (*model.obstacle_centers[k], model.obstacle_radii[k], model.obstacle_beta[k])
    return out
