"""L_p put together, once: value, exact gradient and exact Hessian over flat arrays (numba).

    L_p = F (xi + eta_p A_p + R),   F = |X - a_p|^2 / 2,  A_p = |X - c_p|^2 / 2,
    R = sum of the joint-space terms of :data:`armnav.terms.TERMS`,

with a_p the target (eq. 8, ``attractor = "target"``) or landmark p (``"landmark"``;
in the final mode a_{h+1} = c_{h+1} = the target either way). X is the end effector (eq. 1).

Gradient (eq. 11): f_i = G . J_i + F r_i, with J_i = rot90(X - P_{i-1}) the lever of joint i
(eq. 2), G = grad_X L_p = (X - a_p)(xi + eta_p A_p + R) + F eta_p (X - c_p), r = dR/dphi.

Hessian: H = Jac Hx Jac^T + rj r^T + r rj^T - W + F d2R,  rj_i = (X - a_p) . J_i,
Hx = bracket I + eta_p ((X - a)(X - c)^T + (X - c)(X - a)^T) + F eta_p I, W_ij = w_{max(i,j)},
w_m = G . (X - P_{m-1}) (dJ_i/dphi_j = -(X - P_{max(i,j)-1})). d2R is diagonal for separable
terms (``cdt`` = F diag) and dense for the others (added by :func:`full_hessian`).

Both the compiled Rodas4 kernel (``integrators/_rodas_kernel.py``) and the NumPy-facing
functions of :mod:`armnav.lyapunov` call these. The term set comes from ``TERMS`` unless
:func:`armnav.integrators.kernels.build` loaded this file afresh for another one (``_TERMS`` injected).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import MAX_TERMS

TERMS = globals().get("_TERMS")
if TERMS is None:
    from . import TERMS
_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy", _nrt=False)
_JIT_ALLOC = dict(cache=_CACHE, error_model="numpy")

VALUE_GRAD = tuple(t.value_grad for t in TERMS)
HESS_DENSE = tuple(t.hess_dense for t in TERMS)


@njit(inline="always", **_JIT)
def _no_value_grad(phi, px, py, tp, o, grad, diag):
    return 0.0, np.inf


@njit(inline="always", **_JIT)
def _no_hess_dense(phi, px, py, tp, o, scale, hess):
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

# prm layout, the scalars of one mode: xi, the attractor's centre a_p, the landmark's c_p,
# eta_p, the base
XI, AX, AY, CPX, CPY, ETA, BX, BY = range(8)
NPRM = 8


def mode_params(model, p: int) -> np.ndarray:
    """The packed scalars of mode p (1..h+1), layout XI..BY."""
    a, cp = model.attractors[p - 1], model.centers[p - 1]
    return np.array([model.xi, a[0], a[1], cp[0], cp[1], model.eta[p - 1], model.base[0], model.base[1]], float)


@njit(inline="always", **_JIT)
def positions(phi, prm, lengths, px, py):
    """Joint positions P_0..P_n (eq. 1) into px, py (n+1,)."""
    n = phi.shape[0]
    px[0] = prm[BX]
    py[0] = prm[BY]
    head = 0.0
    for i in range(n):
        head += phi[i]
        px[i + 1] = px[i] + lengths[i] * math.cos(head)
        py[i + 1] = py[i] + lengths[i] * math.sin(head)


@njit(inline="always", **_JIT)
def terms_value_grad(phi, px, py, tp, toff, grad, diag):
    """R = sum of the terms, grad = dR/dphi, diag = the separable terms' d^2R/dphi_i^2 (unless
    diag is empty: not wanted), and the smallest of their margins (<= 0, or NaN: outside the
    domain, the rest meaningless). Terms without parameters (inactive) are skipped."""
    for i in range(grad.shape[0]):
        grad[i] = 0.0
    for i in range(diag.shape[0]):
        diag[i] = 0.0
    r = 0.0
    margin = np.inf
    if toff[1] > toff[0]:
        v, mg = _V0(phi, px, py, tp, toff[0], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[2] > toff[1]:
        v, mg = _V1(phi, px, py, tp, toff[1], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[3] > toff[2]:
        v, mg = _V2(phi, px, py, tp, toff[2], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[4] > toff[3]:
        v, mg = _V3(phi, px, py, tp, toff[3], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[5] > toff[4]:
        v, mg = _V4(phi, px, py, tp, toff[4], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[6] > toff[5]:
        v, mg = _V5(phi, px, py, tp, toff[5], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[7] > toff[6]:
        v, mg = _V6(phi, px, py, tp, toff[6], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    if toff[8] > toff[7]:
        v, mg = _V7(phi, px, py, tp, toff[7], grad, diag)
        r += v
        if not mg >= margin:
            margin = mg
    return r, margin


@njit(**_JIT)
def terms_hess_dense(phi, px, py, tp, toff, scale, hess):
    """hess += scale * the non-separable terms' Hessian."""
    if toff[1] > toff[0]:
        _H0(phi, px, py, tp, toff[0], scale, hess)
    if toff[2] > toff[1]:
        _H1(phi, px, py, tp, toff[1], scale, hess)
    if toff[3] > toff[2]:
        _H2(phi, px, py, tp, toff[2], scale, hess)
    if toff[4] > toff[3]:
        _H3(phi, px, py, tp, toff[3], scale, hess)
    if toff[5] > toff[4]:
        _H4(phi, px, py, tp, toff[4], scale, hess)
    if toff[6] > toff[5]:
        _H5(phi, px, py, tp, toff[5], scale, hess)
    if toff[7] > toff[6]:
        _H6(phi, px, py, tp, toff[6], scale, hess)
    if toff[8] > toff[7]:
        _H7(phi, px, py, tp, toff[7], scale, hess)


