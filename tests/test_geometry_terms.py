"""The geometric terms of MATH.md section 12 (walls, convex polygons, the workspace box, the
arm's own links) and the barrier with a range they share: each term's exact gradient and
Hessian in joint space (through the chain rule of section 10, as terms.compose applies it)
against central differences, at random poses, near the range's cut-off and near the
switches of the closest point; the cut-off is C^2; a crossing or a joint inside is outside the
margin; the angle ranges are joint_limits' box form."""

import math

import numpy as np
import pytest

from armnav.terms import barrier as bar
from armnav.terms import chain_rule as ch
from armnav.terms import joint_limits, polygons, self_collision, walls, workspace

# revolute 0, prismatic 1 (armnav.joints.BUILTIN), with their rates (d angle/dq, d length/dq)
RATES = {0: (1.0, 0.0), 1: (0.0, 1.0)}


def _arm(q, fixed, jt, base=(0.0, 0.0)):
    n = q.size
    px, py = np.empty(n + 1), np.empty(n + 1)
    ch.positions(q, base[0], base[1], fixed, jt, px, py)
    return px, py


def evaluate(mod, tp, q, fixed, jt, base=(0.0, 0.0)):
    """(value, margin, dR/dq, d2R/dq2) of one task-space term, pulled back as terms.compose does."""
    n = q.size
    px, py = _arm(q, fixed, jt, base)
    gp = np.zeros((2, n + 1))
    value, margin = mod.value_grad(0.0, q, px, py, tp, 0, np.zeros(n), np.zeros(0), gp)
    grad = np.zeros(n)
    ch.pull_back(q, fixed, jt, px, py, gp, grad)
    hess = np.zeros((n, n))
    hb = np.zeros((n + 1, 7))
    mod.hess_dense(0.0, q, px, py, tp, 0, 1.0, hess, hb)
    ch.pull_back_hess(q, fixed, jt, px, py, hb, 1.0, hess, np.empty((2, n + 1)))
    w = np.zeros(n)
    ch.pull_back_w(q, fixed, jt, px, py, gp, 1.0, w)
    for i in range(n):
        for j in range(n):
            hess[i, j] -= ch.turn_rate(jt, min(i, j)) * w[max(i, j)]
    return value, margin, grad, hess


def _central(f, x, h):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def check_derivatives(mod, tp, q, fixed, jt, h=1e-6, rtol=2e-5):
    """The exact gradient and Hessian of the term at q against central differences."""
    value, margin, grad, hess = evaluate(mod, tp, q, fixed, jt)
    assert margin > 0.0 and np.isfinite(value)
    fd = _central(lambda y: evaluate(mod, tp, y, fixed, jt)[0], q, h)
    scale = max(np.max(np.abs(fd)), 1e-300)
    assert np.max(np.abs(grad - fd)) <= rtol * scale + 1e-9 * abs(value), (grad, fd)
    fdh = _central(lambda y: evaluate(mod, tp, y, fixed, jt)[2], q, h)
    hs = max(np.max(np.abs(fdh)), 1e-300)
    assert np.max(np.abs(hess - fdh)) <= rtol * hs + 1e-9 * scale, (hess, fdh)
    np.testing.assert_allclose(hess, hess.T, rtol=1e-12, atol=1e-12 * hs)
    return value, margin


def _random_chain(rng, n, prismatic=False, spread=1.2):
    jt = np.zeros(0, np.int64)
    fixed = np.full(n, 1.0 / n)
    q = rng.uniform(-spread, spread, n)
    if prismatic:
        jt = rng.integers(0, 2, n).astype(np.int64)
        jt[0] = 0
        fixed = np.where(jt == 1, rng.uniform(-1, 1, n), 1.0 / n)   # a prismatic joint's fixed angle
        q = np.where(jt == 1, rng.uniform(0.5, 1.5, n) / n, q)
    return q, fixed, jt


def _convex(rng, center, size, k):
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.3:
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    v = np.c_[np.cos(ang), np.sin(ang)] * size + center
    return v if rng.random() < 0.5 else v[::-1]   # either orientation


# -- the barrier with a range -----------------------------------------------------------------------

