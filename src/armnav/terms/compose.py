"""L_p put together, once: value, exact gradient and exact Hessian over flat arrays (numba).

    L_p = F (xi + eta_p A_p + R) + eps B,   F = |X - a_p|^2 / 2,  A_p = |X - c_p|^2 / 2,
    R = sum of the terms of :data:`armnav.terms.TERMS`,  B = the task-space ones among them,

with a_p the target (eq. 8, ``attractor = "target"``) or landmark p (``"landmark"``;
in the final mode a_{h+1} = c_{h+1} = the target either way). X is the end effector (eq. 1)
and q the joint states, one per joint in chain order: an angle phi_i (revolute) or a length
l_i (prismatic, MATH.md section 10). The chain, its derivatives and the chain rule of the
task-space terms are :mod:`armnav.terms.chain_rule`.

eps B is the floor under the obstacle barriers (MATH.md section 8, eq. 8'): B is weighted by
F + eps, so L_p >= eps B wherever F vanishes; eps = FLOOR r_rho^2 / 2 (:func:`floor`), 0 leaves
eq. (8).

Gradient (eq. 11): f_i = G . J_i + F r_i + eps b_i, b = dB/dq, with J_i = dX/dq_i the end effector's column
(rot90(X - P_{i-1}), eq. 2's lever, or the link's unit vector u_i), G = grad_X L_p =
(X - a_p)(xi + eta_p A_p + R) + F eta_p (X - c_p), r = dR/dq.

Hessian: H = Jac Hx Jac^T + rj r^T + r rj^T - W + F d2R + eps d2B,  rj_i = (X - a_p) . J_i,
Hx = bracket I + eta_p ((X - a)(X - c)^T + (X - c)(X - a)^T) + F eta_p I,
W_ij = rho_min(i,j) w_max(i,j) (G . d2X/dq_i dq_j, :mod:`armnav.terms.chain_rule`):
w_m = a_m G . (X - P_{m-1}) - b_m cross(u_m, G), rho = a the rate at which a joint turns what
follows it (1 revolute, 0 prismatic: the joint type's rates, :mod:`armnav.joints`); all
revolute, W_ij = w_max(i,j). d2R is diagonal for
separable terms (``cdt`` = F diag) and dense for the others (added by :func:`full_hessian`:
joint-space ones directly, task-space ones through the chain rule).

Both the compiled Rodas4 kernel (``integrators/_rodas_kernel.py``) and the NumPy-facing
functions of :mod:`armnav.core.lyapunov` call these. The term set comes from ``TERMS`` unless
:func:`armnav.integrators.kernels.build` loaded this file afresh for another one (``_TERMS`` injected).
Every function takes the time t and passes it to the terms (a moving obstacle's centre
depends on it, MATH.md section 11); the ``*_many`` ones take one time per row.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import MAX_TERMS

_chain = globals().get("_CHAIN")   # kernels.build injects a chain built for more joint types
if _chain is None:
    from . import chain_rule as _chain

TERMS = globals().get("_TERMS")
if TERMS is None:
    from . import TERMS
_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)
_JIT_ALLOC = dict(cache=_CACHE, error_model="numpy")

VALUE_GRAD = tuple(t.value_grad for t in TERMS)
HESS_DENSE = tuple(t.hess_dense for t in TERMS)
TASK = tuple(t.space == "task" for t in TERMS)


@njit(inline="always", **_JIT)
def _no_value_grad(t, q, px, py, tp, o, grad, diag, gp):
    return 0.0, np.inf


@njit(inline="always", **_JIT)
def _no_hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    return


# The terms are called through MAX_TERMS fixed slots (empty ones do nothing and are inlined
# away): direct calls. A loop over the tuple (numba's literal_unroll) calls through function
# pointers, which made the paper example's RHS 60% slower.
if len(TERMS) > MAX_TERMS:
    raise ValueError(f"at most {MAX_TERMS} terms, got {len(TERMS)}")
_NT = len(TERMS)
_PAD = MAX_TERMS - _NT
_V0, _V1, _V2, _V3, _V4, _V5, _V6, _V7 = VALUE_GRAD + (_no_value_grad,) * _PAD
_H0, _H1, _H2, _H3, _H4, _H5, _H6, _H7 = HESS_DENSE + (_no_hess_dense,) * _PAD
# which slots hold task-space terms (compile-time constants)
_T0, _T1, _T2, _T3, _T4, _T5, _T6, _T7 = TASK + (False,) * _PAD
_ANY_TASK = any(TASK)

# prm layout, the scalars of one mode: xi, the attractor's centre a_p, the landmark's c_p,
# eta_p, the base, the barriers' floor eps
XI, AX, AY, CPX, CPY, ETA, BX, BY, EPS = range(9)
NPRM = 9
# eps = FLOOR r_rho^2 / 2: a hundredth of F at the target's rim (MATH.md section 8, eq. 8')
FLOOR = 0.01


def floor(model) -> float:
    """eps of eq. (8'), the weight of the obstacle barriers outside the factor F: FLOOR times F
    at the target's rim."""
    r = float(model.radii[-1])
    return FLOOR * 0.5 * r * r   # inf, not an error, where r^2 overflows (the scale check says so)


def mode_params(model, p: int) -> np.ndarray:
    """The packed scalars of mode p (1..h+1), layout XI..EPS."""
    a, cp = model.attractors[p - 1], model.centers[p - 1]
    return np.array([model.xi, a[0], a[1], cp[0], cp[1], model.eta[p - 1], model.base[0], model.base[1],
                     floor(model)], float)


@njit(inline="always", **_JIT)
def positions(q, prm, fixed, jt, px, py):
    """Joint positions P_0..P_n (eq. 1) into px, py (n+1,)."""
    _chain.positions(q, prm[BX], prm[BY], fixed, jt, px, py)


@njit(inline="always", **_JIT)
def task_active(toff):
    """Whether an active term is task-space (its gradient needs the chain rule)."""
    if not _ANY_TASK:
        return False
    return ((_T0 and toff[1] > toff[0]) or (_T1 and toff[2] > toff[1]) or (_T2 and toff[3] > toff[2])
            or (_T3 and toff[4] > toff[3]) or (_T4 and toff[5] > toff[4]) or (_T5 and toff[6] > toff[5])
            or (_T6 and toff[7] > toff[6]) or (_T7 and toff[8] > toff[7]))


@njit(inline="always", **_JIT)
def terms_value_grad(t, q, px, py, fixed, jt, tp, toff, grad, diag, gp):
    """R = sum of the terms, grad = dR/dq, diag = the separable terms' d^2R/dq_i^2 (unless
    diag is empty: not wanted), the smallest of their margins (<= 0, or NaN: outside the
    domain, the rest meaningless), and B, the task-space terms' part of R (the floored
    barriers). Task-space terms add dB/dP_k to gp (2, n+1), pulled back into grad here (and
    kept: the Hessian and the floor need it). Inactive terms are skipped."""
    for i in range(grad.shape[0]):
        grad[i] = 0.0
    for i in range(diag.shape[0]):
        diag[i] = 0.0
    task = task_active(toff)
    if task:
        for i in range(gp.shape[1]):
            gp[0, i] = 0.0
            gp[1, i] = 0.0
    r = 0.0
    rb = 0.0
    margin = np.inf
    if toff[1] > toff[0]:
        v, mg = _V0(t, q, px, py, tp, toff[0], grad, diag, gp)
        r += v
        if _T0:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[2] > toff[1]:
        v, mg = _V1(t, q, px, py, tp, toff[1], grad, diag, gp)
        r += v
        if _T1:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[3] > toff[2]:
        v, mg = _V2(t, q, px, py, tp, toff[2], grad, diag, gp)
        r += v
        if _T2:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[4] > toff[3]:
        v, mg = _V3(t, q, px, py, tp, toff[3], grad, diag, gp)
        r += v
        if _T3:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[5] > toff[4]:
        v, mg = _V4(t, q, px, py, tp, toff[4], grad, diag, gp)
        r += v
        if _T4:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[6] > toff[5]:
        v, mg = _V5(t, q, px, py, tp, toff[5], grad, diag, gp)
        r += v
        if _T5:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[7] > toff[6]:
        v, mg = _V6(t, q, px, py, tp, toff[6], grad, diag, gp)
        r += v
        if _T6:
            rb += v
        if not mg >= margin:
            margin = mg
    if toff[8] > toff[7]:
        v, mg = _V7(t, q, px, py, tp, toff[7], grad, diag, gp)
        r += v
        if _T7:
            rb += v
        if not mg >= margin:
            margin = mg
    if task and margin > 0.0 and not _chain.all_zero(gp):
        _chain.pull_back(q, fixed, jt, px, py, gp, grad)
    return r, margin, rb


# The Jacobian's parts (terms_hess_dense, jac_from_state, hessian, full_hessian) are written once,
# as bodies inlined (numba IR) into jacobian_state, whose one call builds a step's matrix, and into
# their call forms (the composite, hessian_at). A call passes every array as its 7-9 fields: with
# jacobian_state calling jac_from_state, hessian and terms_hess_dense, passing ~150 words down
# again, the paper example's state + Jacobian took 1.6x as long (3b63127 called its two parts from
# the kernel). Inlining moves no floating-point operation: the bits are the same.

@njit(inline="always", **_JIT)
def _terms_hess_dense(t, q, px, py, fixed, jt, tp, toff, scale, task_scale, hess, hb, yb):
    """hess += scale * the non-separable joint-space terms' Hessian and task_scale * the
    task-space ones' (F and F + eps, eq. 8'), these as point blocks hb (n+1, 7) pulled back
    through the chain once."""
    task = task_active(toff)
    if task:
        for k in range(hb.shape[0]):
            for c in range(7):
                hb[k, c] = 0.0
    if toff[1] > toff[0]:
        _H0(t, q, px, py, tp, toff[0], task_scale if _T0 else scale, hess, hb)
    if toff[2] > toff[1]:
        _H1(t, q, px, py, tp, toff[1], task_scale if _T1 else scale, hess, hb)
    if toff[3] > toff[2]:
        _H2(t, q, px, py, tp, toff[2], task_scale if _T2 else scale, hess, hb)
    if toff[4] > toff[3]:
        _H3(t, q, px, py, tp, toff[3], task_scale if _T3 else scale, hess, hb)
    if toff[5] > toff[4]:
        _H4(t, q, px, py, tp, toff[4], task_scale if _T4 else scale, hess, hb)
    if toff[6] > toff[5]:
        _H5(t, q, px, py, tp, toff[5], task_scale if _T5 else scale, hess, hb)
    if toff[7] > toff[6]:
        _H6(t, q, px, py, tp, toff[6], task_scale if _T6 else scale, hess, hb)
    if toff[8] > toff[7]:
        _H7(t, q, px, py, tp, toff[7], task_scale if _T7 else scale, hess, hb)
    if task:
        _chain.pull_back_hess(q, fixed, jt, px, py, hb, 1.0, hess, yb)


@njit(inline="always", **_JIT)
def state(t, q, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp):
    """Joint positions, R, tj = dR/dq and (unless dtj is empty) dtj = the separable part of
    d^2R/dq_i^2 at q (gp: the task-space gradient). Returns (R, margin, B)."""
    positions(q, prm, fixed, jt, px, py)
    return terms_value_grad(t, q, px, py, fixed, jt, tp, toff, tj, dtj, gp)


@njit(cache=_CACHE, error_model="numpy", _nrt=False, inline="always")
def task(prm, xx, xy, big_r):
    """At the end effector X = (xx, xy): X - a_p, X - c_p, F, eta_p, the bracket and
    G = grad_X L_p."""
    rx, ry = xx - prm[AX], xy - prm[AY]
    qx, qy = xx - prm[CPX], xy - prm[CPY]
    c = 0.5 * (rx * rx + ry * ry)
    eta = prm[ETA]
    br = prm[XI] + eta * 0.5 * (qx * qx + qy * qy) + big_r
    return rx, ry, qx, qy, c, eta, br, rx * br + c * eta * qx, ry * br + c * eta * qy


@njit(**_JIT)   # a call, not inlined into its callers: numba's IR inlining made the kernel slower
def rhs_facts(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    """out = s v, v = -g * dL_p/dq (eqs. 11-12), s the speed-limit factor (MATH.md section 8,
    ``speed_limit.speed_scale``; s = 1 when vmax is empty, no limits). Returns (margin,
    |dX/dt|, L_p, max_i |s v_i|, R, s, a) with a the joint that sets s (-1 when s = 1).

    When the margin (min over every term's, e.g. S_k and W_ik) is not > 0 the other outputs
    are meaningless. O(n) plus what the terms cost.
    """
    n = q.shape[0]
    big_r, smin, big_b = state(t, q, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp)
    if not smin > 0.0:
        return smin, 0.0, 0.0, 0.0, big_r, 1.0, -1
    xx, xy = px[n], py[n]
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, xx, xy, big_r)
    eps, floored = _floor(prm, toff)
    pulled = floored and not _chain.all_zero(gp)   # the floor's gradient, where it is not 0
    if pulled:   # out = dB/dq first (the floor's part of the gradient, eq. 8'), read below
        for i in range(n):
            out[i] = 0.0
        _chain.pull_back(q, fixed, jt, px, py, gp, out)
    vx = 0.0
    vy = 0.0
    vm = 0.0
    if jt.shape[0] == 0 and not pulled:   # all revolute, no floor's gradient: eq. (2)'s levers, no tests in the loop
        for i in range(n):
            jx = -(xy - py[i])
            jy = xx - px[i]
            v = -gain[i] * (gx * jx + gy * jy + c * tj[i])
            out[i] = v
            vm = max(vm, abs(v))
            vx += v * jx
            vy += v * jy
    else:
        revolute = jt.shape[0] == 0
        for i in range(n):
            if revolute:
                jx, jy = -(xy - py[i]), xx - px[i]
            else:
                jx, jy = _chain.column(i, q, fixed, jt, px, py, xx, xy)
            fr = c * tj[i]
            if pulled:
                fr += eps * out[i]
            v = -gain[i] * (gx * jx + gy * jy + fr)
            out[i] = v
            vm = max(vm, abs(v))
            vx += v * jx
            vy += v * jy
    s, a = speed_limit(vmax, out)
    if a >= 0:
        vx *= s
        vy *= s
        vm *= s
    lp = c * br + eps * big_b if floored else c * br
    return smin, math.sqrt(vx * vx + vy * vy), lp, vm, big_r, s, a


@njit(inline="always", **_JIT)
def _floor(prm, toff):
    """(eps, whether the floor of eq. 8' is on: an active task-space term and eps != 0)."""
    eps = prm[EPS]
    return eps, task_active(toff) and eps != 0.0


@njit(inline="always", **_JIT)
def speeds_by_kind(jt, out):
    """(max |out_i| over the joints whose state is an angle, over those whose state is a
    length; 0 for none): each kind's peak speed in its own unit (MATH.md section 10). jt
    non-empty (the codes)."""
    va = 0.0
    vl = 0.0
    for i in range(out.shape[0]):
        if _chain.is_length(jt[i]):
            vl = max(vl, abs(out[i]))
        else:
            va = max(va, abs(out[i]))
    return va, vl


@njit(inline="always", **_JIT)
def speed_limit(vmax, out):
    """out *= s = min(1, min_i vmax_i / |v_i|) (MATH.md section 8, ``speed_limit.speed_scale``;
    vmax empty: no limits). Returns (s, a), a the joint that sets s (the first minimiser, as
    np.argmin; inf where v_i = 0), -1 when s = 1."""
    s = 1.0
    a = -1
    if vmax.shape[0] > 0:
        rmin = np.inf
        for i in range(out.shape[0]):
            r = vmax[i] / abs(out[i])
            if r < rmin:
                rmin = r
                a = i
        if rmin < 1.0:
            s = rmin
            for i in range(out.shape[0]):
                out[i] = s * out[i]
        else:
            a = -1
    return s, a


@njit(**_JIT)
def rhs(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    """out = s v (see rhs_facts; dtj empty where the Jacobian is not needed). Returns
    (margin, |dX/dt|)."""
    smin, speed, _, _, _, _, _ = rhs_facts(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)
    return smin, speed


@njit(inline="always", **_JIT)
def _jac_pieces(q, big_r, prm, px, py, fixed, jt, toff, dtj, gp, jx, jy, rj, w, cdt, hx):
    """The pieces of H (module docstring) at q, from px, py, dtj, gp and R of :func:`state`
    there: columns jx, jy, rj, w, cdt = F diag(d2R) of the separable terms, hx = (Hxx, Hxy,
    Hyy). Returns F."""
    n = q.shape[0]
    xx, xy = px[n], py[n]
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, xx, xy, big_r)
    hx[0] = br + 2.0 * eta * rx * qx + c * eta
    hx[1] = eta * (rx * qy + qx * ry)
    hx[2] = br + 2.0 * eta * ry * qy + c * eta
    if jt.shape[0] == 0:   # all revolute: eq. (2)'s levers, no joint type tests in the loop
        for i in range(n):
            cx = -(xy - py[i])
            cy = xx - px[i]
            jx[i] = cx
            jy[i] = cy
            rj[i] = cx * rx + cy * ry
            w[i] = (xx - px[i]) * gx + (xy - py[i]) * gy
            cdt[i] = c * dtj[i]
    else:
        for i in range(n):
            cx, cy = _chain.column(i, q, fixed, jt, px, py, xx, xy)
            jx[i] = cx
            jy[i] = cy
            rj[i] = cx * rx + cy * ry
            w[i] = _chain.w_column(i, q, fixed, jt, px, py, xx, xy, gx, gy)
            cdt[i] = c * dtj[i]
    if task_active(toff) and not _chain.all_zero(gp):   # the floored barriers' part, weighted F + eps (eq. 8')
        _chain.pull_back_w(q, fixed, jt, px, py, gp, c + prm[EPS], w)
    return c


@njit(inline="always", **_JIT)
def _hessian(jt, jx, jy, rj, tj, w, cdt, hx, out):
    """The dense H from its pieces, without the non-separable terms (full_hessian adds them). O(n^2)."""
    n = jx.shape[0]
    if _chain.all_revolute(jt):   # W_ij = w_max(i,j) (the loop without the joint type test)
        for i in range(n):
            ux = jx[i] * hx[0] + jy[i] * hx[1]
            uy = jx[i] * hx[1] + jy[i] * hx[2]
            for j in range(n):
                out[i, j] = ux * jx[j] + uy * jy[j] + rj[i] * tj[j] + tj[i] * rj[j] - w[max(i, j)]
            out[i, i] += cdt[i]
        return
    for i in range(n):
        ux = jx[i] * hx[0] + jy[i] * hx[1]
        uy = jx[i] * hx[1] + jy[i] * hx[2]
        for j in range(n):
            v = ux * jx[j] + uy * jy[j] + rj[i] * tj[j] + tj[i] * rj[j]
            ra = _chain.turn_rate(jt, min(i, j))
            if ra != 0.0:
                v -= ra * w[max(i, j)]
            out[i, j] = v
        out[i, i] += cdt[i]


@njit(**_JIT)
def hessian_row(a, jt, jx, jy, rj, tj, w, cdt, hx, out):
    """Row a of :func:`hessian`. O(n)."""
    n = jx.shape[0]
    ux = jx[a] * hx[0] + jy[a] * hx[1]
    uy = jx[a] * hx[1] + jy[a] * hx[2]
    for j in range(n):
        v = ux * jx[j] + uy * jy[j] + rj[a] * tj[j] + tj[a] * rj[j]
        ra = _chain.turn_rate(jt, min(a, j))
        if ra != 0.0:
            v -= ra * w[max(a, j)]
        out[j] = v
    out[a] += cdt[a]


@njit(inline="always", **_JIT)
def _full_hessian(t, q, c, eps, px, py, fixed, jt, tp, toff, jx, jy, rj, tj, w, cdt, hx, hb, yb, out):
    """The whole H of L_p at q: :func:`hessian` plus F times the non-separable joint-space
    terms' and F + eps times the task-space ones' (eq. 8')."""
    _hessian(jt, jx, jy, rj, tj, w, cdt, hx, out)
    _terms_hess_dense(t, q, px, py, fixed, jt, tp, toff, c, c + eps, out, hb, yb)


# -- their call forms --------------------------------------------------------------------------

@njit(**_JIT)
def terms_hess_dense(t, q, px, py, fixed, jt, tp, toff, scale, task_scale, hess, hb, yb):
    """:func:`_terms_hess_dense`, called."""
    _terms_hess_dense(t, q, px, py, fixed, jt, tp, toff, scale, task_scale, hess, hb, yb)


@njit(**_JIT)
def jac_from_state(q, big_r, prm, px, py, fixed, jt, toff, dtj, gp, jx, jy, rj, w, cdt, hx):
    """:func:`_jac_pieces`, called: H's pieces at q. Returns F."""
    return _jac_pieces(q, big_r, prm, px, py, fixed, jt, toff, dtj, gp, jx, jy, rj, w, cdt, hx)


@njit(**_JIT)
def hessian(jt, jx, jy, rj, tj, w, cdt, hx, out):
    """:func:`_hessian`, called."""
    _hessian(jt, jx, jy, rj, tj, w, cdt, hx, out)


@njit(**_JIT)
def full_hessian(t, q, c, eps, px, py, fixed, jt, tp, toff, jx, jy, rj, tj, w, cdt, hx, hb, yb, out):
    """:func:`_full_hessian`, called."""
    _full_hessian(t, q, c, eps, px, py, fixed, jt, tp, toff, jx, jy, rj, tj, w, cdt, hx, hb, yb, out)


@njit(**_JIT)   # not inlined: inlined into the kernel it cost 2.3x (the paper example's kernel 1.15x)
def jacobian_state(t, q, big_r, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb,
                   hmat, dense):
    """What the kernel's linear solves need at q, from :func:`state` there: H's pieces
    (:func:`jac_from_state`) and, if dense, the whole H into hmat. Returns F."""
    c = _jac_pieces(q, big_r, prm, px, py, fixed, jt, toff, dtj, gp, jx, jy, rj, w, cdt, hx)
    if dense:
        _full_hessian(t, q, c, prm[EPS], px, py, fixed, jt, tp, toff, jx, jy, rj, tj, w, cdt, hx, hb, yb, hmat)
    return c


@njit(inline="always", **_JIT)
def n_points(n, prm):
    """How many joint positions a chain of n states has (P_0..P_n)."""
    return n + 1


@njit(inline="always", **_JIT)
def goal_gaps(px, py, n, goal, prm):
    """(switch gap, stall gap) of the mode's goal disk: gap = sign (|X - c| - r), both."""
    ex = px[n] - goal[0]
    ey = py[n] - goal[1]
    gap = goal[3] * (math.sqrt(ex * ex + ey * ey) - goal[2])
    return gap, gap


# -- for callers outside compiled code (armnav.core.lyapunov): allocate and return ---------------

@njit(**_JIT_ALLOC)
def value_at(t, q, prm, fixed, jt, tp, toff):
    """(L_p, margin) at q."""
    n = q.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    tj = np.empty(n)
    gp = np.empty((2, n + 1))
    big_r, margin, big_b = state(t, q, prm, fixed, jt, tp, toff, px, py, tj, np.empty(0), gp)
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, px[n], py[n], big_r)
    eps, floored = _floor(prm, toff)
    return (c * br + eps * big_b if floored else c * br), margin


