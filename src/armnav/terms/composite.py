"""Several arms in one workspace (MATH.md section 11): the composite L = sum_a L_a, compiled.

Arm a's L_a is eq. (8) of its own chain, landmarks, target and mode, with the other arms'
points P^b_0..P^b_{n_b} (base, joints, end effector) among its obstacles: disks of radius
R_ab = r_a + r_b and weight beta_arm, through section 8's clearance W. Every arm moves down
the gradient of the whole, q_a' = -g_a dL/dq_a, so that dL/dt = -sum_a g_a |dL/dq_a|^2 <= 0
in every combination of modes. dL/dq_a has two parts:

- dL_a/dq_a with the other arms' points held: arm a's own composition
  (:mod:`armnav.terms.compose`), after the disks are written into its obstacle term;
- sum_{b != a} dL_b/dq_a: arm a's points are disks of arm b's barrier, so
  F_b D_a^T c_{b->a} with c_{b->a,k} = sum over b's links of d(beta/W)/do at o = P^a_k.

The pairs carry the floor of eq. (8') like every obstacle barrier: L_a = F_a (... + R_a^pair)
+ eps_a (B_a + R_a^pair), so below F_a stands for F_a + eps_a wherever it weights a barrier
(everywhere but the bracket's own product rj_a R_a^pair).

The Hessian: arm a's own block (``compose.full_hessian``, disks held), and per ordered pair
(a's links, b's points), with rj_a = D_a^T (X_a - a_a):

    [a, b] += rj_a (D_b^T c_{a->b})^T + F_a D_a^T H_{P^a o} D_b,   [b, a] += its transpose,
    [b, b] += F_a (D_b^T H_oo D_b - W(c_{a->b}))       (terms.chain's pull-backs),

every block from :func:`armnav.terms.obstacles.segment_disk`, the one formula of a pair.
Cost O(K^2 n^2) for the gradient and for the Hessian (dense: K n states): every segment-point
pair once per call, the cross blocks by pull-backs (:func:`_pair`).

Everything takes the arrays the Rodas4 kernel passes (the interface of ``compose``), packed
by :mod:`armnav.run.arms_driver`: ``prm`` holds the layout (below) and every arm's mode scalars, q,
fixed, jt, gain and vmax are the arms' stacked, tp/toff each arm's term parameters one after
another (its obstacle term ending with the other arms' disks), px, py every arm's points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import MAX_TERMS
from .barrier import barrier, outside
from .obstacles import closest, link_blocks, link_point, segment_disk, set_center, slot

# the one-chain composition whose terms and chain every arm uses: the package's, or one that
# integrators.kernels.build_composite injects for other terms or joint types (its chain with it)
_C = globals().get("_COMPOSE")
if _C is None:
    from . import compose as _C
_chain = _C._chain
TERMS = _C.TERMS

_CACHE = globals().get("_CACHE", True)
_JIT = dict(cache=_CACHE, error_model="numpy")
_JIT_NONRT = dict(_JIT, _nrt=False)   # what the kernel calls from its helpers compiled without NRT

# prm layout: [K, the pairs' range rho (inf: none), where the work region starts in tp (after
# every arm's term parameters; its size work_size), then per arm AB entries: n_a, offsets of its
# states, points, term parameters (and their count), term offsets; 1 if all revolute; its first
# disk; its mode]
HEAD = 3
RANGE = 1
WORK = 2
AN, AQ, AP, ATP, ATL, ATO, AREV, ADISK = range(8)
AMODE = 8
AB = AMODE + _C.NPRM
NTOFF = MAX_TERMS + 1
OBSTACLES = [t.name for t in TERMS].index("obstacles")   # the slot that holds the disks
# goal layout: VSTALL as compose's, then per arm (cx, cy, r, sign, 1 if its event switches)
GHEAD = 5
GB = 5


@njit(**_JIT_NONRT)
def work_size(k, npt, mx):
    """The size of the composite's work region in tp (prm[WORK]): jacobian_state's buffers for K
    arms of npt points in all, mx = the most points of one arm (a named place the model packs
    once, so that no call allocates). Its layout is :func:`_carve`'s."""
    return 2 * k + 18 * npt + 8 * mx + 2 * mx * mx + 11 * mx + mx * mx


@njit(inline="always", **_JIT)
def _arm(prm, a):
    b = HEAD + a * AB
    return (int(prm[b + AN]), int(prm[b + AQ]), int(prm[b + AP]), int(prm[b + ATP]), int(prm[b + ATL]),
            int(prm[b + ATO]), prm[b + AREV] > 0.0, int(prm[b + ADISK]), b + AMODE)


@njit(**_JIT_NONRT)
def n_points(n, prm):
    """How many joint positions the stacked arms have: n states, K bases."""
    return n + int(prm[0])


@njit(**_JIT_NONRT)
def positions(q, prm, fixed, jt, tp, toff, px, py):
    """Every arm's points P^a_0..P^a_n (eq. 1) into px, py, and the other arms' points
    written into each arm's obstacle term as its disks."""
    k = int(prm[0])
    for a in range(k):
        n, qo, po, _, _, _, rev, _, mo = _arm(prm, a)
        jta = jt[0:0] if rev else jt[qo:qo + n]
        _chain.positions(q[qo:qo + n], prm[mo + _C.BX], prm[mo + _C.BY], fixed[qo:qo + n], jta,
                         px[po:po + n + 1], py[po:po + n + 1])
    for a in range(k):
        _, _, _, to, _, oo, _, dk, _ = _arm(prm, a)
        o = to + toff[oo + OBSTACLES]
        j = dk
        for b in range(k):
            if b == a:
                continue
            nb, _, pb, _, _, _, _, _, _ = _arm(prm, b)
            for i in range(nb + 1):
                set_center(tp, o, j, px[pb + i], py[pb + i])
                j += 1


