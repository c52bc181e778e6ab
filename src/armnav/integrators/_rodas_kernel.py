"""Compiled (numba) kernel of the ``compiled`` integrator: Rodas4 for one mode, with events.

Rodas4 (Hairer & Wanner, *Solving ODEs II*, Sec. IV.7, code RODAS, method 1) is a
6-stage, L-stable Rosenbrock method of order 4 with an embedded order-3 error estimate and
a built-in third-order dense output. It needs the exact Jacobian of the right-hand side,
which here is ``-diag(g) H`` with H the Hessian of L_p. The math of L_p (the right-hand side,
H and its pieces) is not here: it is :mod:`armnav.terms.compose` over the terms of
:data:`armnav.terms.TERMS`, the same functions the NumPy path calls. H has the form

    H = Jac Hx Jac^T + rj t^T + t rj^T - W + diag(F dt) [+ F d2R of non-separable terms],
    W_ij = w_{max(i,j)}

Each step solves 6 systems with ``M = I/(h gamma) + diag(g) H``. Small arms, and any arm
with a non-separable term (obstacles), use a dense LU of the whole H (O(n^3), n <= DENSE_MAX).
Long arms otherwise use the structure: W = U1 diag(w_m - w_{m+1}) U1^T with U1 the upper
all-ones matrix, so (D - W) becomes tridiagonal in prefix sums z = U1^T x, and the rank-4
rest is added by Sherman-Morrison-Woodbury: O(n) per step.

Nothing here allocates inside the step loop, except to grow the output arrays (doubling).
All functions are pure numba; the Python adapter is ``integrators/compiled.py``. The helpers
allocate nothing and are compiled without numba's reference counting (``_nrt=False``): with
it, the atomic increments and decrements on the ~20 arrays each helper takes were more than
half of a step's time at n = 6 (perf). Each helper has few call sites (the six stages are one
loop over coefficient tables). ``error_model="numpy"``: a division by zero gives inf/NaN (a
rejected step) instead of a check on every division.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_C = globals().get("_COMPOSE")   # kernels.build() injects the composition of another term set
if _C is None:
    from ..terms import compose as _C
_CACHE = globals().get("_CACHE", True)
# the math of L_p, written once (armnav.terms.compose); the kernel only steps and solves
rhs_facts, rhs, jacobian_state, hessian_row, n_points, goal_gaps, speeds_by_kind = (
    _C.rhs_facts, _C.rhs, _C.jacobian_state, _C.hessian_row, _C.n_points, _C.goal_gaps, _C.speeds_by_kind)

DENSE_MAX = 16

# Rodas4 coefficients (RODAS method 1, as tabulated in Hairer & Wanner's code)
GAMMA = 0.25
A21 = 1.544
A31, A32 = 0.9466785280815826, 0.2557011698983284
A41, A42, A43 = 3.314825187068521, 2.896124015972201, 0.9986419139977817
A51, A52, A53, A54 = 1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950
C21 = -5.6688
C31, C32 = -2.430093356833875, -0.2063599157091915
C41, C42, C43 = -0.1073529058151375, -9.594562251023355, -20.47028614809616
C51, C52, C53, C54 = 7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160
C61, C62, C63, C64, C65 = (8.083246795921522, -7.981132988064893, -31.52159432874371,
                           16.31930543123136, -6.058818238834054)
H21, H22, H23, H24, H25 = (10.12623508344586, -7.487995877610167, -34.80091861555747,
                           -7.992771707568823, 1.025137723295662)
H31, H32, H33, H34, H35 = (-0.6762803392801253, 6.087714651680015, 16.43084320892478,
                           24.76722511418386, -6.594389125716872)
# the stages' times t + alpha_i h and the gamma_i of the df/dt part of a non-autonomous
# right-hand side (stage i's right-hand side gains h gamma_i df/dt): used when a term depends
# on t (a moving obstacle, `dfdt`); a time-invariant run skips it and is unchanged.
STAGE_ALPHA = np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0])
STAGE_GAMMA = np.array([0.25, -0.1043, 0.1035, -0.03620000000000023, 0.0, 0.0])

# goal layout: the mode's goal disk, gap = sign * (|X - c| - r), and the stall speed
GCX, GCY, GR, GSIGN, VSTALL = range(5)

# the stages as tables: stage s at y + sum_j STAGE_A[s, j] k_j, its right-hand side
# f + (1/h) sum_j STAGE_C[s, j] k_j (stage 6 is stage 5 + k_5, and y_1 = stage 6 + k_6)
STAGE_A = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [A21, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [A31, A32, 0.0, 0.0, 0.0, 0.0],
                    [A41, A42, A43, 0.0, 0.0, 0.0],
                    [A51, A52, A53, A54, 0.0, 0.0],
                    [A51, A52, A53, A54, 1.0, 0.0]])
STAGE_C = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [C21, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [C31, C32, 0.0, 0.0, 0.0, 0.0],
                    [C41, C42, C43, 0.0, 0.0, 0.0],
                    [C51, C52, C53, C54, 0.0, 0.0],
                    [C61, C62, C63, C64, C65, 0.0]])

# how run_mode ended: OK (t_end or a terminal event), MAX_STEPS (max_steps steps taken: the
# caller may resume from the last sample with h_last, bit for bit as if it had not stopped),
# STEP_TOO_SMALL (a rejected step could no longer move t or the state beyond rounding),
# NONFINITE (the right-hand side or L_p at an accepted state is inf or NaN: float64 overflow)
STATUS_OK, STATUS_MAX_STEPS, STATUS_STEP_TOO_SMALL, STATUS_NONFINITE = 0, 1, 2, 3
EPS = 2.220446049250313e-16
# facts layout: per sample, what the result needs besides the angles (FVMAX: the largest
# |v_i| of the joints whose state is an angle, FVLEN: of those whose state is a length, 0 for none)
FX, FY, FL, FSPEED, FVMAX, FVLEN = range(6)
NFACTS = 6


# -- linear algebra ---------------------------------------------------------------------------

@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a (n, n)."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
        d = a[k, k]
        if d == 0.0:
            continue
        for i in range(k + 1, n):
            a[i, k] /= d
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def lu_solve(a, piv, b):
    """Solve in place with the factors of lu_factor."""
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def tri_factor(dl, d, du, du2, ipiv):
    """LU with partial pivoting of a tridiagonal matrix (LAPACK dgttrf), in place.

    dl (n-1) sub-, d (n) main, du (n-1) super-diagonal; du2 (n-2) and ipiv (n) are outputs.
    """
    n = d.shape[0]
    for i in range(n):
        ipiv[i] = i
    for i in range(n - 2):
        du2[i] = 0.0
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            if d[i] != 0.0:
                fact = dl[i] / d[i]
                dl[i] = fact
                d[i + 1] -= fact * du[i]
        else:
            fact = d[i] / dl[i]
            d[i] = dl[i]
            dl[i] = fact
            temp = du[i]
            du[i] = d[i + 1]
            d[i + 1] = temp - fact * d[i + 1]
            if i < n - 2:
                du2[i] = du[i + 1]
                du[i + 1] = -fact * du[i + 1]
            ipiv[i] = i + 1


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def tri_solve(dl, d, du, du2, ipiv, b):
    """Solve in place with the factors of tri_factor (LAPACK dgtts2)."""
    n = d.shape[0]
    for i in range(n - 1):
        if ipiv[i] == i:
            b[i + 1] -= dl[i] * b[i]
        else:
            temp = b[i]
            b[i] = b[i + 1]
            b[i + 1] = temp - dl[i] * b[i]
    b[n - 1] /= d[n - 1]
    if n > 1:
        b[n - 2] = (b[n - 2] - du[n - 2] * b[n - 1]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        b[i] = (b[i] - du[i] * b[i + 1] - du2[i] * b[i + 2]) / d[i]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _k_solve(dl, d, du, du2, ipiv, b, out):
    """Solve (D - W) x = b through the tridiagonal system for z = U1^T x (prefix sums)."""
    n = b.shape[0]
    for i in range(n - 1):
        out[i] = b[i] - b[i + 1]
    out[n - 1] = b[n - 1]
    tri_solve(dl, d, du, du2, ipiv, out)
    for i in range(n - 1, 0, -1):
        out[i] -= out[i - 1]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def prepare(structured, hg, gain, jx, jy, rj, tj, w, cdt, hx, hmat, mat, piv,
            dl, d, du, du2, ipiv, u, z, cap, cpiv):
    """Factor M = I/(h gamma) + diag(g) H for the step size h (hg = h * gamma): densely from
    hmat = H, or (structured) from H's pieces."""
    n = gain.shape[0]
    if not structured:
        for i in range(n):
            for j in range(n):
                mat[i, j] = hmat[i, j] * gain[i]
            mat[i, i] += 1.0 / hg
        lu_factor(mat, piv)
        return
    # K = D - W with D_i = 1/(g_i h gamma) + C dt_i, tridiagonal in z = U1^T x
    for i in range(n):
        dd = 1.0 / (gain[i] * hg) + cdt[i]
        wnext = w[i + 1] if i + 1 < n else 0.0
        d[i] = dd - (w[i] - wnext)
        if i > 0:
            d[i - 1] += dd
            dl[i - 1] = -dd
            du[i - 1] = -dd
    tri_factor(dl, d, du, du2, ipiv)
    # rank-4 rest U V^T: U = [Jac Hx, rj, t], V = [Jac, t, rj]
    for i in range(n):
        u[0, i] = jx[i] * hx[0] + jy[i] * hx[1]
        u[1, i] = jx[i] * hx[1] + jy[i] * hx[2]
        u[2, i] = rj[i]
        u[3, i] = tj[i]
    for k in range(4):
        _k_solve(dl, d, du, du2, ipiv, u[k], z[k])
    for a in range(4):
        for b in range(4):
            s = 0.0
            for i in range(n):
                s += _vcol(a, i, jx, jy, rj, tj) * z[b, i]
            cap[a, b] = s + (1.0 if a == b else 0.0)
    lu_factor(cap, cpiv)


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _vcol(a, i, jx, jy, rj, tj):
    if a == 0:
        return jx[i]
    if a == 1:
        return jy[i]
    if a == 2:
        return tj[i]
    return rj[i]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def solve(structured, gain, jx, jy, rj, tj, mat, piv, dl, d, du, du2, ipiv, z, cap, cpiv,
          b, out, tmp, y4):
    """out = M^{-1} b with the factors of prepare."""
    n = b.shape[0]
    if not structured:
        for i in range(n):
            out[i] = b[i]
        lu_solve(mat, piv, out)
        return
    # M = diag(g) (K + U V^T): solve (K + U V^T) x = b / g
    for i in range(n):
        tmp[i] = b[i] / gain[i]
    _k_solve(dl, d, du, du2, ipiv, tmp, out)
    for a in range(4):
        s = 0.0
        for i in range(n):
            s += _vcol(a, i, jx, jy, rj, tj) * out[i]
        y4[a] = s
    lu_solve(cap, cpiv, y4)
    for i in range(n):
        out[i] -= z[0, i] * y4[0] + z[1, i] * y4[1] + z[2, i] * y4[2] + z[3, i] * y4[3]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def limit_prepare(structured, s, a, f, gain, geff, jt, jx, jy, rj, tj, w, cdt, hx, hmat, mat, piv,
                  dl, d, du, du2, ipiv, z, cap, cpiv, tmp, y4, u, q, wr):
    """Sherman-Morrison pieces of the speed-limited matrix M0 + u w^T (see run_mode), after
    prepare() factored M0 with the gains geff = s g: u = s f / f_a (f = s v, the limited RHS
    at the Jacobian's point), w = -g_a H_a into wr, q = M0^{-1} u. Returns 1 + w^T q. O(n)
    on the structured path."""
    n = f.shape[0]
    if structured:
        hessian_row(a, jt, jx, jy, rj, tj, w, cdt, hx, wr)
    else:
        for j in range(n):
            wr[j] = hmat[a, j]
    ga = -gain[a]
    ua = s / f[a]
    for i in range(n):
        wr[i] *= ga
        u[i] = ua * f[i]
    solve(structured, geff, jx, jy, rj, tj, mat, piv, dl, d, du, du2, ipiv, z, cap, cpiv, u, q, tmp, y4)
    den = 1.0
    for i in range(n):
        den += wr[i] * q[i]
    return den


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def limit_correct(q, wr, den, x):
    """x = M0^{-1} b  ->  (M0 + u w^T)^{-1} b, in place (Sherman-Morrison)."""
    n = x.shape[0]
    c = 0.0
    for i in range(n):
        c += wr[i] * x[i]
    c /= den
    for i in range(n):
        x[i] -= c * q[i]