@pytest.mark.parametrize("k", [0.0, 1 / 0.3, 25.0])
def test_barrier_derivatives_and_its_cut_off(k):
    beta = 0.7
    for w in np.linspace(0.02, (0.999 / k) if k else 3.0, 17):
        v, d1, d2 = bar.barrier(w, beta, k)
        h = 1e-6 * w
        assert np.isclose(d1, (bar.barrier(w + h, beta, k)[0] - bar.barrier(w - h, beta, k)[0]) / (2 * h), rtol=1e-6)
        assert np.isclose(d2, (bar.barrier(w + h, beta, k)[1] - bar.barrier(w - h, beta, k)[1]) / (2 * h), rtol=1e-6)
        assert v > 0 and d1 < 0 and d2 > 0          # repels, convex
        assert v <= beta / w * (1 + 1e-15)
        if k == 0.0:
            assert np.isclose(v, beta / w, rtol=1e-15, atol=0)
    if k:
        wc = 1.0 / k
        assert bar.barrier(wc, beta, k) == (0.0, 0.0, 0.0)
        assert bar.barrier(2 * wc, beta, k) == (0.0, 0.0, 0.0)
        for delta in (1e-2, 1e-3, 1e-4):      # psi ~ delta^3, psi' ~ delta^2, psi'' ~ delta: C^2
            v, d1, d2 = bar.barrier(wc * (1 - delta), beta, k)
            assert abs(v) < 2 * beta * k * delta ** 3
            assert abs(d1) < 4 * beta * k ** 2 * delta ** 2
            assert abs(d2) < 7 * beta * k ** 3 * delta


def test_inverse_range():
    assert bar.inverse_range(np.inf) == 0.0
    # W_c = ((R + rho)^2 - R^2) / 2
    assert np.isclose(1 / bar.inverse_range(0.1, 0.05), ((0.15) ** 2 - 0.05 ** 2) / 2)
    assert bar.inverse_range(0.1, linear=True) == 10.0
    with pytest.raises(ValueError, match="`range`"):
        bar.inverse_range(0.0)


# -- each term, random poses ------------------------------------------------------------------------

def _clear_pose(rng, n, tp, mod, prismatic=False, tries=400, spread=1.2):
    """A chain (q, fixed, jt) whose term value is > 0 and margin clear; tp a packed array or a
    function of jt (the self-collision term packs the joints' rates)."""
    q, fixed, jt = _random_chain(rng, n, prismatic, spread)
    for _ in range(tries):
        params = tp(jt) if callable(tp) else tp
        value, margin, _, _ = evaluate(mod, params, q, fixed, jt)
        if margin > 1e-3 and value > 0:
            return q, fixed, jt, params
        q = np.where(jt == 1, rng.uniform(0.5, 1.5, n) / n, rng.uniform(-spread, spread, n)) if prismatic else \
            rng.uniform(-spread, spread, n)
    return None


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("rho", [np.inf, 0.15])
def test_polygons_random(seed, rho):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    polys = [_convex(rng, rng.uniform(-0.8, 0.8, 2), rng.uniform(0.05, 0.25), int(rng.integers(3, 7)))
             for _ in range(int(rng.integers(1, 4)))]
    tp = polygons.pack(polys, safety=rng.uniform(0, 0.03), beta=rng.uniform(0.1, 2), rho=rho)
    q, fixed, jt, tp = _clear_pose(rng, n, tp, polygons, prismatic=seed % 2 == 1)
    check_derivatives(polygons, tp, q, fixed, jt)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("rho", [np.inf, 0.2])
def test_walls_random(seed, rho):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 8))
    for _ in range(50):   # walls that leave the arm some clear pose
        segs = [rng.uniform(-1, 1, (2, 2)) for _ in range(int(rng.integers(1, 5)))]
        tp = walls.pack(segs, safety=rng.uniform(0, 0.03), beta=rng.uniform(0.1, 2), rho=rho)
        drawn = _clear_pose(rng, n, tp, walls, prismatic=seed % 2 == 1, tries=50)
        if drawn:
            break
    q, fixed, jt, tp = drawn
    check_derivatives(walls, tp, q, fixed, jt)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rho", [np.inf, 0.1])