@njit(inline="always", **_JIT_NONRT)
def _own_obstacles(tp, toff, to, oo, dk):
    """Set an arm's obstacle term to count its own obstacles only (dk: the other arms' disks
    after them are left out); returns (where the count is, the full count) to restore it, or
    (-1, 0) when the arm has no fixed-obstacle term (one arm, only moving obstacles: its slot
    would then be the next term's, whose count must stay)."""
    if toff[oo + OBSTACLES + 1] <= toff[oo + OBSTACLES]:
        return -1, 0.0
    o = to + toff[oo + OBSTACLES]
    full = tp[o]
    tp[o] = dk
    return o, full


@njit(inline="always", **_JIT)
def _factor(prm, mo, px, py, po, n):
    """F_a = |X_a - a_p|^2 / 2 and X_a - a_p."""
    rx = px[po + n] - prm[mo + _C.AX]
    ry = py[po + n] - prm[mo + _C.AY]
    return 0.5 * (rx * rx + ry * ry), rx, ry


@njit(inline="always", **_JIT)
def _reach(prm, rr):
    """(k = 1/W_c, pad = R + rho) of a pair of radius R = rr under the pairs' range rho
    (MATH.md section 11); (0, inf) without a range: psi = 1/W, nothing culled."""
    rho = prm[RANGE]
    if rho == np.inf:
        return 0.0, np.inf
    return 2.0 / (rho * (2.0 * rr + rho)), rr + rho


@njit(inline="always", **_JIT)
def _box(px, py, p0, n):
    """The bounding box (lo_x, hi_x, lo_y, hi_y) of points p0 .. p0 + n."""
    lo_x = hi_x = px[p0]
    lo_y = hi_y = py[p0]
    for i in range(p0 + 1, p0 + n + 1):
        lo_x = min(lo_x, px[i])
        hi_x = max(hi_x, px[i])
        lo_y = min(lo_y, py[i])
        hi_y = max(hi_y, py[i])
    return lo_x, hi_x, lo_y, hi_y


@njit(inline="always", **_JIT)
def _apart(px, py, pa, na, pb, nb, pad):
    """Whether arm a's points (pa, na links) and arm b's are farther apart than pad in x or in
    y (their bounding boxes grown by pad do not meet): every pair of them is beyond the range."""
    if pad == np.inf:
        return False
    a0, a1, a2, a3 = _box(px, py, pa, na)
    b0, b1, b2, b3 = _box(px, py, pb, nb)
    return b0 > a1 + pad or a0 > b1 + pad or b2 > a3 + pad or a2 > b3 + pad


@njit(inline="always", **_JIT)
def _far(ax, ay, ux, uy, ox, oy, pad):
    """Whether the point o is outside the link's bounding box grown by pad (a culled pair)."""
    return outside(ox, oy, min(ax, ax + ux) - pad, max(ax, ax + ux) + pad, min(ay, ay + uy) - pad,
                   max(ay, ay + uy) + pad)


@njit(inline="always", **_JIT)
def _link_point(ax, ay, ux, uy, inv_uu, ox, oy, rr, beta, kr):
    """:func:`armnav.terms.obstacles.link_point` (beta/W) without a range (kr = 0, the same
    arithmetic), section 12's beta psi(W) with one."""
    if kr == 0.0:
        return link_point(ax, ay, ux, uy, inv_uu, ox, oy, rr, beta)
    w, _, ex, ey, sp, _ = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
    psi, d1, _ = barrier(w, beta, kr)
    return psi, w, d1, ex, ey, sp


@njit(inline="always", **_JIT)
def _segment_disk(ax, ay, bx, by, ox, oy, rr, beta, kr):
    """:func:`armnav.terms.obstacles.segment_disk` without a range (kr = 0), with beta psi',
    beta psi'' in place of the derivatives of beta/W with one (MATH.md section 11)."""
    if kr == 0.0:
        return segment_disk(ax, ay, bx, by, ox, oy, rr, beta)
    ux = bx - ax
    uy = by - ay
    inv_uu = 1.0 / (ux * ux + uy * uy)
    w, _, ex, ey, sp, interior = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
    psi, c1, c2 = barrier(w, beta, kr)
    ch = -c1 * inv_uu if interior else 0.0
    return psi, w, c1, c2, ch, ex, ey, ux, uy, 1.0 - sp, sp


