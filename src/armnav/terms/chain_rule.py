"""The compiled chain (numba): joint positions, their derivatives, and the one chain rule.

Joint j (0-based here) has a type code ``jt[j]``, an index into the joint types of
:mod:`armnav.joints` (MATH.md section 10): its module's ``link(q_j, fixed[j])`` gives the link's
relative angle and length, affine in q_j with the rates a_j = ANGLE_RATE and b_j = LENGTH_RATE
(one of them 0: revolute-like or prismatic-like). They are composed here through fixed slots
(:func:`link`, :func:`rates`), as :mod:`armnav.terms.compose` composes the terms: direct calls,
no function pointers. An empty ``jt`` means every joint is type 0, the revolute joint: the
paper's arm, whose loops then test no joint type (the fast path; ``Model.jt``).
Points are P_0 = base .. P_n = X (eq. 1). Joint j moves the points P_k, k > j:

    dP_k/dq_j = a_j rot90(P_k - P_j) + b_j u_j     (revolute: eq. 2's lever; prismatic: u_j)

u_j the link's unit vector, and their second derivatives are, for j <= l and k > l,

    d2P_k/dq_j dq_l = a_j ( -a_l (P_k - P_l) + b_l rot90(u_l) )

(a prismatic-like joint only translates what follows it; a_l b_l = 0 leaves no extra term on
the diagonal). A task-space term g(P_0..P_n) gives its gradient g_k = dg/dP_k and its Hessian as
blocks between neighbouring points (every term here depends on P through the links
[P_{k-1}, P_k]); this module turns them into joint space, once, for every term:

    dg/dq_j         = sum_{k>j} g_k . dP_k/dq_j                                 (pull_back)
    d2g/dq_j dq_l   = sum_{k,k'} dP_k/dq_j . H_kk' dP_k'/dq_l                   (pull_back_hess)
                      - a_min(j,l) w_max(j,l),                                  (pull_back_w)
    w_l = a_l sum_{k>l} g_k . (P_k - P_l) - b_l cross(u_l, sum_{k>l} g_k)

all O(n) (the gradient, w) or O(n^2) (the Hessian) with suffix sums over the points. The
same -a_min w_max form is how :mod:`armnav.terms.compose` writes the end effector's
second derivative (the all-revolute W_ij = w_max(i,j) of the structured solve).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)

JOINTS = globals().get("_JOINTS")
if JOINTS is None:
    from ..joints import BUILTIN as JOINTS
from ..joints import MAX_TYPES

if len(JOINTS) > MAX_TYPES:
    raise ValueError(f"at most {MAX_TYPES} joint types, got {len(JOINTS)}")
_NJ = len(JOINTS)
_LINKS = tuple(njit(inline="always", **_JIT)(t.link) for t in JOINTS)
_L0, _L1, _L2, _L3, _L4, _L5, _L6, _L7 = _LINKS + (_LINKS[-1],) * (MAX_TYPES - _NJ)
# the rates of each code (compile-time constants)
_RA = tuple(float(t.angle_rate) for t in JOINTS)
_RL = tuple(float(t.length_rate) for t in JOINTS)
_KL = tuple(t.kind == "length" for t in JOINTS)   # whose state is a length (Model.prismatic)


@njit(inline="always", **_JIT)
def link(c, q, f):
    """(relative angle, length) of a link whose joint has type code c, state q, fixed parameter
    f: that type's ``link``, through its slot (the last used slot takes every code beyond)."""
    if c == 0 or _NJ == 1:
        return _L0(q, f)
    if c == 1 or _NJ == 2:
        return _L1(q, f)
    if c == 2 or _NJ == 3:
        return _L2(q, f)
    if c == 3 or _NJ == 4:
        return _L3(q, f)
    if c == 4 or _NJ == 5:
        return _L4(q, f)
    if c == 5 or _NJ == 6:
        return _L5(q, f)
    if c == 6 or _NJ == 7:
        return _L6(q, f)
    return _L7(q, f)


@njit(inline="always", **_JIT)
def rates(c):
    """(d angle/dq, d length/dq) of type code c."""
    return _RA[c], _RL[c]


@njit(inline="always", **_JIT)
def is_length(c):
    """Whether the state of a joint of type code c is a length (its KIND, :mod:`armnav.joints`)."""
    return _KL[c]


@njit(inline="always", **_JIT)
def _unit(j, q, fixed, jt, px, py):
    """Link j's unit vector u_j = (P_{j+1} - P_j) / l_j, l_j its length from its joint type's
    ``link`` (no square root; l_j > 0 in the domain)."""
    _, ln = link(jt[j], q[j], fixed[j])
    inv = 1.0 / ln
    return (px[j + 1] - px[j]) * inv, (py[j + 1] - py[j]) * inv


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
        a, ln = link(jt[i], q[i], fixed[i])
        head += a
        px[i + 1] = px[i] + ln * math.cos(head)
        py[i + 1] = py[i] + ln * math.sin(head)