def test_workspace_random(seed, rho):
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(2, 8))
    tp = workspace.pack([[-0.9, 1.05], [-0.95, 0.9]], safety=0.01, beta=0.5, rho=rho)
    q, fixed, jt, tp = _clear_pose(rng, n, tp, workspace, prismatic=seed % 2 == 1)
    check_derivatives(workspace, tp, q, fixed, jt)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("rho", [np.inf, 0.1])
def test_self_collision_random(seed, rho):
    rng = np.random.default_rng(300 + seed)
    n = int(rng.integers(3, 9))
    prismatic = seed % 2 == 1
    radius, beta = rng.uniform(0, 0.01), rng.uniform(0.1, 2)

    def tp(jt):
        rates = np.array([RATES[int(c)] for c in jt]) if jt.size else None
        return self_collision.pack(n, link_radius=radius, beta=beta, rho=rho, rates=rates)
    q, fixed, jt, tp = _clear_pose(rng, n, tp, self_collision, prismatic, tries=4000, spread=2.6)
    check_derivatives(self_collision, tp, q, fixed, jt)


def test_self_collision_pairs_are_the_non_neighbours_ends():
    n = 6
    pairs = {(k, j) for j in range(1, n + 1) for k in range(n + 1) if self_collision.counted(k, j, n)}
    # the ends of every link i with |i - j| >= 2, against link j
    want = {(k, j) for j in range(1, n + 1) for i in range(1, n + 1) if abs(i - j) >= 2 for k in (i - 1, i)}
    assert pairs == want
    assert self_collision.pack(2).size == 0      # two links are neighbours: nothing to keep apart


def test_the_self_pairs_have_their_own_range_and_pairs_beyond_it_are_skipped():
    """The self pairs' own range (MATH.md section 12): on long_arm(20)'s folded start, link
    radius a tenth of a link, no point-link pair is within 2r + rho of a quarter link: every pair
    the boxes let through has W beyond the cut-off W_c (the margin, the smallest W evaluated), the
    value, the gradient and the Hessian are exactly 0 (no near pair's blocks kept); with one link's
    range the same start has pairs in range (a repulsion, Hessian blocks)."""
    import dataclasses
    from armnav.run import model as M
    from armnav.scenario import families
    long = families.long_arm(20)
    sc = long.replace(arm=dataclasses.replace(long.arm, self_collision=True, link_radius=0.1 * long.arm.lengths[0]))
    m = M.Model.from_scenario(sc)
    link = float(np.mean(sc.arm.lengths))
    assert m.geometry.self_range == pytest.approx(M.SELF_RANGE_LINKS * link)
    assert m.geometry.range == pytest.approx(M.GEOMETRY_RANGE_LINKS * link)   # the other kinds keep theirs
    q = np.asarray(sc.arm.initial_angles, float)
    px, py = (np.ascontiguousarray(c) for c in m.chain.positions(q).T)

    def evaluated(rho):
        tp = self_collision.pack(20, 0.1 * link, 0.01, rho)
        gp, hess, hb = np.zeros((2, 21)), np.zeros((20, 20)), np.zeros((21, 7))
        value, margin = self_collision.value_grad(0.0, q, px, py, tp, 0, np.zeros(20), np.zeros(0), gp)
        self_collision.hess_dense(0.0, q, px, py, tp, 0, 1.0, hess, hb)
        return value, margin, np.abs(gp).max(), np.abs(hess).max() + np.abs(hb).max(), 1.0 / tp[2]
    value, margin, push, blocks, w_c = evaluated(0.25 * link)
    assert (value, push, blocks) == (0.0, 0.0, 0.0) and margin > w_c
    value, margin, push, blocks, w_c = evaluated(link)
    assert value > 0 and margin < w_c and push > 0 and blocks > 0


