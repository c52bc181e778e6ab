"""The self-collision barrier term (MATH.md section 12): links i and j of one arm that are not
neighbours (|i - j| >= 2) keep more than 2r apart (r the link radius), through the point-to-link
clearances

    W = (d(P_k, [P_{j-1}, P_j])^2 - (2r)^2) / 2

for every point P_k that is an end of a link not next to link j (k = 1..j-2, j+1..n-1; k = 0
when j >= 3, k = n when j <= n-2), each as beta psi(W) with its range
(:mod:`armnav.terms.barrier`). Two such links that do not cross are as far apart as the nearest
of these four point-link distances, so keeping them all positive keeps the links apart.

A task-space term whose pairs couple points that need not be neighbours: the gradient goes to
gp as usual (so the chain rule adds the positions' second derivative), the Hessian's blocks
within link j and of P_k alone go to hb, and the blocks between P_k and link j's ends are
added into joint space here, D_k^T H_kc D_c + D_c^T H_ck D_k (D the columns of
:mod:`armnav.terms.chain_rule`). The pair formulas are section 11's (both the point and the link
move, :func:`armnav.terms.obstacles.segment_disk`'s). A pair whose boxes, grown by 2r + range,
are apart is skipped. The margin is the smallest W evaluated, <= 0 when two non-neighbouring
links properly cross (a jumped step).

Parameters (``pack``): ``[2r, beta, k, pad, 0]`` for an all-revolute arm, else ``[.., 1,
a_1, b_1, .., a_n, b_n]`` the joints' rates (k = 1/W_c or 0, pad = 2r + range), then the
Hessian's scratch (written by ``hess_dense``, as :mod:`armnav.terms.composite` writes the other arms'
disks into its parameters): room for every pair's blocks, then a (2, n+1) work array (any chain)
or the grid (n+1, n+1, 9) of the all-revolute arm's O(n^2) pull-back. Cost: O(n^2)
box tests; the Hessian's cross blocks O(n (pairs near + n)).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .barrier import _JIT, add_link_grad, barrier, crossing, inverse_range, link_box, outside, point_segment_distance
from .obstacles import closest, link_blocks


@njit(inline="always", **_JIT)
def counted(k, j, n):
    """Whether point P_k (0..n) and link j (1..n, [P_{j-1}, P_j]) are a pair of the term."""
    if k <= j - 2:
        return k >= 1 or j >= 3
    if k >= j + 1:
        return k <= n - 1 or j <= n - 2
    return False


@njit(**_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """The term's value (with its margin) and gp += its gradient over the points."""
    n = q.shape[0]
    rr, beta, k, pad = tp[o], tp[o + 1], tp[o + 2], tp[o + 3]
    total = 0.0
    margin = np.inf
    for j in range(1, n + 1):
        ax, ay, ux, uy, inv_uu, lo_x, hi_x, lo_y, hi_y = link_box(px, py, j - 1, pad)
        for p in range(n + 1):
            ox, oy = px[p], py[p]
            if not counted(p, j, n) or outside(ox, oy, lo_x, hi_x, lo_y, hi_y):
                continue
            w, _, ex, ey, sp, _ = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
            if not w >= margin:
                margin = w
            v, d1, _ = barrier(w, beta, k)
            total += v
            add_link_grad(gp, j - 1, d1, sp, ex, ey)
            gp[0, p] -= d1 * ex
            gp[1, p] -= d1 * ey
        for i in range(j + 2, n + 1):   # a jumped step: link j across a link i not next to it
            if crossing(ax, ay, ax + ux, ay + uy, px[i - 1], py[i - 1], px[i], py[i]):
                margin = min(margin, -0.5 * rr * rr)
    return total, margin


@njit(inline="always", **_JIT)
def _col(l, r, px, py, tp, rt):
    """dP_r/dq_l = a_l rot90(P_r - P_l) + b_l u_l (MATH.md section 10), 0 unless joint l comes
    before point r; the rates (a_l, b_l) at tp[rt + 2 l:] (rt < 0: all revolute, a = 1, b = 0)."""
    if l >= r:
        return 0.0, 0.0
    if rt < 0:
        return -(py[r] - py[l]), px[r] - px[l]
    ra, rl = tp[rt + 2 * l], tp[rt + 2 * l + 1]
    if rl == 0.0:
        return -ra * (py[r] - py[l]), ra * (px[r] - px[l])
    ux, uy = px[l + 1] - px[l], py[l + 1] - py[l]
    inv = rl / np.sqrt(ux * ux + uy * uy)
    return ux * inv, uy * inv


REC = 10   # a near pair's record in the scratch: p, a (link's first end), M_pa (4), M_pb (4)