@njit(**_JIT_ALLOC)
def gradient_at(t, q, prm, fixed, jt, tp, toff):
    """dL_p/dq (n,) at q (eq. 11)."""
    n = q.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    tj = np.empty(n)
    gp = np.empty((2, n + 1))
    out = np.zeros(n)
    big_r, _, _ = state(t, q, prm, fixed, jt, tp, toff, px, py, tj, np.empty(0), gp)
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, px[n], py[n], big_r)
    eps, floored = _floor(prm, toff)
    if floored:   # dB/dq, the floor's part (eq. 8')
        _chain.pull_back(q, fixed, jt, px, py, gp, out)
    for i in range(n):
        jx, jy = _chain.column(i, q, fixed, jt, px, py, px[n], py[n])
        fr = c * tj[i]
        if floored:
            fr += eps * out[i]
        out[i] = gx * jx + gy * jy + fr
    return out


@njit(**_JIT_ALLOC)
def hessian_at(t, q, prm, fixed, jt, tp, toff):
    """d^2 L_p / dq^2 (n, n) at q, exact."""
    n = q.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    tj = np.empty(n)
    jx = np.empty(n)
    jy = np.empty(n)
    rj = np.empty(n)
    w = np.empty(n)
    cdt = np.empty(n)
    hx = np.empty(3)
    out = np.empty((n, n))
    dtj = np.empty(n)
    gp = np.empty((2, n + 1))
    hb = np.empty((n + 1, 7))
    yb = np.empty((2, n + 1))
    big_r, _, _ = state(t, q, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp)
    c = jac_from_state(q, big_r, prm, px, py, fixed, jt, toff, dtj, gp, jx, jy, rj, w, cdt, hx)
    full_hessian(t, q, c, prm[EPS], px, py, fixed, jt, tp, toff, jx, jy, rj, tj, w, cdt, hx, hb, yb, out)
    return out