def test_the_runs_nearest_self_pair_is_the_full_tables():
    """nearest_many (the result's self clearance, compiled and culled) gives each pose's smallest
    entry of self_distances less 2r and its first place, the same bits, crossings (0) included."""
    from armnav.core.clearance import self_distances
    rng = np.random.default_rng(26)
    for n in (1, 2, 3, 5, 9):
        pts = rng.uniform(0, 2, (300, n + 1, 2))
        full = (self_distances(pts) - 0.05).reshape(300, -1)
        best, where = self_collision.nearest_many(pts, 0.05)
        assert np.array_equal(best, full.min(axis=1))
        some = np.isfinite(best)
        assert np.array_equal(where[some], full.argmin(axis=1)[some]) and some.all() == (n >= 3)
        if n >= 5:
            assert np.any(best == -0.05)   # crossing links: distance 0


# -- near the switches and the cut-off --------------------------------------------------------------

def test_near_an_endpoint_switch_the_gradient_is_continuous_and_each_side_exact():
    """A wall's end projects onto a link near the link's end (s* -> 1): on each side of the
    switch the Hessian is exact; across it the gradient is continuous (W is C^1)."""
    fixed = np.array([0.5, 0.5])
    jt = np.zeros(0, np.int64)
    # link 1 along x from the origin to (0.5, 0), link 2 down to the right; the wall's end C sits
    # above the joint P_1, on either side of the switch of its projection on link 1 (s* = 1)
    for dx in (-1e-3, 1e-3):
        tp = walls.pack([[[0.5 + dx, 0.1], [0.9, 0.6]]], beta=0.3)
        q = np.array([0.0, -1.2])
        check_derivatives(walls, tp, q, fixed, jt, h=1e-7, rtol=1e-4)
    tp = walls.pack([[[0.5, 0.1], [0.9, 0.6]]], beta=0.3)
    q = np.array([0.0, -1.2])
    g = [evaluate(walls, tp, q + np.array([s, 0.0]), fixed, jt)[2] for s in (-1e-8, 1e-8)]
    np.testing.assert_allclose(g[0], g[1], rtol=1e-5)


def test_polygon_vertex_region_switch():
    """A joint passing from an edge's region to a vertex's: C^1, each side exact."""
    square = [[0.6, 0.2], [0.9, 0.2], [0.9, 0.5], [0.6, 0.5]]
    tp = polygons.pack([square], beta=0.2)
    fixed = np.array([0.5])
    jt = np.zeros(0, np.int64)
    # P_1 = 0.5 (cos a, sin a) meets the vertex (0.6, 0.2)'s region below a = asin(0.4) ~ 0.41
    for a in (0.3, 0.38, 0.45, 0.8):
        check_derivatives(polygons, tp, np.array([a]), fixed, jt, h=1e-7, rtol=1e-4)
    g = [evaluate(polygons, tp, np.array([math.asin(0.4) + s]), fixed, jt)[2] for s in (-1e-9, 1e-9)]
    np.testing.assert_allclose(g[0], g[1], rtol=1e-6)


def test_hessian_is_continuous_across_the_cut_off():
    """A pair's W crosses W_c along a path of poses: the value, gradient and Hessian change by
    O(step) across it (C^2), and beyond it the pair is exactly 0."""
    fixed = np.full(3, 1 / 3)
    jt = np.zeros(0, np.int64)
    rho = 0.1
    tp = walls.pack([[[0.2, 0.15], [0.9, 0.15]]], beta=1.0, rho=rho)   # a wall above the arm
    # turn the whole arm: it rises towards the wall; find the angle a* where the nearest pair
    # reaches W_c (the value turns > 0) by bisection
    lo, hi = 0.0, 0.6
    assert evaluate(walls, tp, np.array([lo, 0, 0]), fixed, jt)[0] == 0.0 < evaluate(walls, tp, np.array([hi, 0, 0]),
                                                                                     fixed, jt)[0]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if evaluate(walls, tp, np.array([mid, 0, 0]), fixed, jt)[0] == 0.0 else (lo, mid)
    out = evaluate(walls, tp, np.array([lo - 1e-6, 0, 0]), fixed, jt)
    assert out[0] == 0.0 and not out[2].any() and not out[3].any()     # exactly 0 beyond the range
    # inside, at a* + delta: value ~ delta^3, gradient ~ delta^2, Hessian ~ delta: all -> 0 (C^2)
    at = [evaluate(walls, tp, np.array([hi + d, 0, 0]), fixed, jt) for d in (1e-3, 1e-4, 1e-5)]
    for (v0, _, g0, h0), (v1, _, g1, h1) in zip(at, at[1:]):
        assert 0 < v1 < 2e-3 * v0
        assert 0 < np.max(np.abs(g1)) < 2e-2 * np.max(np.abs(g0))
        assert 0 < np.max(np.abs(h1)) < 2e-1 * np.max(np.abs(h0))
    check_derivatives(walls, tp, np.array([hi + 1e-3, 0, 0]), fixed, jt, h=1e-6, rtol=1e-3)  # just inside