@njit(inline="always", **_JIT)
def _turning(ex, ey, rx, ry, ux, uy, inv_uu, interior):
    """A point P turning about C (r = P - C) against a segment along u that stays (e = Q - P,
    Q its nearest point): (dW/dangle, d2W/dangle2) of W = (|P - Q|^2 - R^2) / 2, MATH.md
    section 12's pairs of one joint: e x r and |r|^2 - [Q interior] (u x r)^2 / |u|^2 + e . r."""
    d1 = ex * ry - ey * rx
    ur = uy * rx - ux * ry
    d2 = rx * rx + ry * ry + ex * rx + ey * ry
    if interior:
        d2 -= ur * ur * inv_uu
    return d1, d2


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """hb += scale * the blocks within a link and of a point alone; hess += scale * the blocks
    between a point and the link's ends, D^T H D pulled back here (module docstring): the near
    pairs' blocks are kept in the term's scratch (``pack``), then for each joint l one pass
    Y = H D_l over them and the suffix sums of :func:`armnav.terms.chain_rule.pull_back_hess`:
    O(n^2) box tests and O(n (pairs near + n)), not O(n^2) per pair. An all-revolute arm's
    pairs of a link and the far end of a neighbour (P_{j-2} or P_{j+1} against link j) are a
    function of the one joint between them (MATH.md section 12): their D^T H D is that joint's
    second derivative plus their w_max(i,j) (the part of the positions' second derivative the
    kernel subtracts), added here in O(n^2) for all of them."""
    n = q.shape[0]
    rr, beta, k, pad = tp[o], tp[o + 1] * scale, tp[o + 2], tp[o + 3]
    rt = o + 5 if tp[o + 4] != 0.0 else -1
    rec0 = o + 5 + (2 * n if rt >= 0 else 0)
    gn = rec0 + REC * n * (n + 1) + max(2 * (n + 1), 9 * (n + 1) * (n + 1))   # the one-joint pairs' gradient (2, n+1)
    turns = False
    if rt < 0:
        for i in range(2 * (n + 1)):
            tp[gn + i] = 0.0
    near = 0
    for j in range(1, n + 1):
        ax, ay, ux, uy, inv_uu, lo_x, hi_x, lo_y, hi_y = link_box(px, py, j - 1, pad)
        for p in range(n + 1):
            ox, oy = px[p], py[p]
            if not counted(p, j, n) or outside(ox, oy, lo_x, hi_x, lo_y, hi_y):
                continue
            w, _, ex, ey, sp, interior = closest(ax, ay, ux, uy, inv_uu, ox, oy, rr)
            _, c1, c2 = barrier(w, beta, k)
            if c1 == 0.0 and c2 == 0.0:
                continue
            s0 = 1.0 - sp
            if rt < 0 and (p == j - 2 or p == j + 1):
                # the joint at P_{j-1} (P_{j-2}: the link turns about it) or at P_j (P_{j+1} turns)
                l = j - 1 if p == j - 2 else j
                g1, g2 = _turning(ex, ey, ox - px[l], oy - py[l], ux, uy, inv_uu, interior)
                hess[l, l] += c2 * g1 * g1 + c1 * g2
                a0, a1, pp = gn + j - 1, gn + j, gn + p   # gradient over the points, as value_grad's
                tp[a0] += c1 * s0 * ex
                tp[a0 + n + 1] += c1 * s0 * ey
                tp[a1] += c1 * sp * ex
                tp[a1 + n + 1] += c1 * sp * ey
                tp[pp] -= c1 * ex
                tp[pp + n + 1] -= c1 * ey
                turns = True
                continue
            ch = -c1 * inv_uu if interior else 0.0
            link_blocks(j - 1, c1, c2, ch, ex, ey, ux, uy, s0, sp, hb)
            # P_p alone: kappa = -1, f = -u
            hb[p, 0] += c2 * ex * ex + c1 + ch * ux * ux
            hb[p, 1] += c2 * ex * ey + ch * ux * uy
            hb[p, 2] += c2 * ey * ey + c1 + ch * uy * uy
            # P_p against each end of the link: c2 kp kc e e^T + c1 kp kc I + ch f_p f_c^T (kp = -1, f_p = -u)
            r = rec0 + REC * near
            tp[r] = p
            tp[r + 1] = j - 1
            for end in range(2):
                kc = s0 if end == 0 else sp
                fx = -ex + s0 * ux if end == 0 else ex + sp * ux
                fy = -ey + s0 * uy if end == 0 else ey + sp * uy
                b = r + 2 + 4 * end
                tp[b] = -c2 * kc * ex * ex - c1 * kc - ch * ux * fx
                tp[b + 1] = -c2 * kc * ex * ey - ch * ux * fy
                tp[b + 2] = -c2 * kc * ey * ex - ch * uy * fx
                tp[b + 3] = -c2 * kc * ey * ey - c1 * kc - ch * uy * fy
            near += 1
    if turns:   # + w_max(i,j) of their gradient: w_m = sum_{k > m} g_k . (P_k - P_m)
        _add_w_max(n, px, py, tp, gn, hess)
    if near == 0:
        return
    if rt < 0:
        _revolute_cross(n, px, py, tp, rec0, near, hess)
        return
    yx = rec0 + REC * n * (n + 1)   # Y (2, n+1) after the records' room
    yy = yx + n + 1
    for l in range(n):
        for i in range(n + 1):
            tp[yx + i] = 0.0
            tp[yy + i] = 0.0
        for m in range(near):
            r = rec0 + REC * m
            p, a = int(tp[r]), int(tp[r + 1])
            dpx, dpy = _col(l, p, px, py, tp, rt)
            for end in range(2):
                c = a + end
                b = r + 2 + 4 * end
                dcx, dcy = _col(l, c, px, py, tp, rt)
                tp[yx + p] += tp[b] * dcx + tp[b + 1] * dcy        # Y_p += M D_c
                tp[yy + p] += tp[b + 2] * dcx + tp[b + 3] * dcy
                tp[yx + c] += tp[b] * dpx + tp[b + 2] * dpy        # Y_c += M^T D_p
                tp[yy + c] += tp[b + 1] * dpx + tp[b + 3] * dpy
        sx = 0.0
        sy = 0.0
        sc = 0.0
        for j in range(n - 1, -1, -1):   # hess[j, l] += sum_{k > j} D_kj . Y_k
            kk = j + 1
            sx += tp[yx + kk]
            sy += tp[yy + kk]
            sc += px[kk] * tp[yy + kk] - py[kk] * tp[yx + kk]
            if rt < 0:
                hess[j, l] += sc - (px[j] * sy - py[j] * sx)
                continue
            ra, rl = tp[rt + 2 * j], tp[rt + 2 * j + 1]
            if rl == 0.0:
                hess[j, l] += ra * (sc - (px[j] * sy - py[j] * sx))
            else:
                ux, uy = px[j + 1] - px[j], py[j + 1] - py[j]
                inv = rl / np.sqrt(ux * ux + uy * uy)
                hess[j, l] += inv * (ux * sx + uy * sy)