@njit(inline="always", **_JIT)
def _pair_value(px, py, prm, tp, toff, a):
    """Arm a's R_a^pair = sum over the other arms' points and its links of beta psi(W) (the
    value alone, with the range's culling) and the smallest W evaluated."""
    k = int(prm[0])
    na, _, pa, to, _, oo, _, dk, _ = _arm(prm, a)
    o = to + toff[oo + OBSTACLES]
    j = dk
    rp = 0.0
    wmin = np.inf
    for b in range(k):
        if b == a:
            continue
        nb, _, pb, _, _, _, _, _, _ = _arm(prm, b)
        kr, pad = _reach(prm, tp[slot(o, j) + 2])
        if _apart(px, py, pa, na, pb, nb, pad):
            j += nb + 1
            continue
        for kk in range(nb + 1):
            base = slot(o, j)
            j += 1
            ox, oy = px[pb + kk], py[pb + kk]
            for i in range(na):
                ax, ay = px[pa + i], py[pa + i]
                ux, uy = px[pa + i + 1] - ax, py[pa + i + 1] - ay
                if _far(ax, ay, ux, uy, ox, oy, pad):
                    continue
                psi, w, _, _, _, _ = _link_point(ax, ay, ux, uy, 1.0 / (ux * ux + uy * uy), ox, oy, tp[base + 2],
                                                 tp[base + 3], kr)
                if not w >= wmin:
                    wmin = w
                rp += psi
    return rp, wmin


@njit(inline="always", **_JIT_NONRT)
def _flag_near(prm, tp, toff, px, py, flag):
    """flag[a] = 1 where some other arm is within the pairs' range of arm a (their boxes grown
    by R_ab + rho meet; symmetric), else 0; every arm without a range. Returns whether any is:
    where none is, every pair is exactly 0 with its derivatives and its work is skipped."""
    k = int(prm[0])
    anyn = prm[RANGE] == np.inf
    for a in range(k):
        flag[a] = 1.0 if anyn else 0.0
    for a in range(k if not anyn else 0):
        na, _, pa, to, _, oo, _, dk, _ = _arm(prm, a)
        o = to + toff[oo + OBSTACLES]
        j = dk
        for b in range(k):
            if b == a:
                continue
            nb, _, pb, _, _, _, _, _, _ = _arm(prm, b)
            if not _apart(px, py, pa, na, pb, nb, _reach(prm, tp[slot(o, j) + 2])[1]):
                flag[a] = 1.0
                anyn = True
            j += nb + 1
    return anyn