# -- events -----------------------------------------------------------------------------------

@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _events(t, phi, prm, goal, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, fout, g, facts):
    """g = (stall, domain, goal gap) at (t, phi); fills fout with the RHS and facts with
    (X_x, X_y, L_p, |dX/dt|, max |v_i| of the angle joints, of the length joints), all of the
    limited velocity s v (an all-revolute chain, empty jt: every joint's is the angles'). Returns
    (margin, R, s, a): px, py, tj, dtj (unless empty) and R are what jac_from_state needs at phi, s and a
    what the speed limit adds to the Jacobian there."""
    n = phi.shape[0]
    smin, speed, lp, vm, big_t, s, a = rhs_facts(t, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp,
                                                 fout)
    facts[0] = px[n]
    facts[1] = py[n]
    facts[2] = lp
    facts[3] = speed
    facts[4] = vm
    facts[5] = 0.0
    if jt.shape[0] > 0 and smin > 0.0:   # a mixed chain: each kind's own peak (its own unit)
        facts[4], facts[5] = speeds_by_kind(jt, fout)
    gap, short = goal_gaps(px, py, n, goal, prm)
    g[0] = max(speed - goal[VSTALL], -short)
    g[1] = smin
    g[2] = gap
    return smin, big_t, s, a


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _time_derivative(t, y, f, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, ftmp, out):
    """out = df/dt at (t, y), f = f(t, y), by a forward difference in t, as Hairer and
    Wanner's RODAS does without a user-supplied derivative (IDFX = 0): delta =
    sqrt(eps max(1e-5, |t|)). Forward, so that at a knot of a moving obstacle's path (where
    steps start, see `tstops`) it is the derivative of the piece ahead. 0 if t + delta is
    outside the domain. Overwrites px, py, tj, gp."""
    n = y.shape[0]
    delt = math.sqrt(EPS * max(1e-5, abs(t)))
    sm, _ = rhs(t + delt, y, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, ftmp)
    for i in range(n):
        out[i] = (ftmp[i] - f[i]) / delt if sm > 0.0 else 0.0


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _dense_at(theta, y0, coef, j, out):
    """Rodas dense output y0 + theta A1 + theta^2 A2 + theta^3 A3 of interval j."""
    n = y0.shape[0]
    for i in range(n):
        out[i] = y0[i] + theta * (coef[j, 0, i] + theta * (coef[j, 1, i] + theta * coef[j, 2, i]))


