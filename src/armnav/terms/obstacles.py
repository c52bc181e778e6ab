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

Costs: value and gradient O(n) per obstacle (suffix sums over the links); the Hessian
O(n) per obstacle plus O(n^2) once (every part is affine in the joint positions, so it is a
3 x 3 quadratic form in (1, P_j), (1, P_l) summed over the links beyond max(j, l)).

Parameters (``pack``): ``[m, then cx, cy, R, beta for each obstacle]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_JIT)
def value_grad(phi, px, py, tp, o, grad, diag):
    """B (returned with min_ik W_ik) and grad += dB/dphi, O(n m); diag is left alone (B is
    not separable: hess_dense has its whole Hessian).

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
        ax, ay = px[i], py[i]
        ux = px[i + 1] - ax
        uy = py[i + 1] - ay
        inv_uu = 1.0 / (ux * ux + uy * uy)
        for k in range(m):
            b = o + 1 + 4 * k
            ox, oy, rr, beta = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            sp = min(1.0, max(0.0, ((ox - ax) * ux + (oy - ay) * uy) * inv_uu))
            qx = ax + sp * ux
            qy = ay + sp * uy
            ex = qx - ox
            ey = qy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            if not w >= wmin:
                wmin = w
            iw = 1.0 / w
            q = beta * iw
            big_b += q
            c = -q * iw
            own += c * (qx * ey - qy * ex)
            cex += c * ex
            cey += c * ey
        grad[i] += own - (ax * cey - ay * cex)
    return big_b, wmin


@njit(**_JIT)
def hess_dense(phi, px, py, tp, o, scale, hess):
    """hess += scale * d^2B/dphi^2 (n, n), exact (module docstring): O(n m + n^2).

    Every part of the Hessian of beta/W_ik is affine in P_j and P_l: with v_j = (1, P_j),
    dW/dphi_j = a . v_j, h_j = b . v_j and (q - P_j).(q - P_l) = v_j^T Q v_l, so the entry
    (j, l) is v_j^T S_{max(j,l)} v_l + z_{max} + eps_{max} . P_{max}, where S (3 x 3), z and
    eps are suffix sums over the links i >= max(j, l) of
    c2 a a^T - c1/|u|^2 [interior] b b^T + c1 Q, -c1 e.q and c1 e
    (c1 = -beta/W^2, c2 = 2 beta/W^3, both times scale).
    """
    n = phi.shape[0]
    m = int(tp[o])
    if m == 0:
        return
    s00 = s01 = s02 = s11 = s12 = s22 = 0.0
    z = 0.0
    epx = 0.0
    epy = 0.0
    for i in range(n - 1, -1, -1):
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
            qx = ax + sp * ux
            qy = ay + sp * uy
            ex = qx - ox
            ey = qy - oy
            w = 0.5 * (ex * ex + ey * ey - rr * rr)
            iw = 1.0 / w
            c1 = -beta * iw * iw * scale
            c2 = -2.0 * c1 * iw
            # a = (cross(q, e), -e_y, e_x): dW/dphi_j = a . v_j
            a0, a1, a2 = qx * ey - qy * ex, -ey, ex
            s00 += c2 * a0 * a0 + c1 * (qx * qx + qy * qy)
            s01 += c2 * a0 * a1 - c1 * qx
            s02 += c2 * a0 * a2 - c1 * qy
            s11 += c2 * a1 * a1 + c1
            s12 += c2 * a1 * a2
            s22 += c2 * a2 * a2 + c1
            if interior:
                # b = (cross(q, u) + cross(u, e), -u_y, u_x): h_j = b . v_j
                ch = -c1 * inv_uu
                b0, b1, b2 = qx * uy - qy * ux + ux * ey - uy * ex, -uy, ux
                s00 += ch * b0 * b0
                s01 += ch * b0 * b1
                s02 += ch * b0 * b2
                s11 += ch * b1 * b1
                s12 += ch * b1 * b2
                s22 += ch * b2 * b2
            z -= c1 * (ex * qx + ey * qy)
            epx += c1 * ex
            epy += c1 * ey
        # the entries with max(j, l) = i
        mx, my = px[i], py[i]
        t0 = s00 + s01 * mx + s02 * my
        t1 = s01 + s11 * mx + s12 * my
        t2 = s02 + s12 * mx + s22 * my
        extra = z + epx * mx + epy * my
        for j in range(i + 1):
            v = t0 + t1 * px[j] + t2 * py[j] + extra
            hess[i, j] += v
            if j != i:
                hess[j, i] += v


def pack(model) -> np.ndarray:
    m = model.m
    if m == 0:
        return np.zeros(0)   # inactive: skipped
    out = np.empty(1 + 4 * m)
    out[0] = m
    for k in range(m):
        out[1 + 4 * k:5 + 4 * k] = (*model.obstacle_centers[k], model.obstacle_radii[k], model.obstacle_beta[k])
    return out


@njit(cache=True, error_model="numpy")
def clearances_many(phis, base, lengths, centers, radii, safety):
    """Per row of phis (k, n): min_ik (d_ik - radius_k), the distance from the arm to the
    nearest obstacle boundary, and min_ik (d_ik - radius_k - safety_k) (> 0 iff every
    W_ik > 0). -> (k,), (k,)."""
    k, n = phis.shape
    m = centers.shape[0]
    gap = np.empty(k)
    safe = np.empty(k)
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    for r in range(k):
        px[0] = base[0]
        py[0] = base[1]
        head = 0.0
        for i in range(n):
            head += phis[r, i]
            px[i + 1] = px[i] + lengths[i] * math.cos(head)
            py[i + 1] = py[i] + lengths[i] * math.sin(head)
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