@njit(inline="always", **_JIT)
def state(phi, prm, lengths, tp, toff, px, py, tj, dtj):
    """Joint positions, R, tj = dR/dphi and (unless dtj is empty) dtj = the separable part of
    d^2R/dphi_i^2 at phi. Returns (R, margin)."""
    positions(phi, prm, lengths, px, py)
    return terms_value_grad(phi, px, py, tp, toff, tj, dtj)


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


@njit(**_JIT)
def rhs_facts(phi, prm, lengths, tp, toff, gain, vmax, px, py, tj, dtj, out):
    """out = s v, v = -g * dL_p/dphi (eqs. 11-12), s the speed-limit factor (MATH.md section 8,
    ``speed_limit.speed_scale``; s = 1 when vmax is empty, no limits). Returns (margin,
    |dX/dt|, L_p, max_i |s v_i|, R, s, a) with a the joint that sets s (-1 when s = 1).

    When the margin (min over every term's, e.g. S_k and W_ik) is not > 0 the other outputs
    are meaningless. O(n) plus what the terms cost.
    """
    n = phi.shape[0]
    big_r, smin = state(phi, prm, lengths, tp, toff, px, py, tj, dtj)
    if not smin > 0.0:
        return smin, 0.0, 0.0, 0.0, big_r, 1.0, -1
    xx, xy = px[n], py[n]
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, xx, xy, big_r)
    vx = 0.0
    vy = 0.0
    vm = 0.0
    for i in range(n):
        jx = -(xy - py[i])
        jy = xx - px[i]
        v = -gain[i] * (gx * jx + gy * jy + c * tj[i])
        out[i] = v
        vm = max(vm, abs(v))
        vx += v * jx
        vy += v * jy
    s = 1.0
    a = -1
    if vmax.shape[0] > 0:
        # s = min(1, min_i vmax_i / |v_i|), the first minimiser as np.argmin (inf where v_i = 0)
        rmin = np.inf
        for i in range(n):
            r = vmax[i] / abs(out[i])
            if r < rmin:
                rmin = r
                a = i
        if rmin < 1.0:
            s = rmin
            for i in range(n):
                out[i] = s * out[i]
            vx *= s
            vy *= s
            vm *= s
        else:
            a = -1
    return smin, math.sqrt(vx * vx + vy * vy), c * br, vm, big_r, s, a


@njit(**_JIT)
def rhs(phi, prm, lengths, tp, toff, gain, vmax, px, py, tj, dtj, out):
    """out = s v (see rhs_facts; dtj empty where the Jacobian is not needed). Returns
    (margin, |dX/dt|)."""
    smin, speed, _, _, _, _, _ = rhs_facts(phi, prm, lengths, tp, toff, gain, vmax, px, py, tj, dtj, out)
    return smin, speed