# -- the integrator ---------------------------------------------------------------------------

@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _finite(f, facts):
    """Whether the right-hand side f and the facts (X, L_p, speeds) at a state are all finite."""
    for i in range(f.shape[0]):
        if not math.isfinite(f[i]):
            return False
    for i in range(facts.shape[0]):
        if not math.isfinite(facts[i]):
            return False
    return True


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _max_abs(a):
    m = 0.0
    for i in range(a.shape[0]):
        m = max(m, abs(a[i]))
    return m


@njit(cache=_CACHE, error_model="numpy")
def _grow(ts, ys, hs, coef, facts):
    m = ts.shape[0] * 2
    ts2 = np.empty(m)
    ys2 = np.empty((m, ys.shape[1]))
    hs2 = np.empty(m)
    coef2 = np.empty((m, 3, ys.shape[1]))
    facts2 = np.empty((m, NFACTS))
    k = ts.shape[0]
    ts2[:k] = ts
    ys2[:k] = ys
    hs2[:k] = hs
    coef2[:k] = coef
    facts2[:k] = facts
    return ts2, ys2, hs2, coef2, facts2


@njit(cache=_CACHE, error_model="numpy")
def run_mode(prm, goal, fixed, jt, tp, toff, gain, vmax, active, terminal, t0, y0, t_end, rtol, atol,
             structured, max_steps, h0, dfdt=False, tstops=None):
    """Integrate one mode from (t0, y0) until t_end or the first terminal event.

    tstops None: the right-hand side does not depend on t, and this function is compiled
    without any of what follows (numba prunes the branches on ``tstops is not None``: a
    time-invariant run steps through the same code as before time existed). Else, sorted,
    the times where df/dt jumps (the knots of a path; may be empty): a step ends there rather
    than cross one (the error estimate assumes a smooth f); and with dfdt (a moving obstacle)
    each stage's right-hand side gains h gamma_i df/dt (STAGE_GAMMA), df/dt taken once per
    Jacobian (:func:`_time_derivative`, one more evaluation).

    prm is the mode's scalars, fixed and jt the chain (``terms.chain``) and tp, toff the
    terms' parameters (``terms.compose``); the dense path (not structured) takes the whole
    Hessian, non-separable terms included; the structured one needs an all-revolute chain.
    vmax (n,) are the joint speed limits, or empty for none. Where the limit binds (s < 1,
    active joint a) the Jacobian is s (J - v J_a / v_a) (``speed_limit.limited_jacobian``),
    so each step's matrix is M0 + u w^T: M0 the unlimited one with the gains scaled by s
    (the same dense or structured factorisation), u = s v / v_a and w = J_a = -g_a H_a
    (row a of H in O(n)), solved exactly by Sherman-Morrison: one extra solve per step.

    active/terminal (3,) bool: which of the events (stall, domain, goal) are watched, and
    which of them end the run. All events fire on a downward zero crossing, located by
    Illinois iterations on the dense output.

    Returns (ts (k,), ys (k, n), hs (k-1,), coef (k-1, 3, n), ev_t, ev_i, stopped_by,
    nfev, njev, status, h_last, facts (k, NFACTS)): interval j's dense output is
    ys[j] + s A1 + s^2 A2 + s^3 A3 with s = (t - ts[j]) / hs[j]; facts[i] holds what the
    result needs at sample i, from the RHS evaluated there anyway (layout FX .. FVLEN).
    """
    n = y0.shape[0]
    cap0 = 64
    ts = np.empty(cap0)
    ys = np.empty((cap0, n))
    hs = np.empty(cap0)
    coef = np.empty((cap0, 3, n))
    facts = np.empty((cap0, NFACTS))
    ev_t = np.empty(16)
    ev_i = np.empty(16, np.int64)
    n_ev = 0
    # workspace. px, py: joint positions P_0..P_n (eq. 1); tj, dtj: gradient and separable
    # Hessian diagonal of the bracket's joint-space terms R; the Hessian's pieces (see
    # terms.compose): jx, jy the levers J_i, rj = (X - a_p) . J_i, w_m = G . (X - P_{m-1}),
    # cdt = F dtj, hx = (Hxx, Hxy, Hyy) of grad_X^2; tjac: tj at the Jacobian's point; hmat
    # the dense H there; mat, piv: LU of M = I/(h gamma) + diag(g) H; dl, d, du, du2, ipiv: the
    # structured path's tridiagonal factors, u, z, capm, cpiv its Woodbury pieces; kk: the six
    # stage increments k_1..k_6; f0, f1: the RHS at the step's ends; g0, g1, gt: the event
    # values (stall, domain, goal); fa1, fat: the per-sample facts (layout FX..FVLEN)
    npt = n_points(n, prm)   # n + 1 for one chain (several arms: one base each)
    px = np.empty(npt)
    py = np.empty(npt)
    tj = np.zeros(n)
    dtj = np.zeros(n)
    nodtj = np.zeros(0)   # the stages need no Hessian diagonal
    jx = np.empty(n)
    jy = np.empty(n)
    rj = np.empty(n)
    tjac = np.zeros(n)
    w = np.empty(n)
    cdt = np.empty(n)
    hx = np.empty(3)
    gp = np.zeros((2, npt))   # the task-space terms' gradient over the joint positions
    hb = np.zeros((npt, 7))   # and their Hessian's point blocks, yb: the chain rule's work
    yb = np.empty((2, npt))
    nd = n if not structured else 1
    mat = np.empty((nd, nd))
    hmat = np.empty((nd, nd))
    piv = np.empty(nd, np.int64)
    dl = np.empty(max(n - 1, 1))
    d = np.empty(n)
    du = np.empty(max(n - 1, 1))
    du2 = np.empty(max(n - 2, 1))
    ipiv = np.empty(n, np.int64)
    u = np.empty((4, n))
    z = np.empty((4, n))
    capm = np.empty((4, 4))
    cpiv = np.empty(4, np.int64)
    tmp = np.empty(n)
    y4 = np.empty(4)
    kk = np.empty((6, n))
    stage = np.empty(n)
    fs = np.empty(n)
    rb = np.empty(n)
    y1 = np.empty(n)
    f0 = np.empty(n)
    f1 = np.empty(n)
    yt = np.empty(n)
    g0 = np.empty(3)
    g1 = np.empty(3)
    gt = np.empty(3)
    ftmp = np.empty(n)
    fa1 = np.empty(NFACTS)
    fat = np.empty(NFACTS)
    fdt = np.zeros(n)   # df/dt at the Jacobian's point (dfdt only)
    n_stops = 0
    if tstops is not None:
        n_stops = tstops.shape[0]
    i_stop = 0
    h_wanted = 0.0
    at_stop = False
    # speed limit: the scaled gains and the Sherman-Morrison pieces u, M0^{-1} u and w
    geff = gain.copy()
    smu = np.empty(n)
    smq = np.empty(n)
    smw = np.empty(n)
    sm_den = 1.0

    t = t0
    y = y0.copy()
    nfev = 1
    _, big_t, s_j, a_j = _events(t, y, prm, goal, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, f0, g0, fa1)
    s1 = s_j
    a1 = a_j
    # the Jacobian at the start of each step comes from the state of the RHS evaluated there
    jacobian_state(t, y, big_t, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb, hmat,
                   not structured)
    tjac[:] = tj
    njev = 1
    if tstops is not None:
        if dfdt:
            _time_derivative(t, y, f0, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, ftmp, fdt)
            nfev += 1
    facts[0, :] = fa1
    ts[0] = t
    ys[0, :] = y
    k = 1
    stopped = -1
    status = STATUS_OK
    if not _finite(f0, fa1):
        status = STATUS_NONFINITE
        return (ts[:k].copy(), ys[:k].copy(), hs[:0].copy(), coef[:0].copy(), ev_t[:0].copy(),
                ev_i[:0].copy(), stopped, nfev, njev, status, 0.0, facts[:k].copy())
    # initial step (Hairer & Wanner's simple estimate), unless the caller knows better
    h = h0
    if not h > 0.0:
        d0 = 0.0
        d1 = 0.0
        for i in range(n):
            sc = atol + rtol * abs(y[i])
            d0 += (y[i] / sc) ** 2
            d1 += (f0[i] / sc) ** 2
        d0 = math.sqrt(d0 / n)
        d1 = math.sqrt(d1 / n)
        h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        if not (h > 0.0 and h < np.inf):  # overflow in d0 or d1 (tiny atol): inf / inf
            h = 1e-6
        h = min(h, 1e-3 * (t_end - t0) + 1e-12)
    h = min(h, t_end - t)
    rejected_last = False
    steps = 0
    inv_n = 1.0 / n
    while t < t_end and stopped < 0:
        if t_end - t <= 4.0 * EPS * abs(t):  # what is left is below t's rounding: this is t_end
            ts[k - 1] = t_end
            break
        steps += 1
        if steps > max_steps:
            status = STATUS_MAX_STEPS
            break
        # a step has vanished when it cannot move t (h below t's rounding), or when, after a
        # rejection, it would move the state by less than its rounding (h |f| <= eps |y|): the
        # error estimate is then noise and h would only shrink. Written as `not h > ...` so
        # that a NaN h stops too. No absolute floor: the time scale is the problem's own.
        t_floor = 4.0 * EPS * abs(t)
        y_floor = EPS * max(1.0, _max_abs(y))
        f_norm = _max_abs(f0)
        tries = 0
        if tstops is not None:
            while i_stop < n_stops and not tstops[i_stop] > t + 4.0 * t_floor:
                i_stop += 1
        while True:
            last = False
            at_stop = False
            if t + h >= t_end or t + 1.0001 * h >= t_end:
                h = t_end - t
                last = True
            elif tstops is not None:
                if i_stop < n_stops and tstops[i_stop] < t_end and (t + h >= tstops[i_stop]
                                                                    or t + 1.0001 * h >= tstops[i_stop]):
                    h_wanted = h
                    h = tstops[i_stop] - t
                    at_stop = True
            if not (h > t_floor) or (tries > 0 and not (h * f_norm > y_floor)):
                status = STATUS_STEP_TOO_SMALL
                break
            tries += 1
            if a_j >= 0:
                for i in range(n):
                    geff[i] = s_j * gain[i]
            prepare(structured, h * GAMMA, geff, jx, jy, rj, tjac, w, cdt, hx, hmat, mat, piv,
                    dl, d, du, du2, ipiv, u, z, capm, cpiv)
            if a_j >= 0:
                sm_den = limit_prepare(structured, s_j, a_j, f0, gain, geff, jt, jx, jy, rj, tjac, w, cdt, hx,
                                       hmat, mat, piv, dl, d, du, du2, ipiv, z, capm, cpiv, tmp, y4,
                                       smu, smq, smw)
            ok = True
            ih = 1.0 / h
            err = 0.0
            # the six stages: one call site each for rhs and solve (they are inlined)
            for st in range(6):
                if st == 0:
                    for i in range(n):
                        rb[i] = f0[i]
                    if tstops is not None:
                        if dfdt:
                            for i in range(n):
                                rb[i] += h * STAGE_GAMMA[0] * fdt[i]
                else:
                    for i in range(n):
                        a = y[i]
                        for j in range(st):
                            a += STAGE_A[st, j] * kk[j, i]
                        stage[i] = a
                    sm, _ = rhs(t + STAGE_ALPHA[st] * h, stage, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj,
                                nodtj, gp, fs)
                    nfev += 1
                    if not sm > 0.0:
                        ok = False
                        break
                    if st == 1:
                        for i in range(n):
                            rb[i] = fs[i] + C21 * ih * kk[0, i]
                    else:
                        for i in range(n):
                            c = 0.0
                            for j in range(st):
                                c += STAGE_C[st, j] * kk[j, i]
                            rb[i] = fs[i] + ih * c
                    if tstops is not None:
                        if dfdt:
                            for i in range(n):
                                rb[i] += h * STAGE_GAMMA[st] * fdt[i]
                solve(structured, geff, jx, jy, rj, tjac, mat, piv, dl, d, du, du2, ipiv, z, capm,
                      cpiv, rb, kk[st], tmp, y4)
                if a_j >= 0:
                    limit_correct(smq, smw, sm_den, kk[st])
            if ok:
                for i in range(n):
                    y1[i] = stage[i] + kk[5, i]
                    sc = atol + rtol * max(abs(y[i]), abs(y1[i]))
                    err += (kk[5, i] / sc) ** 2
                err = math.sqrt(err * inv_n)
                if not (err == err):  # NaN
                    ok = False
            if ok and err <= 1.0:
                sm, big_t, s1, a1 = _events(t + h, y1, prm, goal, fixed, jt, tp, toff, gain, vmax, px, py, tj,
                                            dtj, gp, f1, g1, fa1)
                nfev += 1
                ok = sm > 0.0
            if ok and err <= 1.0:
                break
            # rejected: shrink (hard when a stage left the domain D)
            fac = 0.25 if not ok else max(0.2, 0.9 * err ** -0.25)
            h *= fac
            rejected_last = True
        if status != STATUS_OK:
            break
        if not _finite(f1, fa1):
            status = STATUS_NONFINITE  # the samples end at the last finite state
            break
        # the next step's Jacobian, at y1 (before event location reuses the workspace)
        jacobian_state(t + h, y1, big_t, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb,
                       yb, hmat, not structured)
        for i in range(n):
            tjac[i] = tj[i]
        s_j = s1
        a_j = a1
        njev += 1
        t_new = t_end if last else t + h
        if tstops is not None:
            if at_stop:
                t_new = tstops[i_stop]
            if dfdt:
                _time_derivative(t_new, y1, f1, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, ftmp,
                                 fdt)
                nfev += 1
        # accepted step [t, t + h]: dense output coefficients
        if k + 1 >= ts.shape[0]:
            ts, ys, hs, coef, facts = _grow(ts, ys, hs, coef, facts)
        j = k - 1
        for i in range(n):
            q1 = H21 * kk[0, i] + H22 * kk[1, i] + H23 * kk[2, i] + H24 * kk[3, i] + H25 * kk[4, i]
            q2 = H31 * kk[0, i] + H32 * kk[1, i] + H33 * kk[2, i] + H34 * kk[3, i] + H35 * kk[4, i]
            coef[j, 0, i] = y1[i] - y[i] + q1
            coef[j, 1, i] = q2 - q1
            coef[j, 2, i] = -q2
        hs[j] = h
        # events: downward crossings, located on the dense output
        first_t = np.inf
        first_i = -1
        n_new = 0
        for e in range(3):
            if not active[e] or not (g0[e] >= 0.0 and g1[e] <= 0.0):
                continue
            lo, glo, hi, ghi = 0.0, g0[e], 1.0, g1[e]
            if glo == 0.0:
                hi = 0.0
            else:
                side = 0
                tol = 4.0 * 2.220446049250313e-16 * max(1.0, abs(t_new)) / h
                for _ in range(100):
                    if hi - lo <= tol:
                        break
                    c = (lo * ghi - hi * glo) / (ghi - glo)
                    if not (lo < c < hi):
                        c = 0.5 * (lo + hi)
                    _dense_at(c, y, coef, j, yt)
                    _events(t + c * h, yt, prm, goal, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp,
                            ftmp, gt, fat)
                    gc = gt[e]
                    if gc > 0.0:
                        lo, glo = c, gc
                        if side == -1:
                            ghi *= 0.5
                        side = -1
                    elif gc < 0.0:
                        hi, ghi = c, gc
                        if side == 1:
                            glo *= 0.5
                        side = 1
                    else:
                        hi = c
                        break
            te = t + hi * h if hi < 1.0 else t_new
            if n_ev + 3 >= ev_t.shape[0]:
                ev_t2 = np.empty(2 * ev_t.shape[0])
                ev_i2 = np.empty(2 * ev_t.shape[0], np.int64)
                ev_t2[:n_ev] = ev_t[:n_ev]
                ev_i2[:n_ev] = ev_i[:n_ev]
                ev_t, ev_i = ev_t2, ev_i2
            ev_t[n_ev + n_new] = te
            ev_i[n_ev + n_new] = e
            n_new += 1
            if terminal[e] and te < first_t:
                first_t = te
                first_i = e
        # keep the events of this step up to the first terminal one
        m = 0
        for q in range(n_new):
            if ev_t[n_ev + q] <= first_t:
                ev_t[n_ev + m] = ev_t[n_ev + q]
                ev_i[n_ev + m] = ev_i[n_ev + q]
                m += 1
        n_ev += m
        if first_i >= 0:
            stopped = first_i
            _dense_at((first_t - t) / h, y, coef, j, yt)
            _events(first_t, yt, prm, goal, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, ftmp, gt, fat)
            nfev += 1
            ts[k] = first_t
            ys[k, :] = yt
            facts[k, :] = fat
            k += 1
            break
        ts[k] = t_new
        ys[k, :] = y1
        facts[k, :] = fa1
        k += 1
        t = t_new
        for i in range(n):
            y[i] = y1[i]
            f0[i] = f1[i]
        for e in range(3):
            g0[e] = g1[e]
        # next step size
        fac = 0.9 * err ** -0.25 if err > 0.0 else 6.0
        fac = min(6.0, max(0.2, fac))
        if rejected_last:
            fac = min(fac, 1.0)
        rejected_last = False
        if at_stop:   # the step was cut short at a knot: go on with the one it wanted
            h = max(h * fac, h_wanted)
        elif not last:
            h *= fac
        h = min(h, t_end - t) if t < t_end else h
    return (ts[:k].copy(), ys[:k].copy(), hs[:k - 1].copy(), coef[:k - 1].copy(), ev_t[:n_ev].copy(),
            ev_i[:n_ev].copy(), stopped, nfev, njev, status, h, facts[:k].copy())