def test_culling_skips_only_zeros():
    """With a range, the pairs culled by their boxes are the pairs at W >= W_c: the value equals
    the sum computed pair by pair without any culling."""
    rng = np.random.default_rng(5)
    polys = [_convex(rng, rng.uniform(-1, 1, 2), 0.1, 5) for _ in range(12)]
    rho, beta, r = 0.2, 0.4, 0.02
    tp = polygons.pack(polys, safety=r, beta=beta, rho=rho)
    q, fixed, jt, _ = _clear_pose(rng, 6, tp, polygons)
    px, py = _arm(q, fixed, jt)
    k = bar.inverse_range(rho, r)
    total = 0.0
    for v in polys:
        for p in range(1, 7):
            total += bar.barrier((_dist_poly((px[p], py[p]), v) ** 2 - r * r) / 2, beta, k)[0]
        for i in range(6):
            for c in v:
                total += bar.barrier((_dist_seg(c, (px[i], py[i]), (px[i + 1], py[i + 1])) ** 2 - r * r) / 2,
                                     beta, k)[0]
    assert np.isclose(evaluate(polygons, tp, q, fixed, jt)[0], total, rtol=1e-12)


def _dist_seg(p, a, b):
    p, a, b = map(np.asarray, (p, a, b))
    s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return float(np.hypot(*(a + s * (b - a) - p)))


def _dist_poly(p, v):
    return min(_dist_seg(p, v[i], v[(i + 1) % len(v)]) for i in range(len(v)))


# -- the margins see what the barriers cannot after a jumped step ------------------------------------

def test_margins_see_a_joint_inside_and_a_link_across():
    fixed = np.array([1.0, 1.0])
    jt = np.zeros(0, np.int64)
    big = [[0.3, -0.5], [0.7, -0.5], [0.7, 0.5], [0.3, 0.5]]
    inside = polygons.pack([[[0.8, -0.2], [1.2, -0.2], [1.2, 0.2], [0.8, 0.2]]])   # P_1 = (1, 0) in it
    assert evaluate(polygons, inside, np.array([0.0, 1.0]), fixed, jt)[1] <= 0.0
    across = polygons.pack([big])                 # link 1 runs through it, both ends outside
    assert evaluate(polygons, across, np.array([0.0, 1.5]), fixed, jt)[1] <= 0.0
    wall = walls.pack([[[0.5, -1.0], [0.5, 1.0]]])
    assert evaluate(walls, wall, np.array([0.0, 1.5]), fixed, jt)[1] <= 0.0
    # a 4-link arm folded so that link 4 crosses link 1 (both ends of each far from the other)
    f4 = np.full(4, 1.0)
    z = np.zeros(0, np.int64)
    q = np.array([0.0, 2.0, 2.0, 2.0])
    px, py = _arm(q, f4, z)
    assert bar.crossing(px[0], py[0], px[1], py[1], px[3], py[3], px[4], py[4])
    assert evaluate(self_collision, self_collision.pack(4), q, f4, z)[1] <= 0.0
    box = workspace.pack([[-0.5, 1.5], [-0.5, 0.5]])
    assert evaluate(workspace, box, np.array([0.0, 0.0]), fixed, jt)[1] <= 0.0   # P_2 = (2, 0) outside