@njit(**_JIT)
def jac_from_state(phi, big_r, prm, px, py, dtj, jx, jy, rj, w, cdt, hx):
    """The pieces of H (module docstring) at phi, from px, py, dtj and R of :func:`state` there:
    levers jx, jy, rj, w, cdt = F diag(d2R) of the separable terms, hx = (Hxx, Hxy, Hyy).
    Returns F."""
    n = phi.shape[0]
    xx, xy = px[n], py[n]
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, xx, xy, big_r)
    hx[0] = br + 2.0 * eta * rx * qx + c * eta
    hx[1] = eta * (rx * qy + qx * ry)
    hx[2] = br + 2.0 * eta * ry * qy + c * eta
    for i in range(n):
        jx[i] = -(xy - py[i])
        jy[i] = xx - px[i]
        rj[i] = jx[i] * rx + jy[i] * ry
        w[i] = (xx - px[i]) * gx + (xy - py[i]) * gy
        cdt[i] = c * dtj[i]
    return c


@njit(**_JIT)
def hessian(jx, jy, rj, tj, w, cdt, hx, out):
    """The dense H from its pieces, without the non-separable terms (full_hessian adds them). O(n^2)."""
    n = jx.shape[0]
    for i in range(n):
        ux = jx[i] * hx[0] + jy[i] * hx[1]
        uy = jx[i] * hx[1] + jy[i] * hx[2]
        for j in range(n):
            out[i, j] = ux * jx[j] + uy * jy[j] + rj[i] * tj[j] + tj[i] * rj[j] - w[max(i, j)]
        out[i, i] += cdt[i]


@njit(**_JIT)
def hessian_row(a, jx, jy, rj, tj, w, cdt, hx, out):
    """Row a of :func:`hessian`. O(n)."""
    n = jx.shape[0]
    ux = jx[a] * hx[0] + jy[a] * hx[1]
    uy = jx[a] * hx[1] + jy[a] * hx[2]
    for j in range(n):
        out[j] = ux * jx[j] + uy * jy[j] + rj[a] * tj[j] + tj[a] * rj[j] - w[max(a, j)]
    out[a] += cdt[a]


@njit(**_JIT)
def full_hessian(phi, c, px, py, tp, toff, jx, jy, rj, tj, w, cdt, hx, out):
    """The whole H of L_p at phi: :func:`hessian` plus F times the non-separable terms'."""
    hessian(jx, jy, rj, tj, w, cdt, hx, out)
    terms_hess_dense(phi, px, py, tp, toff, c, out)


# -- for callers outside compiled code (armnav.lyapunov): allocate and return ---------------

@njit(**_JIT_ALLOC)
def value_at(phi, prm, lengths, tp, toff):
    """(L_p, margin) at phi."""
    n = phi.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    tj = np.empty(n)
    big_r, margin = state(phi, prm, lengths, tp, toff, px, py, tj, np.empty(0))
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, px[n], py[n], big_r)
    return c * br, margin


@njit(**_JIT_ALLOC)
def gradient_at(phi, prm, lengths, tp, toff):
    """dL_p/dphi (n,) at phi (eq. 11)."""
    n = phi.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    tj = np.empty(n)
    out = np.empty(n)
    big_r, _ = state(phi, prm, lengths, tp, toff, px, py, tj, np.empty(0))
    rx, ry, qx, qy, c, eta, br, gx, gy = task(prm, px[n], py[n], big_r)
    for i in range(n):
        out[i] = gx * (-(py[n] - py[i])) + gy * (px[n] - px[i]) + c * tj[i]
    return out


@njit(**_JIT_ALLOC)
def hessian_at(phi, prm, lengths, tp, toff):
    """d^2 L_p / dphi^2 (n, n) at phi, exact."""
    n = phi.shape[0]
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
    big_r, _ = state(phi, prm, lengths, tp, toff, px, py, tj, dtj)
    c = jac_from_state(phi, big_r, prm, px, py, dtj, jx, jy, rj, w, cdt, hx)
    full_hessian(phi, c, px, py, tp, toff, jx, jy, rj, tj, w, cdt, hx, out)
    return out