@njit(**_JIT_ALLOC)
def values_many(ts, qs, prms, fixed, jt, tp, toff):
    """L_p at each row: ts (k,) the times, qs (k, n), prms (k, NPRM) the mode of each row -> (k,)."""
    k = qs.shape[0]
    out = np.empty(k)
    for j in range(k):
        out[j] = value_at(ts[j], qs[j], prms[j], fixed, jt, tp, toff)[0]
    return out


@njit(**_JIT_ALLOC)
def gradients_many(ts, qs, prms, fixed, jt, tp, toff):
    """dL_p/dq at each row (time ts[j]) -> (k, n)."""
    out = np.empty(qs.shape)
    for j in range(qs.shape[0]):
        out[j] = gradient_at(ts[j], qs[j], prms[j], fixed, jt, tp, toff)
    return out


@njit(**_JIT_ALLOC)
def _term_value_grad(k, t, q, px, py, fixed, jt, tp, toff, grad, diag):
    """Term k's value and joint-space gradient (k < MAX_TERMS), through its slot, a task-space
    term's pulled back through the chain; (0, inf) when inactive."""
    o = toff[k]
    if not toff[k + 1] > o:
        return 0.0, np.inf
    n = q.shape[0]
    gp = np.zeros((2, n + 1))
    if k == 0:
        v, mg = _V0(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 1:
        v, mg = _V1(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 2:
        v, mg = _V2(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 3:
        v, mg = _V3(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 4:
        v, mg = _V4(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 5:
        v, mg = _V5(t, q, px, py, tp, o, grad, diag, gp)
    elif k == 6:
        v, mg = _V6(t, q, px, py, tp, o, grad, diag, gp)
    else:
        v, mg = _V7(t, q, px, py, tp, o, grad, diag, gp)
    _chain.pull_back(q, fixed, jt, px, py, gp, grad)
    return v, mg


@njit(**_JIT_ALLOC)
def _term_hess_dense(k, t, q, px, py, fixed, jt, tp, toff, hess):
    """Term k's non-separable Hessian (scale 1), through its slot; a task-space term's pulled
    back through the chain (both parts: D^T H D and its gradient's w)."""
    o = toff[k]
    if not toff[k + 1] > o:
        return
    n = q.shape[0]
    hb = np.zeros((n + 1, 7))
    if k == 0:
        _H0(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 1:
        _H1(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 2:
        _H2(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 3:
        _H3(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 4:
        _H4(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 5:
        _H5(t, q, px, py, tp, o, 1.0, hess, hb)
    elif k == 6:
        _H6(t, q, px, py, tp, o, 1.0, hess, hb)
    else:
        _H7(t, q, px, py, tp, o, 1.0, hess, hb)
    yb = np.empty((2, n + 1))
    _chain.pull_back_hess(q, fixed, jt, px, py, hb, 1.0, hess, yb)
    # the second derivative of the positions, weighted by the term's task-space gradient
    gp = np.zeros((2, n + 1))
    g = np.zeros(n)
    _term_value_grad_task(k, t, q, px, py, tp, toff, g, gp)
    w = np.zeros(n)
    _chain.pull_back_w(q, fixed, jt, px, py, gp, 1.0, w)
    for i in range(n):
        for j in range(n):
            hess[i, j] -= _chain.turn_rate(jt, min(i, j)) * w[max(i, j)]


@njit(**_JIT_ALLOC)
def _term_value_grad_task(k, t, q, px, py, tp, toff, grad, gp):
    o = toff[k]
    d = np.empty(0)
    if k == 0:
        _V0(t, q, px, py, tp, o, grad, d, gp)
    elif k == 1:
        _V1(t, q, px, py, tp, o, grad, d, gp)
    elif k == 2:
        _V2(t, q, px, py, tp, o, grad, d, gp)
    elif k == 3:
        _V3(t, q, px, py, tp, o, grad, d, gp)
    elif k == 4:
        _V4(t, q, px, py, tp, o, grad, d, gp)
    elif k == 5:
        _V5(t, q, px, py, tp, o, grad, d, gp)
    elif k == 6:
        _V6(t, q, px, py, tp, o, grad, d, gp)
    else:
        _V7(t, q, px, py, tp, o, grad, d, gp)


@njit(**_JIT_ALLOC)
def term_values_grads(t, q, prm, fixed, jt, tp, toff):
    """Each term's value, margin and gradient at q, one row per term (tests, diagnostics):
    -> values (T,), margins (T,), grads (T, n)."""
    n = q.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    positions(q, prm, fixed, jt, px, py)
    vals = np.empty(_NT)
    mgs = np.empty(_NT)
    grads = np.zeros((_NT, n))
    for k in range(_NT):
        v, mg = _term_value_grad(k, t, q, px, py, fixed, jt, tp, toff, grads[k], np.empty(0))
        vals[k] = v
        mgs[k] = mg
    return vals, mgs, grads


@njit(**_JIT_ALLOC)
def term_hessians(t, q, prm, fixed, jt, tp, toff):
    """Each term's whole Hessian at q (diagonal and dense parts) -> (T, n, n)."""
    n = q.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    positions(q, prm, fixed, jt, px, py)
    out = np.zeros((_NT, n, n))
    g = np.zeros(n)
    d = np.zeros(n)
    for k in range(_NT):
        d[:] = 0.0
        _term_value_grad(k, t, q, px, py, fixed, jt, tp, toff, g, d)
        _term_hess_dense(k, t, q, px, py, fixed, jt, tp, toff, out[k])
        for i in range(n):
            out[k, i, i] += d[i]
    return out