@njit(inline="always", **_JIT)
def _add_w_max(n, px, py, tp, gn, hess):
    """hess[i, j] += w_max(i,j), w_m = sum_{k > m} g_k . (P_k - P_m) of the gradient g over
    the points at tp[gn:] (x row, then y row): :func:`armnav.terms.chain_rule.pull_back_w`'s
    all-revolute sums, then O(n^2)."""
    sx = 0.0
    sy = 0.0
    sd = 0.0
    for m in range(n - 1, -1, -1):
        kk = m + 1
        gx, gy = tp[gn + kk], tp[gn + n + 1 + kk]
        sx += gx
        sy += gy
        sd += px[kk] * gx + py[kk] * gy
        wm = sd - (px[m] * sx + py[m] * sy)
        for i in range(m):
            hess[i, m] += wm
            hess[m, i] += wm
        hess[m, m] += wm


@njit(inline="always", **_JIT)
def _cell(tp, g, n, k1, k2, x1, y1, x2, y2, m00, m01, m10, m11):
    """Add to grid cell (k1, k2) the coefficients of [j < k1][l < k2] (P_k1 - P_j)^T N (P_k2 - P_l),
    N = rot90^T M rot90: s0 = P_k1^T N P_k2, a = N^T P_k1, b = N P_k2 and N."""
    n00, n01, n10, n11 = m11, -m10, -m01, m00   # rot90^T M rot90
    c = g + 9 * (k1 * (n + 1) + k2)
    bx, by = n00 * x2 + n01 * y2, n10 * x2 + n11 * y2
    tp[c] += x1 * bx + y1 * by
    tp[c + 1] += n00 * x1 + n10 * y1
    tp[c + 2] += n01 * x1 + n11 * y1
    tp[c + 3] += bx
    tp[c + 4] += by
    tp[c + 5] += n00
    tp[c + 6] += n01
    tp[c + 7] += n10
    tp[c + 8] += n11


