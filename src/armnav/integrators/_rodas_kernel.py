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

How it reads, top to bottom: the method as data (:data:`RODAS4`, a :class:`Rodas4Tableau`);
the linear algebra (dense LU, the tridiagonal factors, ``prepare``/``solve`` of M and the speed
limit's Sherman-Morrison correction); the records of the workspace (:class:`Point`,
:class:`StepMatrix`, :class:`Stages`, :class:`Probe`, :class:`Ends`, :class:`Output`,
:class:`Progress`); the events (their values, Illinois location on the dense output); one step
(its factors, its six stages, the error norm, the dense output's coefficients); the step-size
controller; and the driver of one mode: :func:`run_mode` allocates, evaluates the start, and
calls :func:`_steps` (the step loop) until the mode ends, growing the output (doubling) when
``_steps`` runs out of room. Its inputs are one record built by the model
(:class:`armnav.integrators.base.KernelInputs`), its result one too (``KernelRun``).

All functions are pure numba; the Python adapter is ``integrators/compiled.py``. Everything
the step loop runs is compiled without numba's reference counting (``_nrt=False``): with it,
the atomic increments and decrements on the arrays each helper takes were more than half of a
step's time at n = 6 (perf), and the records' fields would each be one more. ``_steps`` inlines
the parts that take the big records (``inline="always"``: a record passed to a call goes field
by field, 7 words an array) and calls the rest. No fastmath: the floating-point operations are
those written, in the order written, wherever a part's boundary falls. ``error_model="numpy"``:
a division by zero gives inf/NaN (a rejected step) instead of a check on every division.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

_C = globals().get("_COMPOSE")   # kernels.build() injects the composition of another term set
if _C is None:
    from ..terms import compose as _C
_CACHE = globals().get("_CACHE", True)
# the math of L_p, written once (armnav.terms.compose); the kernel only steps and solves
rhs_facts, rhs, jacobian_state, hessian_row, n_points, goal_gaps, speeds_by_kind = (
    _C.rhs_facts, _C.rhs, _C.jacobian_state, _C.hessian_row, _C.n_points, _C.goal_gaps, _C.speeds_by_kind)
from .base import KernelRun  # noqa: E402  (run_mode's result)

DENSE_MAX = 16

# Rodas4 as data: RODAS's method 1 (Hairer & Wanner, *Solving ODEs II*, Sec. IV.7, and their
# code rodas.f, subroutine ROCOE with METH = 1), in RODAS's transformed variables
# (no matrix-vector product with the Jacobian: stage s is at y + sum_j a[s][j] k_j and its
# right-hand side is f + (1/h) sum_j c[s][j] k_j; y_1 = stage 6 + k_6, and the embedded
# error estimate is k_6 itself). A global named tuple: numba freezes it into the compiled code
# as constants (each coefficient an immediate, as the scalars it replaces were).
class Rodas4Tableau(NamedTuple):
    """The coefficients of a Rosenbrock method in RODAS's form (Hairer & Wanner)."""

    gamma: float    # the diagonal gamma: each stage solves with I/(h gamma) - J
    a: tuple        # (6, 6) rows a[s][j], j < s: where stage s evaluates (row 6 = row 5 + k_5)
    c: tuple        # (6, 6) rows c[s][j], j < s: what stage s adds to its right-hand side
    alpha: tuple    # (6,) the stages' times t + alpha_s h (RODAS's C2..C4; 1, 1)
    d: tuple        # (6,) gamma_s of df/dt: stage s's right-hand side gains h d_s df/dt (RODAS's D1..D4)
    h: tuple        # (2, 5) the dense output's H21..H25 and H31..H35


RODAS4 = Rodas4Tableau(
    gamma=0.25,
    a=((0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
       (1.544, 0.0, 0.0, 0.0, 0.0, 0.0),
       (0.9466785280815826, 0.2557011698983284, 0.0, 0.0, 0.0, 0.0),
       (3.314825187068521, 2.896124015972201, 0.9986419139977817, 0.0, 0.0, 0.0),
       (1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 0.0, 0.0),
       (1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 0.0)),
    c=((0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
       (-5.6688, 0.0, 0.0, 0.0, 0.0, 0.0),
       (-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0, 0.0),
       (-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0.0, 0.0, 0.0),
       (7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0.0, 0.0),
       (8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054,
        0.0)),
    alpha=(0.0, 0.386, 0.21, 0.63, 1.0, 1.0),
    # d: a time-invariant run (no term depends on t) never reads it, and is unchanged by it
    d=(0.25, -0.1043, 0.1035, -0.03620000000000023, 0.0, 0.0),
    h=((10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823, 1.025137723295662),
       (-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386, -6.594389125716872)),
)
# the tables the stage loop indexes with its running stage number (frozen arrays, as before)
STAGE_A = np.array(RODAS4.a)
STAGE_C = np.array(RODAS4.c)
STAGE_ALPHA = np.array(RODAS4.alpha)
STAGE_GAMMA = np.array(RODAS4.d)

# goal layout: the mode's goal disk, gap = sign * (|X - c| - r), and the stall speed
GCX, GCY, GR, GSIGN, VSTALL = range(5)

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


# -- the records run_mode works with ----------------------------------------------------------
# The model's inputs come as one record (integrators.base.KernelInputs), the workspace as
# records of arrays allocated once per call; the parts take them whole (named, not 20
# positional arrays). The parts that take the big records (one step's factors and stages, the
# error norm, the dense output, the events) are inlined by numba into _steps, which is compiled
# without reference counting (_PART): called, a record is passed field by field (an array is 7
# words; 384 arguments for the stages: the kernel was 1.2x slower), and inlined into a function
# with reference counting each field read is an atomic increment and decrement (2.8x slower).
_PART = dict(cache=_CACHE, error_model="numpy", _nrt=False)

class Point(NamedTuple):
    """The composition's workspace at one state (:mod:`armnav.terms.compose`): px, py the joint
    positions P_0..P_n (eq. 1); tj, dtj the gradient and separable Hessian diagonal of the
    bracket's joint-space terms R (nodtj: empty, for evaluations that need no diagonal); gp the
    task-space terms' gradient over the joint positions, hb their Hessian's point blocks and yb
    the chain rule's work."""

    px: np.ndarray
    py: np.ndarray
    tj: np.ndarray
    dtj: np.ndarray
    nodtj: np.ndarray
    gp: np.ndarray
    hb: np.ndarray
    yb: np.ndarray


class StepMatrix(NamedTuple):
    """M = I/(h gamma) + diag(g) H at a step's start and its factors. The Hessian's pieces
    (terms.compose): jx, jy the levers J_i, rj = (X - a_p) . J_i, tjac the joint-space gradient
    there, w_m = G . (X - P_{m-1}), cdt = F dtj, hx = (Hxx, Hxy, Hyy); hmat the dense H. The
    dense path's LU: mat, piv; the structured path's tridiagonal factors dl, d, du, du2, ipiv and
    Woodbury pieces u, z, capm, cpiv (tmp, y4: its solves' work). The speed limit's scaled gains
    geff and Sherman-Morrison pieces smu, smq = M0^{-1} u, smw (see run_mode)."""

    jx: np.ndarray
    jy: np.ndarray
    rj: np.ndarray
    tjac: np.ndarray
    w: np.ndarray
    cdt: np.ndarray
    hx: np.ndarray
    hmat: np.ndarray
    mat: np.ndarray
    piv: np.ndarray
    dl: np.ndarray
    d: np.ndarray
    du: np.ndarray
    du2: np.ndarray
    ipiv: np.ndarray
    u: np.ndarray
    z: np.ndarray
    capm: np.ndarray
    cpiv: np.ndarray
    tmp: np.ndarray
    y4: np.ndarray
    geff: np.ndarray
    smu: np.ndarray
    smq: np.ndarray
    smw: np.ndarray


class Stages(NamedTuple):
    """One step's stages: kk the six increments k_1..k_6, stage the current stage's state, fs
    its right-hand side, rb the right-hand side of its linear system, y1 the step's end."""

    kk: np.ndarray
    stage: np.ndarray
    fs: np.ndarray
    rb: np.ndarray
    y1: np.ndarray


class Probe(NamedTuple):
    """The event locator's trial point: the state yt on the dense output, its right-hand side
    ftmp, event values gt and facts fat (ftmp is also the df/dt difference's work)."""

    yt: np.ndarray
    ftmp: np.ndarray
    gt: np.ndarray
    fat: np.ndarray


class Ends(NamedTuple):
    """The step's two ends: the state y, the RHS f0, f1 at t and t + h, the event values g0, g1
    (stall, domain, goal) there, the facts fa1 at the end (layout FX..FVLEN), and df/dt at the
    Jacobian's point fdt (dfdt only)."""

    y: np.ndarray
    f0: np.ndarray
    f1: np.ndarray
    g0: np.ndarray
    g1: np.ndarray
    fa1: np.ndarray
    fdt: np.ndarray


class Output(NamedTuple):
    """What run_mode returns, as it grows (see KernelRun)."""

    ts: np.ndarray
    ys: np.ndarray
    hs: np.ndarray
    coef: np.ndarray
    facts: np.ndarray
    ev_t: np.ndarray
    ev_i: np.ndarray


class Progress(NamedTuple):
    """Where the steps are: t, the next step h, the speed limit's s and joint a at the
    Jacobian's point, the samples k and events n_ev so far, the steps taken, the evaluations,
    the next time stop i_stop, whether the last step was rejected."""

    t: float
    h: float
    s_j: float
    a_j: int
    k: int
    n_ev: int
    steps: int
    nfev: int
    njev: int
    i_stop: int
    rejected_last: bool


# -- events -----------------------------------------------------------------------------------

@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _events(t, phi, inp, pt, dtj, fout, g, facts):
    """g = (stall, domain, goal gap) at (t, phi); fills fout with the RHS and facts with
    (X_x, X_y, L_p, |dX/dt|, max |v_i| of the angle joints, of the length joints), all of the
    limited velocity s v (an all-revolute chain, empty jt: every joint's is the angles'). Returns
    (margin, R, s, a): pt's px, py, tj, the diagonal dtj (unless empty) and R are what
    jacobian_state needs at phi, s and a what the speed limit adds to the Jacobian there."""
    n = phi.shape[0]
    smin, speed, lp, vm, big_t, s, a = rhs_facts(t, phi, inp.prm, inp.fixed, inp.jt, inp.tp, inp.toff, inp.gain,
                                                 inp.vmax, pt.px, pt.py, pt.tj, dtj, pt.gp, fout)
    facts[0] = pt.px[n]
    facts[1] = pt.py[n]
    facts[2] = lp
    facts[3] = speed
    facts[4] = vm
    facts[5] = 0.0
    if inp.jt.shape[0] > 0 and smin > 0.0:   # a mixed chain: each kind's own peak (its own unit)
        facts[4], facts[5] = speeds_by_kind(inp.jt, fout)
    gap, short = goal_gaps(pt.px, pt.py, n, inp.goal, inp.prm)
    g[0] = max(speed - inp.goal[VSTALL], -short)
    g[1] = smin
    g[2] = gap
    return smin, big_t, s, a


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _jacobian(t, y, big_t, inp, pt, m, dense):
    """The Hessian's pieces (and, dense, the whole H) at (t, y) into m, from the state of the
    right-hand side just evaluated there (pt, R = big_t); tjac keeps the gradient."""
    jacobian_state(t, y, big_t, inp.prm, inp.fixed, inp.jt, inp.tp, inp.toff, pt.px, pt.py, pt.tj, pt.dtj, pt.gp,
                   m.jx, m.jy, m.rj, m.w, m.cdt, m.hx, pt.hb, pt.yb, m.hmat, dense)
    for i in range(y.shape[0]):
        m.tjac[i] = pt.tj[i]


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _time_derivative(t, y, f, inp, pt, ftmp, out):
    """out = df/dt at (t, y), f = f(t, y), by a forward difference in t, as Hairer and
    Wanner's RODAS does without a user-supplied derivative (IDFX = 0): delta =
    sqrt(eps max(1e-5, |t|)). Forward, so that at a knot of a moving obstacle's path (where
    steps start, see `tstops`) it is the derivative of the piece ahead. 0 if t + delta is
    outside the domain. Overwrites pt's px, py, tj, gp."""
    n = y.shape[0]
    delt = math.sqrt(EPS * max(1e-5, abs(t)))
    sm, _ = rhs(t + delt, y, inp.prm, inp.fixed, inp.jt, inp.tp, inp.toff, inp.gain, inp.vmax, pt.px, pt.py, pt.tj,
                pt.nodtj, pt.gp, ftmp)
    for i in range(n):
        out[i] = (ftmp[i] - f[i]) / delt if sm > 0.0 else 0.0


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _dense_at(theta, y0, coef, j, out):
    """Rodas dense output y0 + theta A1 + theta^2 A2 + theta^3 A3 of interval j."""
    n = y0.shape[0]
    for i in range(n):
        out[i] = y0[i] + theta * (coef[j, 0, i] + theta * (coef[j, 1, i] + theta * coef[j, 2, i]))


@njit(inline="always", **_PART)
def _locate_events(inp, pt, pr, t, t_new, h, y, coef, j, g0, g1, ev_t, ev_i, n_ev):
    """The events of the accepted step [t, t + h] (interval j of coef): every watched event
    whose value crosses zero downward (g0 >= 0 >= g1), located by Illinois iterations on the
    dense output, appended to ev_t, ev_i from n_ev (room for 3 there), up to the first terminal
    one. Returns (how many were kept, the first terminal one's time and slot, -1 if none)."""
    first_t = np.inf
    first_i = -1
    n_new = 0
    for e in range(3):
        if not inp.active[e] or not (g0[e] >= 0.0 and g1[e] <= 0.0):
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
                _dense_at(c, y, coef, j, pr.yt)
                _events(t + c * h, pr.yt, inp, pt, pt.nodtj, pr.ftmp, pr.gt, pr.fat)
                gc = pr.gt[e]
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
        ev_t[n_ev + n_new] = te
        ev_i[n_ev + n_new] = e
        n_new += 1
        if inp.terminal[e] and te < first_t:
            first_t = te
            first_i = e
    # keep the events of this step up to the first terminal one
    m = 0
    for q in range(n_new):
        if ev_t[n_ev + q] <= first_t:
            ev_t[n_ev + m] = ev_t[n_ev + q]
            ev_i[n_ev + m] = ev_i[n_ev + q]
            m += 1
    return m, first_t, first_i


# -- one step ---------------------------------------------------------------------------------

@njit(inline="always", **_PART)
def _factor(structured, h, s_j, a_j, inp, f0, m):
    """Factor the step's matrix for the step size h (prepare) with the gains scaled by s_j
    (1 where the speed limit does not bind: the gains themselves, exactly); where it binds
    (a_j >= 0) its Sherman-Morrison pieces too. Returns their denominator 1 + w^T q (1 when the
    limit does not bind)."""
    # every step: gains left scaled from a step where the limit bound made a later step's matrix
    # wrong (and a resumed chunk, which starts unscaled, differ from one call)
    for i in range(inp.gain.shape[0]):
        m.geff[i] = s_j * inp.gain[i]
    prepare(structured, h * RODAS4.gamma, m.geff, m.jx, m.jy, m.rj, m.tjac, m.w, m.cdt, m.hx, m.hmat, m.mat,
            m.piv, m.dl, m.d, m.du, m.du2, m.ipiv, m.u, m.z, m.capm, m.cpiv)
    if a_j < 0:
        return 1.0
    return limit_prepare(structured, s_j, a_j, f0, inp.gain, m.geff, inp.jt, m.jx, m.jy, m.rj, m.tjac, m.w, m.cdt,
                         m.hx, m.hmat, m.mat, m.piv, m.dl, m.d, m.du, m.du2, m.ipiv, m.z, m.capm, m.cpiv, m.tmp,
                         m.y4, m.smu, m.smq, m.smw)


@njit(inline="always", **_PART)
def _stages(structured, t, h, y, f0, fdt, timed, a_j, sm_den, inp, pt, m, sg):
    """Rodas4's six stages from (t, y), f0 = f(t, y), with the factored matrix m: the
    increments into sg.kk, the last stage's state in sg.stage. Returns (whether every stage
    stayed in the domain D, the right-hand sides evaluated). timed: add each stage's
    h d_s df/dt (fdt)."""
    n = y.shape[0]
    kk = sg.kk
    ih = 1.0 / h
    nf = 0
    # the six stages: one call site each for rhs and solve (they are inlined)
    for st in range(6):
        if st == 0:
            for i in range(n):
                sg.rb[i] = f0[i]
            if timed:
                for i in range(n):
                    sg.rb[i] += h * STAGE_GAMMA[0] * fdt[i]
        else:
            for i in range(n):
                a = y[i]
                for j in range(st):
                    a += STAGE_A[st, j] * kk[j, i]
                sg.stage[i] = a
            sm, _ = rhs(t + STAGE_ALPHA[st] * h, sg.stage, inp.prm, inp.fixed, inp.jt, inp.tp, inp.toff, inp.gain,
                        inp.vmax, pt.px, pt.py, pt.tj, pt.nodtj, pt.gp, sg.fs)
            nf += 1
            if not sm > 0.0:
                return False, nf
            if st == 1:
                for i in range(n):
                    sg.rb[i] = sg.fs[i] + RODAS4.c[1][0] * ih * kk[0, i]
            else:
                for i in range(n):
                    c = 0.0
                    for j in range(st):
                        c += STAGE_C[st, j] * kk[j, i]
                    sg.rb[i] = sg.fs[i] + ih * c
            if timed:
                for i in range(n):
                    sg.rb[i] += h * STAGE_GAMMA[st] * fdt[i]
        solve(structured, m.geff, m.jx, m.jy, m.rj, m.tjac, m.mat, m.piv, m.dl, m.d, m.du, m.du2, m.ipiv, m.z,
              m.capm, m.cpiv, sg.rb, kk[st], m.tmp, m.y4)
        if a_j >= 0:
            limit_correct(m.smq, m.smw, sm_den, kk[st])
    return True, nf


@njit(inline="always", **_PART)
def _error_norm(y, sg, rtol, atol):
    """y_1 = stage 6 + k_6 into sg.y1, and the embedded estimate's error norm
    sqrt(mean((k_6 / sc)^2)), sc = atol + rtol max(|y|, |y_1|) (Hairer & Wanner's)."""
    n = y.shape[0]
    inv_n = 1.0 / n
    err = 0.0
    for i in range(n):
        sg.y1[i] = sg.stage[i] + sg.kk[5, i]
        sc = atol + rtol * max(abs(y[i]), abs(sg.y1[i]))
        err += (sg.kk[5, i] / sc) ** 2
    return math.sqrt(err * inv_n)


@njit(inline="always", **_PART)
def _dense_coefficients(y, sg, coef, j):
    """The accepted step's dense output (Rodas4's own, third order) into coef[j]:
    y(t + s h) = y + s A1 + s^2 A2 + s^3 A3."""
    kk = sg.kk
    d1, d2 = RODAS4.h
    for i in range(y.shape[0]):
        q1 = d1[0] * kk[0, i] + d1[1] * kk[1, i] + d1[2] * kk[2, i] + d1[3] * kk[3, i] + d1[4] * kk[4, i]
        q2 = d2[0] * kk[0, i] + d2[1] * kk[1, i] + d2[2] * kk[2, i] + d2[3] * kk[3, i] + d2[4] * kk[4, i]
        coef[j, 0, i] = sg.y1[i] - y[i] + q1
        coef[j, 1, i] = q2 - q1
        coef[j, 2, i] = -q2


# -- the step-size controller (Hairer & Wanner's, for the order-3 estimate) --------------------

@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _initial_step(t0, t_end, y, f0, rtol, atol):
    """The first step (Hairer & Wanner's simple estimate): 1% of |y| / |f| in the error's
    norm, 1e-6 when either is tiny, at most 0.1% of the interval."""
    n = y.shape[0]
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
    return min(h, 1e-3 * (t_end - t0) + 1e-12)


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _rejected_factor(ok, err):
    """How much a rejected step shrinks: hard (1/4) when a stage left the domain D."""
    return 0.25 if not ok else max(0.2, 0.9 * err ** -0.25)


@njit(cache=_CACHE, error_model="numpy", _nrt=False)
def _accepted_factor(err, rejected_last):
    """How much the step after an accepted one grows: 0.9 err^(-1/4) within [0.2, 6], at most
    1 right after a rejection."""
    fac = 0.9 * err ** -0.25 if err > 0.0 else 6.0
    fac = min(6.0, max(0.2, fac))
    if rejected_last:
        fac = min(fac, 1.0)
    return fac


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


@njit(**_PART)
def _put(ys, facts, k, y, fa):
    """Sample k's state and facts (element by element: a slice assignment may copy, and
    allocate)."""
    for i in range(y.shape[0]):
        ys[k, i] = y[i]
    for i in range(fa.shape[0]):
        facts[k, i] = fa[i]


@njit(**_PART)
def _steps(inp, structured, t_end, rtol, atol, max_steps, timed, tstops, pt, m, sg, pr, st, out, pg):
    """run_mode's steps from where pg (a :class:`Progress`) left off, until t_end, a terminal
    event, a failure, max_steps steps, or no room left in out for one more step's sample and
    events. Compiled without reference counting, with the parts above inlined into it (their
    records are then only names). timed: the stages add df/dt (a moving obstacle). Returns (out
    full, the new Progress, stopped, status)."""
    t, h, s_j, a_j, k, n_ev, steps, nfev, njev, i_stop, rejected_last = pg
    y, f0, f1, g0, g1, fa1, fdt = st
    ts, ys, hs, coef, facts, ev_t, ev_i = out
    n = y.shape[0]
    s1 = s_j
    a1 = a_j
    stopped = -1
    status = STATUS_OK
    full = False
    n_stops = 0
    if tstops is not None:
        n_stops = tstops.shape[0]
    h_wanted = 0.0
    at_stop = False
    sm_den = 1.0
    err = 0.0
    while t < t_end and stopped < 0:
        if t_end - t <= 4.0 * EPS * abs(t):  # what is left is below t's rounding: this is t_end
            ts[k - 1] = t_end
            break
        if k + 1 >= out.ts.shape[0] or n_ev + 3 >= out.ev_t.shape[0]:
            full = True   # no room for this step's sample or events: run_mode grows them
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
        # try the step, shrinking it until its error is within the tolerance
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
            sm_den = _factor(structured, h, s_j, a_j, inp, f0, m)
            ok, nf = _stages(structured, t, h, y, f0, fdt, timed, a_j, sm_den, inp, pt, m, sg)
            nfev += nf
            err = 0.0
            if ok:
                err = _error_norm(y, sg, rtol, atol)
                if not (err == err):  # NaN
                    ok = False
            if ok and err <= 1.0:
                sm, big_t, s1, a1 = _events(t + h, sg.y1, inp, pt, pt.dtj, f1, g1, fa1)
                nfev += 1
                ok = sm > 0.0
            if ok and err <= 1.0:
                break
            h *= _rejected_factor(ok, err)
            rejected_last = True
        if status != STATUS_OK:
            break
        if not _finite(f1, fa1):
            status = STATUS_NONFINITE  # the samples end at the last finite state
            break
        # the next step's Jacobian, at y1 (before event location reuses the workspace)
        _jacobian(t + h, sg.y1, big_t, inp, pt, m, not structured)
        s_j = s1
        a_j = a1
        njev += 1
        t_new = t_end if last else t + h
        if tstops is not None:
            if at_stop:
                t_new = tstops[i_stop]
            if timed:
                _time_derivative(t_new, sg.y1, f1, inp, pt, pr.ftmp, fdt)
                nfev += 1
        # accepted step [t, t + h]: its dense output, then the events in it
        j = k - 1
        _dense_coefficients(y, sg, coef, j)
        hs[j] = h
        n_kept, first_t, first_i = _locate_events(inp, pt, pr, t, t_new, h, y, coef, j, g0, g1, ev_t, ev_i, n_ev)
        n_ev += n_kept
        if first_i >= 0:
            stopped = first_i
            _dense_at((first_t - t) / h, y, coef, j, pr.yt)
            _events(first_t, pr.yt, inp, pt, pt.nodtj, pr.ftmp, pr.gt, pr.fat)
            nfev += 1
            ts[k] = first_t
            _put(ys, facts, k, pr.yt, pr.fat)
            k += 1
            break
        ts[k] = t_new
        _put(ys, facts, k, sg.y1, fa1)
        k += 1
        t = t_new
        for i in range(n):
            y[i] = sg.y1[i]
            f0[i] = f1[i]
        for e in range(3):
            g0[e] = g1[e]
        fac = _accepted_factor(err, rejected_last)
        rejected_last = False
        if at_stop:   # the step was cut short at a knot: go on with the one it wanted
            h = max(h * fac, h_wanted)
        elif not last:
            h *= fac
        h = min(h, t_end - t) if t < t_end else h
    return full, Progress(t, h, s_j, a_j, k, n_ev, steps, nfev, njev, i_stop, rejected_last), stopped, status


@njit(cache=_CACHE, error_model="numpy")
def _grow(out, k, n_ev):
    """out with room for one more step: the samples' arrays doubled if k + 1 samples fill them,
    the events' if n_ev + 3 events do."""
    ts, ys, hs, coef, facts, ev_t, ev_i = out
    n = ys.shape[1]
    if k + 1 >= ts.shape[0]:
        c = ts.shape[0]
        ts2 = np.empty(2 * c)
        ys2 = np.empty((2 * c, n))
        hs2 = np.empty(2 * c)
        coef2 = np.empty((2 * c, 3, n))
        facts2 = np.empty((2 * c, NFACTS))
        ts2[:c] = ts
        ys2[:c] = ys
        hs2[:c] = hs
        coef2[:c] = coef
        facts2[:c] = facts
        ts, ys, hs, coef, facts = ts2, ys2, hs2, coef2, facts2
    if n_ev + 3 >= ev_t.shape[0]:
        c = ev_t.shape[0]
        ev_t2 = np.empty(2 * c)
        ev_i2 = np.empty(2 * c, np.int64)
        ev_t2[:c] = ev_t
        ev_i2[:c] = ev_i
        ev_t, ev_i = ev_t2, ev_i2
    return Output(ts, ys, hs, coef, facts, ev_t, ev_i)


@njit(cache=_CACHE, error_model="numpy")
def run_mode(inp, t0, y0, t_end, rtol, atol, structured, max_steps, h0, dfdt=False, tstops=None):
    """Integrate one mode from (t0, y0) until t_end or the first terminal event.

    inp is the model's record of the mode (:class:`armnav.integrators.base.KernelInputs`):
    prm the mode's scalars, goal its goal (layout GCX..VSTALL), fixed and jt the chain
    (``terms.chain``), tp, toff the terms' parameters (``terms.compose``), gain, vmax (n,) the
    joint speed limits or empty for none, active/terminal (3,) bool: which of the events
    (stall, domain, goal) are watched, and which of them end the run. All events fire on a
    downward zero crossing, located by Illinois iterations on the dense output. The dense
    path (not structured) takes the whole Hessian, non-separable terms included; the
    structured one needs an all-revolute chain.

    tstops None: the right-hand side does not depend on t, and this function is compiled
    without any of what follows (numba prunes the branches on ``tstops is not None``: a
    time-invariant run steps through the same code as before time existed). Else, sorted,
    the times where df/dt jumps (the knots of a path; may be empty): a step ends there rather
    than cross one (the error estimate assumes a smooth f); and with dfdt (a moving obstacle)
    each stage's right-hand side gains h d_s df/dt (RODAS4.d), df/dt taken once per
    Jacobian (:func:`_time_derivative`, one more evaluation).

    Where the speed limit binds (s < 1, active joint a) the Jacobian is s (J - v J_a / v_a)
    (``speed_limit.limited_jacobian``), so each step's matrix is M0 + u w^T: M0 the unlimited
    one with the gains scaled by s (the same dense or structured factorisation), u = s v / v_a
    and w = J_a = -g_a H_a (row a of H in O(n)), solved exactly by Sherman-Morrison: one extra
    solve per step.

    Returns a :class:`armnav.integrators.base.KernelRun`: (ts (k,), ys (k, n), hs (k-1,),
    coef (k-1, 3, n), ev_t, ev_i, stopped_by, nfev, njev, status, h_last, facts (k, NFACTS)):
    interval j's dense output is ys[j] + s A1 + s^2 A2 + s^3 A3 with s = (t - ts[j]) / hs[j];
    facts[i] holds what the result needs at sample i, from the RHS evaluated there anyway
    (layout FX .. FVLEN).
    """
    n = y0.shape[0]
    out = Output(np.empty(64), np.empty((64, n)), np.empty(64), np.empty((64, 3, n)), np.empty((64, NFACTS)),
                 np.empty(16), np.empty(16, np.int64))
    ts, ys, facts = out.ts, out.ys, out.facts
    npt = n_points(n, inp.prm)   # n + 1 for one chain (several arms: one base each)
    nd = n if not structured else 1
    pt = Point(np.empty(npt), np.empty(npt), np.zeros(n), np.zeros(n), np.zeros(0), np.zeros((2, npt)),
               np.zeros((npt, 7)), np.empty((2, npt)))
    m = StepMatrix(np.empty(n), np.empty(n), np.empty(n), np.zeros(n), np.empty(n), np.empty(n), np.empty(3),
                   np.empty((nd, nd)), np.empty((nd, nd)), np.empty(nd, np.int64),
                   np.empty(max(n - 1, 1)), np.empty(n), np.empty(max(n - 1, 1)), np.empty(max(n - 2, 1)),
                   np.empty(n, np.int64), np.empty((4, n)), np.empty((4, n)), np.empty((4, 4)),
                   np.empty(4, np.int64), np.empty(n), np.empty(4), inp.gain.copy(), np.empty(n), np.empty(n),
                   np.empty(n))
    sg = Stages(np.empty((6, n)), np.empty(n), np.empty(n), np.empty(n), np.empty(n))
    pr = Probe(np.empty(n), np.empty(n), np.empty(3), np.empty(NFACTS))
    # f0, f1: the RHS at the step's ends; g0, g1: the event values (stall, domain, goal) there;
    # fa1: the facts at the step's end (layout FX..FVLEN); fdt: df/dt at the Jacobian's point
    t = t0
    y = y0.copy()
    st = Ends(y, np.empty(n), np.empty(n), np.empty(3), np.empty(3), np.empty(NFACTS), np.zeros(n))
    f0, g0, fa1, fdt = st.f0, st.g0, st.fa1, st.fdt
    timed = False   # stages with df/dt (a moving obstacle)
    if tstops is not None:
        if dfdt:
            timed = True
    nfev = 1
    _, big_t, s_j, a_j = _events(t, y, inp, pt, pt.dtj, f0, g0, fa1)
    # the Jacobian at the start of each step comes from the state of the RHS evaluated there
    _jacobian(t, y, big_t, inp, pt, m, not structured)
    njev = 1
    if tstops is not None:
        if dfdt:
            _time_derivative(t, y, f0, inp, pt, pr.ftmp, fdt)
            nfev += 1
    facts[0, :] = fa1
    ts[0] = t
    ys[0, :] = y
    k = 1
    stopped = -1
    status = STATUS_OK
    if not _finite(f0, fa1):
        status = STATUS_NONFINITE
        return KernelRun(ts[:k].copy(), ys[:k].copy(), out.hs[:0].copy(), out.coef[:0].copy(),
                         out.ev_t[:0].copy(), out.ev_i[:0].copy(), stopped, nfev, njev, status, 0.0, facts[:k].copy())
    h = h0 if h0 > 0.0 else _initial_step(t0, t_end, y, f0, rtol, atol)   # unless the caller knows better
    h = min(h, t_end - t)
    pg = Progress(t, h, s_j, a_j, k, 0, 0, nfev, njev, 0, False)
    while True:
        full, pg, stopped, status = _steps(inp, structured, t_end, rtol, atol, max_steps, timed, tstops, pt, m,
                                           sg, pr, st, out, pg)
        if not full:
            break
        out = _grow(out, pg.k, pg.n_ev)
    k, n_ev = pg.k, pg.n_ev
    return KernelRun(out.ts[:k].copy(), out.ys[:k].copy(), out.hs[:k - 1].copy(), out.coef[:k - 1].copy(),
                     out.ev_t[:n_ev].copy(), out.ev_i[:n_ev].copy(), stopped, pg.nfev, pg.njev, status, pg.h,
                     out.facts[:k].copy())