@njit(fastmath={"reassoc", "nsz"}, **_JIT_NONRT)
def rhs_facts(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    """out = s v, v = -g dL/dq of the composite (module docstring), s the one speed-limit
    factor of all joints (MATH.md section 8). Returns compose's (margin, speed, L, max |s v_i|,
    0, s, a), the speed the fastest end effector's.

    Each arm's own composition runs without the other arms' disks (its obstacle count set to
    its own for the call); every segment-point pair is then evaluated once, here, for both of
    its parts: arm a's L_a = F_a (... + R_a^pair) adds R_a^pair rj_a + F_a D_a^T dR/dP^a to
    dL_a/dq_a (rj_a = D_a^T (X_a - a_a), X_a's column of the bracket), and F_a D_b^T c_{a->b}
    to dL/dq_b. Nothing here allocates: the kernel calls it without NRT (gp and tj, done with,
    hold the pairs' task-space gradients and their pull-backs)."""
    k = int(prm[0])
    none = vmax[0:0]
    smin = np.inf
    total = 0.0
    for a in range(k):   # each arm's own composition (its points P^a into px, py first)
        n, qo, po, to, tl, oo, rev, dk, mo = _arm(prm, a)
        jta = jt[0:0] if rev else jt[qo:qo + n]
        o, full = _own_obstacles(tp, toff, to, oo, dk)   # its own obstacles only: the pairs are below
        sm, _, lp, _, _, _, _ = _C.rhs_facts(t, q[qo:qo + n], prm[mo:mo + _C.NPRM], fixed[qo:qo + n], jta,
                                             tp[to:to + tl], toff[oo:oo + NTOFF], gain[qo:qo + n], none,
                                             px[po:po + n + 1], py[po:po + n + 1], tj[qo:qo + n], dtj[0:0],
                                             gp[:, po:po + n + 1], out[qo:qo + n])
        if o >= 0:
            tp[o] = full
        if not sm >= smin:
            smin = sm
        total += lp
    if not smin > 0.0:
        return smin, 0.0, 0.0, 0.0, 0.0, 1.0, -1
    flag = tp[int(prm[WORK]):int(prm[WORK]) + k]   # flag[a] = 1: some other arm within the range of arm a
    anyn = _flag_near(prm, tp, toff, px, py, flag)
    if not anyn:   # every pair beyond the range: exactly 0 with its derivatives (the arms' own v stands)
        return _finish(q, prm, fixed, jt, vmax, px, py, smin, total, out)
    for i in range(gp.shape[1]):
        gp[0, i] = 0.0
        gp[1, i] = 0.0
    for a in range(k):   # every pair once: F-weighted gradients over every arm's points into gp
        na, qa, pa, to, _, oo, _, dk, ma = _arm(prm, a)
        fa, _, _ = _factor(prm, ma, px, py, pa, na)
        fe = fa + prm[ma + _C.EPS]   # the pairs' weight F_a + eps (eq. 8')
        o = to + toff[oo + OBSTACLES]
        rp = 0.0
        near = flag[a] > 0.0   # with a range: only when some other arm is within it
        for i in range(na if near else 0):   # link by link: its end points' gradients summed here
            ax, ay = px[pa + i], py[pa + i]
            ux, uy = px[pa + i + 1] - ax, py[pa + i + 1] - ay
            inv_uu = 1.0 / (ux * ux + uy * uy)
            gax = 0.0
            gay = 0.0
            gbx = 0.0
            gby = 0.0
            j = dk
            for b in range(k):
                if b == a:
                    continue
                nb, _, pb, _, _, _, _, _, _ = _arm(prm, b)
                kr, pad = _reach(prm, tp[slot(o, j) + 2])
                for kk in range(nb + 1):
                    base = slot(o, j)
                    j += 1
                    if kr > 0.0 and _far(ax, ay, ux, uy, px[pb + kk], py[pb + kk], pad):
                        continue
                    psi, w, c1, ex, ey, sp = _link_point(ax, ay, ux, uy, inv_uu, px[pb + kk], py[pb + kk],
                                                         tp[base + 2], tp[base + 3], kr)
                    if not w >= smin:
                        smin = w
                    rp += psi
                    c = fe * c1
                    cs = c * sp
                    gbx += cs * ex
                    gby += cs * ey
                    gax += (c - cs) * ex
                    gay += (c - cs) * ey
                    gp[0, pb + kk] -= c * ex
                    gp[1, pb + kk] -= c * ey
            gp[0, pa + i] += gax
            gp[1, pa + i] += gay
            gp[0, pa + i + 1] += gbx
            gp[1, pa + i + 1] += gby
        total += fe * rp
        tj[qa] = rp   # kept for the pull-backs below (tj is scratch now)
    if not smin > 0.0:
        return smin, 0.0, 0.0, 0.0, 0.0, 1.0, -1
    for a in range(k):
        n, qo, po, _, _, _, rev, _, mo = _arm(prm, a)
        if not flag[a] > 0.0:
            continue   # no pair near arm a: its R^pair and gp at its points are 0
        jta = jt[0:0] if rev else jt[qo:qo + n]
        rp = tj[qo]
        _, rx, ry = _factor(prm, mo, px, py, po, n)
        ga = tj[qo:qo + n]
        xx, xy = px[po + n], py[po + n]
        for i in range(n):   # R_a^pair rj_a
            cx, cy = _chain.column(i, q[qo:qo + n], fixed[qo:qo + n], jta, px[po:po + n + 1], py[po:po + n + 1], xx, xy)
            ga[i] = rp * (cx * rx + cy * ry)
        _chain.pull_back(q[qo:qo + n], fixed[qo:qo + n], jta, px[po:po + n + 1], py[po:po + n + 1],
                         gp[:, po:po + n + 1], ga)
        for i in range(n):
            out[qo + i] -= gain[qo + i] * ga[i]
    return _finish(q, prm, fixed, jt, vmax, px, py, smin, total, out)


@njit(inline="always", **_JIT_NONRT)
def _finish(q, prm, fixed, jt, vmax, px, py, smin, total, out):
    """rhs_facts' return, from the velocity of every arm: the speed limit's one factor, the
    largest |s v_i| and the fastest end effector's speed."""
    k = int(prm[0])
    n_all = q.shape[0]
    s, ia = _C.speed_limit(vmax, out)   # one factor for every arm's joints
    vm = 0.0
    for i in range(n_all):
        vm = max(vm, abs(out[i]))
    speed = 0.0
    for a in range(k):
        n, qo, po, _, _, _, rev, _, _ = _arm(prm, a)
        jta = jt[0:0] if rev else jt[qo:qo + n]
        vx = 0.0
        vy = 0.0
        for i in range(n):
            cx, cy = _chain.column(i, q[qo:qo + n], fixed[qo:qo + n], jta, px[po:po + n + 1], py[po:po + n + 1],
                                   px[po + n], py[po + n])
            vx += out[qo + i] * cx
            vy += out[qo + i] * cy
        speed = max(speed, math.sqrt(vx * vx + vy * vy))
    return smin, speed, total, vm, 0.0, s, ia


@njit(**_JIT_NONRT)
def rhs(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    """out = s v (see rhs_facts). Returns (margin, speed)."""
    smin, speed, _, _, _, _, _ = rhs_facts(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)
    return smin, speed


@njit(**_JIT)
def jacobian_state(t, q, big_r, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb,
                   hmat, dense):
    """hmat = the whole Hessian of L at q (dense, exact; module docstring). Returns 0.

    Every segment-point pair is evaluated once (:func:`_pair`), for all of its parts; each
    arm's own block then runs its terms without the other arms' disks and adds the pairs'
    share of R, of its gradient and of its point blocks (as the obstacle term would)."""
    k = int(prm[0])
    n_all = q.shape[0]
    npt = px.shape[0]
    positions(q, prm, fixed, jt, tp, toff, px, py)
    for i in range(n_all):
        for j in range(n_all):
            hmat[i, j] = 0.0
    mx = 1
    for a in range(k):
        mx = max(mx, _arm(prm, a)[0] + 1)
    # the pairs' work, carved from the work region the model packed into tp (no call allocates)
    w0 = int(prm[WORK])
    if not (w0 > 0 and tp.shape[0] >= w0 + work_size(k, npt, mx)):
        raise ValueError("the composite's tp has no work region (pack it with terms.composite.work_size)")
    buf = tp[w0:w0 + work_size(k, npt, mx)]
    flag = buf[0:k]   # flag[a] = 1: some other arm within the range of arm a
    anyn = _flag_near(prm, tp, toff, px, py, flag)
    for a in range(k if anyn else 0):   # rj_a = D_a^T (X_a - a_a): the pairs' cross blocks need it
        n, qo, po, _, _, _, rev, _, mo = _arm(prm, a)
        jta = jt[0:0] if rev else jt[qo:qo + n]
        _, rx, ry = _factor(prm, mo, px, py, po, n)
        for i in range(n):
            cx, cy = _chain.column(i, q[qo:qo + n], fixed[qo:qo + n], jta, px[po:po + n + 1], py[po:po + n + 1],
                                   px[po + n], py[po + n])
            rj[qo + i] = cx * rx + cy * ry
    for i in range(k, 2 * k + (18 * npt if anyn else 0)):   # the accumulated parts (the rest is written before it is read)
        buf[i] = 0.0
    o = k
    rpair = buf[o:o + k]
    o += k
    gpp = buf[o:o + 2 * npt].reshape((2, npt))    # d R_a^pair / dP^a at each arm's own points
    o += 2 * npt
    hbp = buf[o:o + 7 * npt].reshape((npt, 7))    # and its point blocks
    o += 7 * npt
    hbo = buf[o:o + 7 * npt].reshape((npt, 7))    # sum_a F_a H_oo at each arm's points (another arm's disks)
    o += 7 * npt
    gco = buf[o:o + 2 * npt].reshape((2, npt))    # sum_a F_a c_{a->b} there
    o += 2 * npt
    cab = buf[o:o + 2 * mx].reshape((2, mx))
    o += 2 * mx
    gox = buf[o:o + 2 * mx].reshape((2, mx))
    o += 2 * mx
    goy = buf[o:o + 2 * mx].reshape((2, mx))
    o += 2 * mx
    vx = buf[o:o + mx * mx].reshape((mx, mx))
    o += mx * mx
    vy = buf[o:o + mx * mx].reshape((mx, mx))
    o += mx * mx
    gb = buf[o:o + mx]
    o += mx
    row = buf[o:o + mx]
    o += mx
    own = o   # each arm's own block and its work, C-contiguous (the compose functions' fast layout)
    for a in range(k):
        for b in range(k):
            if b != a and flag[a] > 0.0:
                _pair(q, prm, fixed, jt, tp, toff, px, py, a, b, rj, rpair, gpp, hbp, hbo, gco, cab, gox, goy, vx, vy,
                      gb, row, hmat)
    for a in range(k):
        n, qo, po, to, tl, oo, rev, dk, mo = _arm(prm, a)
        jta = jt[0:0] if rev else jt[qo:qo + n]
        qa = q[qo:qo + n]
        fxa = fixed[qo:qo + n]
        pxa = px[po:po + n + 1]
        pya = py[po:po + n + 1]
        tpa = tp[to:to + tl]
        toffa = toff[oo:oo + NTOFF]
        prma = prm[mo:mo + _C.NPRM]
        tja = tj[qo:qo + n]
        dtja = dtj[qo:qo + n]
        gpa = buf[own:own + 2 * (n + 1)].reshape((2, n + 1))
        hba = buf[own + 2 * (n + 1):own + 9 * (n + 1)].reshape((n + 1, 7))
        yba = buf[own + 9 * (n + 1):own + 11 * (n + 1)].reshape((2, n + 1))
        ha = buf[own + 11 * (n + 1):own + 11 * (n + 1) + n * n].reshape((n, n))
        o, full = _own_obstacles(tp, toff, to, oo, dk)   # its own obstacles only: the pairs' share is added below
        br, _, _ = _C.state(t, qa, prma, fixed[qo:qo + n], jta, tpa, toffa, pxa, pya, tja, dtja, gpa)
        ea = prma[_C.EPS]   # the pairs' share of the floor (eq. 8'): weight c + ea
        near = k > 1 and flag[a] > 0.0   # else the pairs' share is exactly 0
        if near:
            _chain.pull_back(qa, fxa, jta, pxa, pya, gpp[:, po:po + n + 1], tja)
        c = _C.jac_from_state(qa, br + rpair[a], prma, pxa, pya, fxa, jta, toffa, dtja, gpa, jx[qo:qo + n],
                              jy[qo:qo + n], rj[qo:qo + n], w[qo:qo + n], cdt[qo:qo + n], hx)
        if near:
            _chain.pull_back_w(qa, fxa, jta, pxa, pya, gpp[:, po:po + n + 1], c + ea, w[qo:qo + n])
        _C.full_hessian(t, qa, c, ea, pxa, pya, fxa, jta, tpa, toffa, jx[qo:qo + n], jy[qo:qo + n], rj[qo:qo + n], tja,
                        w[qo:qo + n], cdt[qo:qo + n], hx, hba, yba, ha)
        if near:
            _chain.pull_back_hess(qa, fxa, jta, pxa, pya, hbp[po:po + n + 1], c + ea, ha, yba)
        for i in range(n):
            for j in range(n):
                hmat[qo + i, qo + j] = ha[i, j]
        if o >= 0:
            tp[o] = full
    for b in range(k):   # [b, b] += sum_a F_a (D_b^T H_oo D_b - W(c_{a->b}))
        nb, qb, pb, _, _, _, revb, _, _ = _arm(prm, b)
        if k < 2:
            break
        if not flag[b] > 0.0:
            continue   # no other arm's links near b's points
        jtb = jt[0:0] if revb else jt[qb:qb + nb]
        sqb = q[qb:qb + nb]
        fxb = fixed[qb:qb + nb]
        pxb, pyb = px[pb:pb + nb + 1], py[pb:pb + nb + 1]
        _chain.pull_back_hess(sqb, fxb, jtb, pxb, pyb, hbo[pb:pb + nb + 1], 1.0, hmat[qb:qb + nb, qb:qb + nb],
                              yb[:, pb:pb + nb + 1])
        for m in range(nb):
            row[m] = 0.0
        _chain.pull_back_w(sqb, fxb, jtb, pxb, pyb, gco[:, pb:pb + nb + 1], 1.0, row[:nb])
        for m in range(nb):
            for l in range(nb):
                hmat[qb + m, qb + l] -= _chain.turn_rate(jtb, min(m, l)) * row[max(m, l)]
    return 0.0


@njit(**_JIT)
def _pair(q, prm, fixed, jt, tp, toff, px, py, a, b, rj, rpair, gpp, hbp, hbo, gco, cab, gox, goy, vx, vy, gb, row,
          hmat):
    """Arm a's barrier against arm b's points, every segment-point pair once (segment_disk):
    R_a^pair into rpair[a], its gradient and point blocks over a's points into gpp, hbp (arm
    a's own block takes them), F_a H_oo and F_a c_{a->b} over b's points into hbo, gco (the
    block [b, b]), and the cross blocks [a, b], [b, a] into hmat:
    rj_a (D_b^T c_{a->b})^T + F_a D_a^T H_{P o} D_b. D_a^T H_{P o} is, per point o of b, two
    pull-backs through arm a (H_{P o}'s columns as task-space gradients), and its product with
    D_b one pull-back through arm b per joint of a: O(n_a n_b) beyond the pairs themselves."""
    na, qa, pa, to, _, oo, reva, dk, ma = _arm(prm, a)
    nb, qb, pb, _, _, _, revb, _, _ = _arm(prm, b)
    jta = jt[0:0] if reva else jt[qa:qa + na]
    jtb = jt[0:0] if revb else jt[qb:qb + nb]
    sqa = q[qa:qa + na]
    sqb = q[qb:qb + nb]
    fxa = fixed[qa:qa + na]
    fxb = fixed[qb:qb + nb]
    pxa, pya = px[pa:pa + na + 1], py[pa:pa + na + 1]
    pxb, pyb = px[pb:pb + nb + 1], py[pb:pb + nb + 1]
    fa, _, _ = _factor(prm, ma, px, py, pa, na)
    fe = fa + prm[ma + _C.EPS]   # the pairs' weight F_a + eps (eq. 8'); rj_a stays F_a's
    o = to + toff[oo + OBSTACLES]
    j = dk   # b's first disk in a's obstacle term
    for c in range(b):
        if c != a:
            j += _arm(prm, c)[0] + 1
    kr, pad = _reach(prm, tp[slot(o, j) + 2])
    if _apart(px, py, pa, na, pb, nb, pad):
        return   # every pair beyond the range: exactly 0 with its derivatives
    lo_x, hi_x, lo_y, hi_y = _box(px, py, pa, na)
    rp = 0.0
    for kk in range(nb + 1):
        base = slot(o, j + kk)
        ox, oy, rr, beta = pxb[kk], pyb[kk], tp[base + 2], tp[base + 3]
        for i in range(na + 1):
            gox[0, i] = 0.0
            gox[1, i] = 0.0
            goy[0, i] = 0.0
            goy[1, i] = 0.0
        if kr > 0.0 and outside(ox, oy, lo_x - pad, hi_x + pad, lo_y - pad, hi_y + pad):
            cab[0, kk] = 0.0   # the point is beyond the range of every link of a
            cab[1, kk] = 0.0
            for m in range(na):
                vx[kk, m] = 0.0
                vy[kk, m] = 0.0
            continue
        ocx = 0.0
        ocy = 0.0
        h0 = 0.0
        h1 = 0.0
        h2 = 0.0
        for i in range(na):
            psi, w, c1, c2, ch, ex, ey, ux, uy, s0, sp = _segment_disk(pxa[i], pya[i], pxa[i + 1], pya[i + 1],
                                                                       ox, oy, rr, beta, kr)
            rp += psi
            gpp[0, pa + i] += c1 * s0 * ex
            gpp[1, pa + i] += c1 * s0 * ey
            gpp[0, pa + i + 1] += c1 * sp * ex
            gpp[1, pa + i + 1] += c1 * sp * ey
            link_blocks(pa + i, c1, c2, ch, ex, ey, ux, uy, s0, sp, hbp)
            ocx -= c1 * ex
            ocy -= c1 * ey
            # H_oo (kappa_o = -1, f_o = -u)
            h0 += c2 * ex * ex + c1 + ch * ux * ux
            h1 += c2 * ex * ey + ch * ux * uy
            h2 += c2 * ey * ey + c1 + ch * uy * uy
            if kk == 0:
                continue   # arm b's base does not move
            fax, fay = -ex + s0 * ux, -ey + s0 * uy
            fbx, fby = ex + sp * ux, ey + sp * uy
            # H_{A o}, H_{B o} by the columns of o: gox[:, p] = d2/dP_p do_x, goy[:, p] = d2/dP_p do_y
            gox[0, i] -= c2 * s0 * ex * ex + c1 * s0 + ch * fax * ux
            goy[0, i] -= c2 * s0 * ex * ey + ch * fax * uy
            gox[1, i] -= c2 * s0 * ey * ex + ch * fay * ux
            goy[1, i] -= c2 * s0 * ey * ey + c1 * s0 + ch * fay * uy
            gox[0, i + 1] -= c2 * sp * ex * ex + c1 * sp + ch * fbx * ux
            goy[0, i + 1] -= c2 * sp * ex * ey + ch * fbx * uy
            gox[1, i + 1] -= c2 * sp * ey * ex + ch * fby * ux
            goy[1, i + 1] -= c2 * sp * ey * ey + c1 * sp + ch * fby * uy
        cab[0, kk] = ocx
        cab[1, kk] = ocy
        gco[0, pb + kk] += fe * ocx
        gco[1, pb + kk] += fe * ocy
        hbo[pb + kk, 0] += fe * h0
        hbo[pb + kk, 1] += fe * h1
        hbo[pb + kk, 2] += fe * h2
        for m in range(na):   # row kk of D_a^T H_{P o} (o = b's point kk), one column of o at a time
            vx[kk, m] = 0.0
            vy[kk, m] = 0.0
        if kk > 0:
            _chain.pull_back(sqa, fxa, jta, pxa, pya, gox[:, :na + 1], vx[kk, :na])
            _chain.pull_back(sqa, fxa, jta, pxa, pya, goy[:, :na + 1], vy[kk, :na])
    rpair[a] += rp
    for m in range(nb):
        gb[m] = 0.0
    _chain.pull_back(sqb, fxb, jtb, pxb, pyb, cab[:, :nb + 1], gb[:nb])   # D_b^T c_{a->b}
    for m in range(na):
        for kk in range(nb + 1):   # (D_a^T H_{P o})[m] over b's points, as a task-space gradient
            gox[0, kk] = vx[kk, m]
            gox[1, kk] = vy[kk, m]
        for l in range(nb):
            row[l] = 0.0
        _chain.pull_back(sqb, fxb, jtb, pxb, pyb, gox[:, :nb + 1], row[:nb])
        for l in range(nb):
            v = rj[qa + m] * gb[l] + fe * row[l]
            hmat[qa + m, qb + l] += v
            hmat[qb + l, qa + m] += v


@njit(**_JIT_NONRT)
def goal_gaps(px, py, n, goal, prm):
    """(switch gap, stall gap): the smallest gap of the arms whose event switches (their
    next landmark or condition; inf if none), and the largest gap of every arm to its goal
    (> 0: some arm is short of it)."""
    k = int(prm[0])
    sw = np.inf
    st = -np.inf
    for a in range(k):
        na, _, pa, _, _, _, _, _, _ = _arm(prm, a)
        g = GHEAD + GB * a
        ex = px[pa + na] - goal[g]
        ey = py[pa + na] - goal[g + 1]
        gap = goal[g + 3] * (math.sqrt(ex * ex + ey * ey) - goal[g + 2])
        if goal[g + 4] > 0.0:
            sw = min(sw, gap)
        st = max(st, gap)
    return sw, st


hessian_row = _C.hessian_row   # the structured path only, never taken by a composite
speeds_by_kind = _C.speeds_by_kind   # the kernel's per-kind peak speeds (the arms' result does not read them)


# -- for callers outside the kernel: allocate and return ------------------------------------

@njit(**_JIT)
def _work(q, prm):
    n = q.shape[0]
    m = n_points(n, prm)
    return np.empty(m), np.empty(m), np.zeros(n), np.zeros((2, m))


@njit(**_JIT)
def value_at(t, q, prm, fixed, jt, tp, toff):
    """(L, margin) at q (tp is written: the disks move with the arms)."""
    px, py, tj, gp = _work(q, prm)
    out = np.empty(q.shape[0])
    sm, _, total, _, _, _, _ = rhs_facts(t, q, prm, fixed, jt, tp, toff, np.ones(q.shape[0]), np.zeros(0), px, py,
                                         tj, np.zeros(0), gp, out)
    return total, sm


@njit(**_JIT)
def gradient_at(t, q, prm, fixed, jt, tp, toff):
    """dL/dq (n,) at q: the velocity of unit gains, negated."""
    px, py, tj, gp = _work(q, prm)
    out = np.empty(q.shape[0])
    rhs_facts(t, q, prm, fixed, jt, tp, toff, np.ones(q.shape[0]), np.zeros(0), px, py, tj, np.zeros(0), gp, out)
    return -out


@njit(**_JIT)
def hessian_at(t, q, prm, fixed, jt, tp, toff):
    """d^2 L / dq^2 (n, n) at q, exact."""
    n = q.shape[0]
    px, py, tj, gp = _work(q, prm)
    hmat = np.empty((n, n))
    e = np.empty(n)
    jacobian_state(t, q, 0.0, prm, fixed, jt, tp, toff, px, py, tj, e, gp, np.empty(n), np.empty(n), np.empty(n),
                   np.empty(n), np.empty(n), np.empty(3), np.zeros((px.shape[0], 7)),
                   np.empty((2, px.shape[0])), hmat, True)
    return hmat


@njit(**_JIT)
def values_many(t, qs, prm, fixed, jt, tp, toff):
    """L at each row of qs (k, n) -> (k,)."""
    out = np.empty(qs.shape[0])
    for j in range(qs.shape[0]):
        out[j] = value_at(t, qs[j], prm, fixed, jt, tp, toff)[0]
    return out


@njit(**_JIT)
def velocity_at(t, q, prm, fixed, jt, tp, toff, gain, vmax):
    """(s v (n,), margin, fastest end-effector speed, L) at q."""
    px, py, tj, gp = _work(q, prm)
    out = np.empty(q.shape[0])
    sm, speed, total, _, _, _, _ = rhs_facts(t, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, np.zeros(0),
                                             gp, out)
    return out, sm, speed, total


@njit(**_JIT)
def arm_values_many(ts, qs, prm, fixed, jt, tp, toff):
    """Each arm's L_a (its own eq. 8 with the other arms' disks where they are) at each row of
    qs (k, n), at the times ts (k,) -> (k, K); and the composite's margin at each row (k,)."""
    k = int(prm[0])
    rows = qs.shape[0]
    out = np.empty((rows, k))
    margin = np.empty(rows)
    n_all = qs.shape[1]
    px = np.empty(n_points(n_all, prm))
    py = np.empty(n_points(n_all, prm))
    for r in range(rows):
        q = qs[r]
        positions(q, prm, fixed, jt, tp, toff, px, py)
        smin = np.inf
        for a in range(k):
            n, qo, po, to, tl, oo, rev, dk, mo = _arm(prm, a)
            jta = jt[0:0] if rev else jt[qo:qo + n]
            ranged = prm[RANGE] != np.inf and k > 1
            if ranged:   # its own obstacles here, the pairs (with their range) below
                o, full = _own_obstacles(tp, toff, to, oo, dk)
            lp, mg = _C.value_at(ts[r], q[qo:qo + n], prm[mo:mo + _C.NPRM], fixed[qo:qo + n], jta, tp[to:to + tl],
                                 toff[oo:oo + NTOFF])
            if ranged:
                if o >= 0:
                    tp[o] = full
                rp, wp = _pair_value(px, py, prm, tp, toff, a)
                lp += (_factor(prm, mo, px, py, po, n)[0] + prm[mo + _C.EPS]) * rp   # weight F_a + eps (eq. 8')
                mg = min(mg, wp)
            out[r, a] = lp
            if not mg >= smin:
                smin = mg
        margin[r] = smin
    return out, margin


@njit(**_JIT)
def velocities_many(ts, qs, prm, fixed, jt, tp, toff, gain, vmax):
    """s v at each row of qs (k, n), at the times ts (k,) -> (k, n), and the margins (k,)."""
    rows, n = qs.shape
    out = np.empty((rows, n))
    margin = np.empty(rows)
    px = np.empty(n_points(n, prm))
    py = np.empty(n_points(n, prm))
    tj = np.zeros(n)
    gp = np.zeros((2, n_points(n, prm)))
    for r in range(rows):
        margin[r] = rhs_facts(ts[r], qs[r], prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, np.zeros(0), gp,
                              out[r])[0]
    return out, margin


@njit(**_JIT)
def arm_gaps_many(qs, prm, fixed, jt, tp, toff):
    """Per row of qs (k, n): the smallest d - R_ab over every link of one arm and every point
    of another (d the point-to-segment distance, R_ab = r_a + r_b as packed), and where it is:
    -> gaps (k,), where (k, 4) int (arm a, its link i, arm b, its point j; 0-based)."""
    k = int(prm[0])
    rows, n_all = qs.shape
    px = np.empty(n_points(n_all, prm))
    py = np.empty(n_points(n_all, prm))
    gaps = np.empty(rows)
    where = np.zeros((rows, 4), np.int64)
    for r in range(rows):
        positions(qs[r], prm, fixed, jt, tp, toff, px, py)
        best = np.inf
        for a in range(k):
            na, _, pa, to, _, oo, _, dk, _ = _arm(prm, a)
            o = to + toff[oo + OBSTACLES]
            j = dk
            for b in range(k):
                if b == a:
                    continue
                nb, _, pb, _, _, _, _, _, _ = _arm(prm, b)
                rr = tp[slot(o, j) + 2]   # R_ab, one for every point of arm b
                dmin = np.inf             # the smallest squared distance over the pair of arms
                wi = 0
                wk = 0
                for kk in range(nb + 1):
                    ox, oy = px[pb + kk], py[pb + kk]
                    for i in range(na):
                        ax, ay = px[pa + i], py[pa + i]
                        ux, uy = px[pa + i + 1] - ax, py[pa + i + 1] - ay
                        sp = min(1.0, max(0.0, ((ox - ax) * ux + (oy - ay) * uy) / (ux * ux + uy * uy)))
                        ex, ey = ax + sp * ux - ox, ay + sp * uy - oy
                        d2 = ex * ex + ey * ey   # to the link, as clearances_many
                        if d2 < dmin:
                            dmin = d2
                            wi = i
                            wk = kk
                j += nb + 1
                g = math.sqrt(dmin) - rr
                if g < best:
                    best = g
                    where[r, 0] = a
                    where[r, 1] = wi
                    where[r, 2] = b
                    where[r, 3] = wk
        gaps[r] = best
    return gaps, where