@njit(**_JIT)
def _revolute_cross(n, px, py, tp, rec0, near, hess):
    """The cross blocks of an all-revolute arm in O(n^2 + pairs): with D_kj = rot90(P_k - P_j)
    (j < k), each block M between points k1, k2 adds [j < k1][l < k2] (P_k1 - P_j)^T N (P_k2 - P_l)
    to hess[j, l], bilinear in (P_j, P_l): its four coefficients go to grid cell (k1, k2),
    a two-dimensional suffix sum gathers those with k1 > j, k2 > l, and each entry is then O(1)."""
    g = rec0 + REC * near      # the grid (n+1, n+1, 9) after the records in use
    size = 9 * (n + 1) * (n + 1)
    for i in range(size):
        tp[g + i] = 0.0
    for m in range(near):
        r = rec0 + REC * m
        p, a = int(tp[r]), int(tp[r + 1])
        for end in range(2):
            c = a + end
            b = r + 2 + 4 * end
            m00, m01, m10, m11 = tp[b], tp[b + 1], tp[b + 2], tp[b + 3]
            _cell(tp, g, n, p, c, px[p], py[p], px[c], py[c], m00, m01, m10, m11)   # D_p^T M D_c
            _cell(tp, g, n, c, p, px[c], py[c], px[p], py[p], m00, m10, m01, m11)   # D_c^T M^T D_p
    w = n + 1
    # suffix sums, cell (k1, k2) <- the sum over k1' >= k1, k2' >= k2: along each row, then
    # row onto row (two passes over contiguous memory; row 0 and column 0 are never read)
    for k1 in range(1, n + 1):
        row = g + 9 * k1 * w
        for k2 in range(n - 1, 0, -1):
            c = row + 9 * k2
            for v in range(9):
                tp[c + v] += tp[c + 9 + v]
    for k1 in range(n - 1, 0, -1):
        c0 = g + 9 * k1 * w
        c1 = c0 + 9 * w
        for i in range(9, 9 * w):
            tp[c0 + i] += tp[c1 + i]
    for j in range(n):
        xj, yj = px[j], py[j]
        for l in range(n):
            c = g + 9 * ((j + 1) * w + l + 1)
            xl, yl = px[l], py[l]
            hess[j, l] += (tp[c] - tp[c + 1] * xl - tp[c + 2] * yl - xj * tp[c + 3] - yj * tp[c + 4]
                           + xj * (tp[c + 5] * xl + tp[c + 6] * yl) + yj * (tp[c + 7] * xl + tp[c + 8] * yl))


@njit(cache=True, error_model="numpy")
def nearest_many(pts, rr):
    """Per pose of pts (k, n+1, 2): the smallest distance less rr between two links that are
    not neighbours (0 where they cross; MATH.md section 12's segment distance, as
    :func:`armnav.core.clearance.self_distances` measures it, the same bits) and where it is,
    the flat index i n + j (i < j, 0-based links), the first such pair in that order; (inf, 0)
    when the arm has no such pair. A pair whose bounding boxes are farther apart than the
    nearest found so far is skipped (its distance is at least their gap)."""
    k, m = pts.shape[0], pts.shape[1]
    n = m - 1
    best = np.full(k, np.inf)
    where = np.zeros(k, np.int64)
    for r in range(k):
        p = pts[r]
        b = np.inf
        wi = 0
        for i in range(n):
            ax, ay, bx, by = p[i, 0], p[i, 1], p[i + 1, 0], p[i + 1, 1]
            for j in range(i + 2, n):
                cx, cy, dx, dy = p[j, 0], p[j, 1], p[j + 1, 0], p[j + 1, 1]
                gap = max(min(cx, dx) - max(ax, bx), min(ax, bx) - max(cx, dx),
                          min(cy, dy) - max(ay, by), min(ay, by) - max(cy, dy))
                if gap - rr >= b:   # then d - rr >= b too: not nearer
                    continue
                if crossing(ax, ay, bx, by, cx, cy, dx, dy):
                    d = 0.0
                else:
                    d = min(min(point_segment_distance(ax, ay, cx, cy, dx, dy),
                                point_segment_distance(bx, by, cx, cy, dx, dy)),
                            min(point_segment_distance(cx, cy, ax, ay, bx, by),
                                point_segment_distance(dx, dy, ax, ay, bx, by)))
                d -= rr
                if d < b:
                    b = d
                    wi = i * n + j
        best[r] = b
        where[r] = wi
    return best, where


def pack(n_links: int, link_radius=0.0, beta=1.0, rho=np.inf, rates=None) -> np.ndarray:
    """The term's parameters; empty (inactive) when no two links are apart by two (n < 3).
    rates: (n, 2) of each joint's (d angle/dq, d length/dq) (:mod:`armnav.joints`), None for
    an all-revolute arm."""
    if n_links < 3:
        return np.zeros(0)
    rr = 2.0 * float(link_radius)
    head = [rr, beta, inverse_range(float(rho), rr), rr + rho]
    m = n_links + 1
    # hess_dense's: the pairs' records, then Y or the grid, then the one-joint pairs' gradient
    scratch = np.zeros(REC * n_links * m + max(2 * m, 9 * m * m) + 2 * m)
    if rates is None:
        return np.concatenate([head, [0.0], scratch])
    rates = np.asarray(rates, float).reshape(n_links, 2)
    return np.concatenate([head, [1.0], rates.ravel(), scratch])