@njit(inline="always", **_JIT)
def column(j, q, fixed, jt, px, py, xx, xy):
    """dP/dq_j of a point (xx, xy) beyond joint j: a_j rot90(P - P_j) + b_j u_j."""
    if jt.shape[0] == 0:
        return -(xy - py[j]), xx - px[j]
    ra, rl = rates(jt[j])
    if rl == 0.0:
        return -ra * (xy - py[j]), ra * (xx - px[j])
    ux, uy = _unit(j, q, fixed, jt, px, py)
    return rl * ux, rl * uy


@njit(**_JIT)
def pull_back(q, fixed, jt, px, py, gp, grad):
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
        if jt.shape[0] == 0:   # sum_k cross(P_k - P_j, g_k)
            grad[j] += sc - (px[j] * sy - py[j] * sx)
            continue
        ra, rl = rates(jt[j])
        if rl == 0.0:
            grad[j] += ra * (sc - (px[j] * sy - py[j] * sx))
        else:            # u_j . sum_k g_k
            ux, uy = _unit(j, q, fixed, jt, px, py)
            grad[j] += rl * (ux * sx + uy * sy)


@njit(**_JIT)
def pull_back_w(q, fixed, jt, px, py, gp, scale, w):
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
        if jt.shape[0] == 0:   # sum_k g_k . (P_k - P_j)
            w[j] += scale * (sd - (px[j] * sx + py[j] * sy))
            continue
        ra, rl = rates(jt[j])
        if rl == 0.0:
            w[j] += scale * ra * (sd - (px[j] * sx + py[j] * sy))
        else:            # -cross(u_j, sum_k g_k)
            ux, uy = _unit(j, q, fixed, jt, px, py)
            w[j] -= scale * rl * (ux * sy - uy * sx)


@njit(inline="always", **_JIT)
def all_zero(a):
    """Whether every entry of the 2-d array a is 0 (a task-space gradient or Hessian with no pair
    within range: its pull-back would add zeros, so it is skipped)."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if a[i, j] != 0.0:
                return False
    return True


@njit(**_JIT)
def pull_back_hess(q, fixed, jt, px, py, hb, scale, out, yb):
    """out += scale * D^T H D: H the task-space Hessian over the points, as blocks hb (n+1, 7):
    hb[k, 0:3] = (xx, xy, yy) of d2g/dP_k^2 and hb[k, 3:7] = (xx, xy, yx, yy) of
    d2g/dP_k dP_{k-1} (first letter: P_k's coordinate); D = dP/dq. yb (2, n+1) is work. O(n^2): for each column l, Y = H D_l point by point, then suffix sums.
    Nothing when every block is 0 (no task-space pair near: what it would add is 0)."""
    n = q.shape[0]
    if all_zero(hb):
        return
    for l in range(n):
        # D_kl for the points k > l, Y_k = sum_k' H_kk' D_k'l (k' in k-1, k, k+1)
        for k in range(n + 1):
            yb[0, k] = 0.0
            yb[1, k] = 0.0
        for k in range(l + 1, n + 1):
            dx, dy = column(l, q, fixed, jt, px, py, px[k], py[k])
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
            if jt.shape[0] == 0:
                v = sc - (px[j] * sy - py[j] * sx)
            else:
                ra, rl = rates(jt[j])
                if rl == 0.0:
                    v = ra * (sc - (px[j] * sy - py[j] * sx))
                else:
                    ux, uy = _unit(j, q, fixed, jt, px, py)
                    v = rl * (ux * sx + uy * sy)
            out[j, l] += scale * v


@njit(inline="always", **_JIT)
def all_revolute(jt):
    """Whether every joint is revolute, type 0 (an empty jt: all revolute)."""
    for i in range(jt.shape[0]):
        if jt[i] != 0:
            return False
    return True


@njit(inline="always", **_JIT)
def turn_rate(jt, j):
    """a_j, the rate at which joint j turns what follows it (1 for a revolute joint, 0 for a
    prismatic one): the factor of W_ij = a_min(i,j) w_max(i,j)."""
    if jt.shape[0] == 0:
        return 1.0
    return _RA[jt[j]]


@njit(inline="always", **_JIT)
def w_column(j, q, fixed, jt, px, py, xx, xy, gx, gy):
    """w_j of the end effector X = (xx, xy) weighted by G: a_j G . (X - P_j) - b_j cross(u_j, G)."""
    if jt.shape[0] == 0:
        return (xx - px[j]) * gx + (xy - py[j]) * gy
    ra, rl = rates(jt[j])
    if rl == 0.0:
        return ra * ((xx - px[j]) * gx + (xy - py[j]) * gy)
    ux, uy = _unit(j, q, fixed, jt, px, py)
    return -rl * (ux * gy - uy * gx)