def test_polygon_checks():
    with pytest.raises(ValueError, match="convex"):
        polygons.convex_ccw([[0, 0], [1, 0], [0.2, 0.2], [0, 1]])
    with pytest.raises(ValueError, match="3 or more"):
        polygons.convex_ccw([[0, 0], [1, 0]])
    with pytest.raises(ValueError, match="three in a line"):
        polygons.convex_ccw([[0, 0], [1, 0], [2, 0], [1, 1]])
    star = [[math.cos(a), math.sin(a)] for a in np.arange(5) * 4 * np.pi / 5]
    with pytest.raises(ValueError, match="cross itself"):
        polygons.convex_ccw(star)
    cw = polygons.convex_ccw([[0, 0], [0, 1], [1, 1], [1, 0]])
    assert cw.tolist() == [[1, 0], [1, 1], [0, 1], [0, 0]]      # made counter-clockwise
    with pytest.raises(ValueError, match="length > 0"):
        walls.segments([[[1, 1], [1, 1]]])
    with pytest.raises(ValueError, match="`bounds`"):
        workspace.pack([[1, 0], [0, 1]])


# -- any joint range: the box form of joint_limits ----------------------------------------------------

def test_angle_ranges_are_the_box_form_and_the_paper_joint_1_exactly():
    theta = math.pi / 7
    n = 3
    ranges = [[theta, math.pi - theta], [-2.0, 1.0], [-0.5, 2.5]]
    tau = np.array([1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3])
    tp = joint_limits.pack_ranges(ranges, tau)
    q = np.array([1.1, 0.4, -0.2])
    grad, diag = np.zeros(n), np.zeros(n)
    value, smin = joint_limits.value_grad(0.0, q, q, q, tp, 0, grad, diag, np.zeros((2, n + 1)))
    want = sum(t / s for t, s in zip(tau, [q[0] - theta, math.pi - theta - q[0], q[1] + 2, 1 - q[1], q[2] + 0.5,
                                           2.5 - q[2]]))
    assert np.isclose(value, want, rtol=1e-14)
    f = lambda y: joint_limits.value_grad(0.0, y, y, y, tp, 0, np.zeros(n), np.zeros(0), np.zeros((2, n + 1)))[0]  # noqa: E731
    np.testing.assert_allclose(grad, _central(f, q, 1e-6), rtol=1e-6)
    g = lambda y: (lambda gr: (joint_limits.value_grad(0.0, y, y, y, tp, 0, gr, np.zeros(0), np.zeros((2, n + 1))), gr)[1])(np.zeros(n))  # noqa: E731
    np.testing.assert_allclose(np.diag(_central(g, q, 1e-6)), diag, rtol=1e-5)
    # joint 1's range [theta, pi - theta] is the paper's S_1, S_2 term for term (on D, phi_1 > 0)
    paper = np.concatenate([[0.0, theta], tau[[0, 1]], [2.0, 2.5]])          # the all-revolute pack
    one = joint_limits.pack_ranges(ranges[:1], tau[:2])
    for a in (0.6, 1.5, 2.5):
        qa = np.array([a])
        assert np.isclose(joint_limits.value_grad(0.0, qa, qa, qa, one, 0, np.zeros(1), np.zeros(0), np.zeros((2, 2)))[0],
                          joint_limits.value_grad(0.0, qa, qa, qa, paper[:4], 0, np.zeros(1), np.zeros(0),
                                                  np.zeros((2, 2)))[0], rtol=1e-12)
    with pytest.raises(ValueError, match="`angle_limits`"):
        joint_limits.pack_ranges([[1.0, 0.5]], tau[:2])


# -- composed through the seam: a run keeps clear of a wall --------------------------------------------

def _wall_distances(angles, lengths, wall):
    """Per sample, the distance from the arm's links to the wall segment (0 if one crosses it)."""
    out = []
    for q in angles:
        px, py = _arm(np.asarray(q), lengths, np.zeros(0, np.int64))
        d = np.inf
        for i in range(len(lengths)):
            a, b = (px[i], py[i]), (px[i + 1], py[i + 1])
            if bar.crossing(*a, *b, *wall[0], *wall[1]):
                d = 0.0
                break
            d = min(d, _dist_seg(wall[0], a, b), _dist_seg(wall[1], a, b), _dist_seg(a, *wall), _dist_seg(b, *wall))
        out.append(d)
    return np.array(out)


