"""The compiled chain (numba): joint positions, their derivatives, and the one chain rule.

Joint j (0-based here) is revolute (``jt[j] == 0``: q_j is its relative angle, ``fixed[j]``
its link's length) or prismatic (``jt[j] == 1``: q_j is the length, ``fixed[j]`` the fixed
relative angle); the codes are :data:`armnav.chain.JOINT_TYPES`' (MATH.md section 10). An
empty ``jt`` means all revolute: the paper's arm, whose loops then test no joint type (the
fast path; ``Model.jt``).
Points are P_0 = base .. P_n = X (eq. 1). Joint j moves the points P_k, k > j:

    dP_k/dq_j = rot90(P_k - P_j)   (revolute, eq. 2's lever)
              = u_j                 (prismatic: the link's unit vector)

and their second derivatives are, for j <= l and k > l,

    d2P_k/dq_j dq_l = rho_j * ( -(P_k - P_l)   if l is revolute
                               rot90(u_l)      if l is prismatic ),

rho_j = 1 if joint j is revolute, else 0 (a prismatic joint only translates what follows
it). A task-space term g(P_0..P_n) gives its gradient g_k = dg/dP_k and its Hessian as
blocks between neighbouring points (every term here depends on P through the links
[P_{k-1}, P_k]); this module turns them into joint space, once, for every term:

    dg/dq_j         = sum_{k>j} g_k . dP_k/dq_j                                 (pull_back)
    d2g/dq_j dq_l   = sum_{k,k'} dP_k/dq_j . H_kk' dP_k'/dq_l                   (pull_back_hess)
                      - rho_min(j,l) w_max(j,l),                                (pull_back_w)
    w_l = -sum_{k>l} g_k . d2P_k/dq_j dq_l / rho_j  (revolute l: sum g_k . (P_k - P_l);
                                                     prismatic l: -cross(u_l, sum g_k))

all O(n) (the gradient, w) or O(n^2) (the Hessian) with suffix sums over the points. The
same -rho_min w_max form is how :mod:`armnav.terms.compose` writes the end effector's
second derivative (the all-revolute W_ij = w_max(i,j) of the structured solve).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)


@njit(inline="always", **_JIT)
def positions(q, bx, by, fixed, jt, px, py):
    """Joint positions P_0..P_n (eq. 1) of the states q (n,) into px, py (n+1,)."""
    n = q.shape[0]
    px[0] = bx
    py[0] = by
    head = 0.0
    if jt.shape[0] == 0:
        for i in range(n):
            head += q[i]
            px[i + 1] = px[i] + fixed[i] * math.cos(head)
            py[i + 1] = py[i] + fixed[i] * math.sin(head)
        return
    for i in range(n):
        if jt[i] == 0:
            head += q[i]
            ln = fixed[i]
        else:
            head += fixed[i]
            ln = q[i]
        px[i + 1] = px[i] + ln * math.cos(head)
        py[i + 1] = py[i] + ln * math.sin(head)


@njit(inline="always", **_JIT)
def column(j, q, jt, px, py, xx, xy):
    """dP/dq_j of a point (xx, xy) beyond joint j: rot90(P - P_j) or u_j."""
    if jt.shape[0] == 0 or jt[j] == 0:
        return -(xy - py[j]), xx - px[j]
    return (px[j + 1] - px[j]) / q[j], (py[j + 1] - py[j]) / q[j]


@njit(**_JIT)
def pull_back(q, jt, px, py, gp, grad):
    """grad += dg/dq from the task-space gradient g_k = (gp[0, k], gp[1, k]), k = 0..n. O(n)."""
    n = q.shape[0]
    sx = 0.0
    sy = 0.0
    sc = 0.0
    for j in range(n - 1, -1, -1):
        k = j + 1
        sx += gp[0, k]
        sy += gp[1, k]
        sc += px[k] * gp[1, k] - py[k] * gp[0, k]
        if jt.shape[0] == 0 or jt[j] == 0:   # sum_k cross(P_k - P_j, g_k)
            grad[j] += sc - (px[j] * sy - py[j] * sx)
        else:            # u_j . sum_k g_k
            grad[j] += ((px[k] - px[j]) * sx + (py[k] - py[j]) * sy) / q[j]


@njit(**_JIT)
def pull_back_w(q, jt, px, py, gp, scale, w):
    """w += scale * w_l of the module docstring (the task-space terms' part of the second
    derivative of the positions). O(n)."""
    n = q.shape[0]
    sx = 0.0
    sy = 0.0
    sd = 0.0
    for j in range(n - 1, -1, -1):
        k = j + 1
        sx += gp[0, k]
        sy += gp[1, k]
        sd += px[k] * gp[0, k] + py[k] * gp[1, k]
        if jt.shape[0] == 0 or jt[j] == 0:   # sum_k g_k . (P_k - P_j)
            w[j] += scale * (sd - (px[j] * sx + py[j] * sy))
        else:            # -cross(u_j, sum_k g_k)
            ux = (px[k] - px[j]) / q[j]
            uy = (py[k] - py[j]) / q[j]
            w[j] -= scale * (ux * sy - uy * sx)


@njit(**_JIT)
def pull_back_hess(q, jt, px, py, hb, scale, out, yb):
    """out += scale * D^T H D: H the task-space Hessian over the points, as blocks hb (n+1, 7):
    hb[k, 0:3] = (xx, xy, yy) of d2g/dP_k^2 and hb[k, 3:7] = (xx, xy, yx, yy) of
    d2g/dP_k dP_{k-1} (first letter: P_k's coordinate); D = dP/dq. yb (2, n+1) is work. O(n^2): for each column l, Y = H D_l point by point, then suffix sums."""
    n = q.shape[0]
    for l in range(n):
        # D_kl for the points k > l, Y_k = sum_k' H_kk' D_k'l (k' in k-1, k, k+1)
        for k in range(n + 1):
            yb[0, k] = 0.0
            yb[1, k] = 0.0
        for k in range(l + 1, n + 1):
            dx, dy = column(l, q, jt, px, py, px[k], py[k])
            yb[0, k] += hb[k, 0] * dx + hb[k, 1] * dy
            yb[1, k] += hb[k, 1] * dx + hb[k, 2] * dy
            if k < n:   # H_{k+1,k} D_k
                yb[0, k + 1] += hb[k + 1, 3] * dx + hb[k + 1, 4] * dy
                yb[1, k + 1] += hb[k + 1, 5] * dx + hb[k + 1, 6] * dy
            # H_{k-1,k} D_k = ho[k]^T D_k
            yb[0, k - 1] += hb[k, 3] * dx + hb[k, 5] * dy
            yb[1, k - 1] += hb[k, 4] * dx + hb[k, 6] * dy
        sx = 0.0
        sy = 0.0
        sc = 0.0
        for j in range(n - 1, -1, -1):
            k = j + 1
            sx += yb[0, k]
            sy += yb[1, k]
            sc += px[k] * yb[1, k] - py[k] * yb[0, k]
            if jt.shape[0] == 0 or jt[j] == 0:
                v = sc - (px[j] * sy - py[j] * sx)
            else:
                v = ((px[k] - px[j]) * sx + (py[k] - py[j]) * sy) / q[j]
            out[j, l] += scale * v


@njit(**_JIT)
def all_revolute(jt):
    """Whether every joint is revolute (an empty jt: all revolute)."""
    for i in range(jt.shape[0]):
        if jt[i] != 0:
            return False
    return True