@njit(**_JIT_ALLOC)
def values_many(phis, prms, lengths, tp, toff):
    """L_p at each row: phis (k, n), prms (k, NPRM) the mode of each row -> (k,)."""
    k = phis.shape[0]
    out = np.empty(k)
    for j in range(k):
        out[j] = value_at(phis[j], prms[j], lengths, tp, toff)[0]
    return out


@njit(**_JIT_ALLOC)
def gradients_many(phis, prms, lengths, tp, toff):
    """dL_p/dphi at each row -> (k, n)."""
    out = np.empty(phis.shape)
    for j in range(phis.shape[0]):
        out[j] = gradient_at(phis[j], prms[j], lengths, tp, toff)
    return out


@njit(**_JIT_ALLOC)
def _term_value_grad(k, phi, px, py, tp, toff, grad, diag):
    """Term k's value_grad (k < MAX_TERMS), through its slot; (0, inf) when inactive."""
    o = toff[k]
    if not toff[k + 1] > o:
        return 0.0, np.inf
    if k == 0:
        return _V0(phi, px, py, tp, o, grad, diag)
    elif k == 1:
        return _V1(phi, px, py, tp, o, grad, diag)
    elif k == 2:
        return _V2(phi, px, py, tp, o, grad, diag)
    elif k == 3:
        return _V3(phi, px, py, tp, o, grad, diag)
    elif k == 4:
        return _V4(phi, px, py, tp, o, grad, diag)
    elif k == 5:
        return _V5(phi, px, py, tp, o, grad, diag)
    elif k == 6:
        return _V6(phi, px, py, tp, o, grad, diag)
    return _V7(phi, px, py, tp, o, grad, diag)


@njit(**_JIT_ALLOC)
def _term_hess_dense(k, phi, px, py, tp, toff, hess):
    """Term k's hess_dense (scale 1), through its slot."""
    o = toff[k]
    if not toff[k + 1] > o:
        return
    if k == 0:
        _H0(phi, px, py, tp, o, 1.0, hess)
    elif k == 1:
        _H1(phi, px, py, tp, o, 1.0, hess)
    elif k == 2:
        _H2(phi, px, py, tp, o, 1.0, hess)
    elif k == 3:
        _H3(phi, px, py, tp, o, 1.0, hess)
    elif k == 4:
        _H4(phi, px, py, tp, o, 1.0, hess)
    elif k == 5:
        _H5(phi, px, py, tp, o, 1.0, hess)
    elif k == 6:
        _H6(phi, px, py, tp, o, 1.0, hess)
    else:
        _H7(phi, px, py, tp, o, 1.0, hess)


@njit(**_JIT_ALLOC)
def term_values_grads(phi, prm, lengths, tp, toff):
    """Each term's value, margin and gradient at phi, one row per term (tests, diagnostics):
    -> values (T,), margins (T,), grads (T, n)."""
    n = phi.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    positions(phi, prm, lengths, px, py)
    vals = np.empty(_NT)
    mgs = np.empty(_NT)
    grads = np.zeros((_NT, n))
    for k in range(_NT):
        v, mg = _term_value_grad(k, phi, px, py, tp, toff, grads[k], np.empty(0))
        vals[k] = v
        mgs[k] = mg
    return vals, mgs, grads


@njit(**_JIT_ALLOC)
def term_hessians(phi, prm, lengths, tp, toff):
    """Each term's whole Hessian at phi (diagonal and dense parts) -> (T, n, n)."""
    n = phi.shape[0]
    px = np.empty(n + 1)
    py = np.empty(n + 1)
    positions(phi, prm, lengths, px, py)
    out = np.zeros((_NT, n, n))
    g = np.zeros(n)
    d = np.zeros(n)
    for k in range(_NT):
        d[:] = 0.0
        _term_value_grad(k, phi, px, py, tp, toff, g, d)
        _term_hess_dense(k, phi, px, py, tp, toff, out[k])
        for i in range(n):
            out[k, i, i] += d[i]
    return out