@pytest.mark.slow
def test_a_wall_composed_through_the_seam_is_never_crossed():
    """A wall across the path the arm takes without it: with the wall term composed into L_p
    (``Term.with_params``; scipy's path, which compiles only the composition), no link comes
    within the wall's safety at any sample (recomputed from the angles), and the proof holds."""
    import armnav
    from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation
    from armnav.terms import TERMS, Term
    lengths = np.full(3, 2.0)
    sc = Scenario(arm=Arm(base=(0.0, 0.0), lengths=tuple(lengths), initial_angles=(1.2, -0.6, -0.6),
                          link1_limit=0.2, joint_max=2.8),
                  landmarks=(), target=Landmark((-3.0, 3.5), 0.3, 0.05),
                  control=Control(xi=0.01, gain=0.05, tau=1e-4, switching="reach"),
                  simulation=Simulation(t_final=30.0))
    free = armnav.simulate(sc, method="scipy")
    tip = np.array([_arm(q, lengths, np.zeros(0, np.int64)) for q in free.angles])[:, :, -1]   # (k, 2)
    d = tip[-1] - tip[0]
    normal = np.array([-d[1], d[0]]) / np.hypot(*d)
    mid = tip[len(tip) // 2]
    wall = np.array([mid - 0.6 * normal, mid + 0.6 * normal])   # across the free path, halfway
    assert np.min(_wall_distances(free.angles, lengths, wall)) == 0.0   # without the term: through it
    safety = 0.05
    term = Term.with_params("walls", walls, walls.pack([wall], safety=safety, beta=0.05, rho=1.0))
    res = armnav.simulate(sc, method="scipy", terms=TERMS + (term,))
    assert res.proof_ok, res.message
    assert np.min(_wall_distances(res.angles, lengths, wall)) > safety


def _run_shapes():
    """A hexagon both ways round, a triangle and a wall: the run's clearance tests' shapes."""
    hexagon = np.array([[np.cos(t), np.sin(t)] for t in np.arange(6) * np.pi / 3]) * 0.6 + 0.3
    return [hexagon, hexagon[::-1].copy(), np.array([[0.0, 0.0], [1.0, 0.2], [0.4, 0.9]]),
            np.array([[-0.5, 0.4], [0.8, -0.3]])]


def test_the_runs_shape_clearances_are_numpys_bit_for_bit():
    """shape_clearances_many (a run's every sample against a polygon or a wall, compiled) gives
    core.clearance.shape_clearances' table, the same bits: links crossing an edge (0), joints
    inside (0), walls (two vertices), poses far and near."""
    from armnav.core.clearance import shape_clearances
    from armnav.terms.polygons import shape_clearances_many
    rng = np.random.default_rng(12)
    shapes = _run_shapes()
    zeros = 0
    for n in (1, 2, 5):
        pts = rng.uniform(-1.5, 1.5, (400, n + 1, 2))
        for v in shapes:
            want = shape_clearances(pts, v)
            got = shape_clearances_many(pts, v)
            assert got.shape == want.shape and np.array_equal(got, want)
            zeros += int(np.sum(want == 0))
    assert zeros > 100   # crossings and joints inside were among them


def test_the_runs_nearest_shape_per_sample_is_numpys_bit_for_bit():
    """shape_nearest_many (culled per link) gives each row's min, min less the safety, the first
    link where that is smallest and its clearance, as NumPy's reductions of
    core.clearance.shape_clearances, the same bits: crossings and joints inside (0), ties of
    equal links, far poses (most links culled), walls, a safety."""
    from armnav.core.clearance import nearest_rows, shape_clearances
    from armnav.terms.polygons import shape_nearest_many
    rng = np.random.default_rng(7)
    shapes = _run_shapes()
    culled = 0
    for n in (1, 2, 6):
        near = rng.uniform(-1.5, 1.5, (300, n + 1, 2))
        far = near * 4.0 + rng.uniform(-8.0, 8.0, (300, 1, 2))
        tied = np.repeat(rng.uniform(-3.0, 3.0, (50, 1, 2)), n + 1, axis=1)   # every joint one point
        for pts in (near, far, tied):
            pts = np.ascontiguousarray(pts)
            tol = 1e-12 * max(np.max(np.abs(pts)), 1.0)
            for v in shapes:
                for safety in (0.0, 0.07):
                    d = shape_clearances(pts, v)
                    want = nearest_rows(d, d - safety)
                    got = shape_nearest_many(pts, v, safety, tol)
                    for w, g in zip(want, got):
                        assert g.shape == w.shape and np.array_equal(g, w)
                    culled += int(np.sum(d > np.min(d, axis=1, keepdims=True) + 1.0))
    assert culled > 1000   # far links, which the bounds skip, were among them


@pytest.mark.parametrize("side", ["right", "left", "above", "below"])
def test_a_shape_just_within_its_range_of_the_arm_is_not_skipped(side):
    """The polygon and wall terms skip a shape whose box is beyond the range of the whole arm's
    box: a shape facing the straight arm's end, its base (a vertex against link 1: the base
    itself is not a joint of the term) or its side from a hair inside the range still acts,
    from a hair beyond it is exactly 0 (value, gradient and Hessian)."""
    fixed = np.ones(3)
    jt = np.zeros(0, np.int64)
    q = np.zeros(3)                   # P_0 .. P_3 = (0, 0) .. (3, 0)
    rr, rho = 0.05, 0.3
    for delta, acts in ((-1e-9, True), (1e-9, False)):
        g = rr + rho + delta          # the shape's distance from the arm
        shape, wall = {
            "right": ([[3 + g, -0.5], [4 + g, -0.5], [4 + g, 0.5], [3 + g, 0.5]], [[3 + g, -0.5], [3 + g, 0.5]]),
            "left": ([[-g, 0.0], [-g - 1, -0.5], [-g - 1, 0.5]], [[-g, 0.0], [-g - 1, 0.0]]),
            "above": ([[1, g], [2, g], [2, 1 + g], [1, 1 + g]], [[1, g], [2, g]]),
            "below": ([[1, -1 - g], [2, -1 - g], [2, -g], [1, -g]], [[1, -g], [2, -g]]),
        }[side]
        for mod, tp in ((polygons, polygons.pack([shape], rr, 1.0, rho)), (walls, walls.pack([wall], rr, 1.0, rho))):
            value, margin, grad, hess = evaluate(mod, tp, q, fixed, jt)
            if acts:
                assert value > 0 and margin < 0.5 * ((rr + rho) ** 2 - rr * rr), (side, mod.__name__)
            else:
                assert value == 0 and not np.any(grad) and not np.any(hess), (side, mod.__name__)


def test_a_straight_arm_at_any_heading_does_not_cross_itself():
    """Rounding makes the side products of two collinear links apart of either sign: before the
    crossing test asked for the links' boxes to meet, about 1 straight arm in 200 at a random
    heading was outside the self term's domain (and had clearance 0), as was a link on the line
    of a far wall. Every form of the test (the term, the result's compiled and NumPy clearances)."""
    from armnav.core import clearance as cl
    rng = np.random.default_rng(1)
    n = 12
    jt = np.zeros(0, np.int64)
    tp = self_collision.pack(n, 0.05, 1.0, np.inf)
    poses = []
    for _ in range(1500):
        q = np.zeros(n)
        q[0] = rng.uniform(-3.2, 3.2)
        fixed = rng.uniform(0.5, 2.0, n)
        px, py = _arm(q, fixed, jt, base=tuple(rng.uniform(-5, 5, 2)))
        _, margin = self_collision.value_grad(0.0, q, px, py, tp, 0, np.zeros(n), np.zeros(0), np.zeros((2, n + 1)))
        assert margin > 0
        pts = np.stack([px, py], axis=-1)
        poses.append(pts)
        a, b = pts[:-1], pts[1:]
        assert not np.any(cl.crossing(a[:, None], b[:, None], a[None], b[None]))
    # a wall on the line of link 1, beyond the arm's end, in the result's clearances
    for pts in poses[:200]:
        u = pts[1] - pts[0]
        wall = np.array([pts[-1] + 0.7 * u, pts[-1] + 1.9 * u])
        numpy_gap = cl.shape_clearances(pts, wall)
        assert np.all(numpy_gap > 0)
        assert np.array_equal(polygons.shape_clearances_many(pts[None], wall)[0], numpy_gap)
