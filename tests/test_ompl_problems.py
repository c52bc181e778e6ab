"""OMPL's planar problems (armnav.scenario.ompl_problems) against the facts of their published geometry:
sizes and positions from OMPL's demo sources, convex polygons, and a start (and horn's goal)
that is valid by OMPL's rules, checked here by an independent segment-distance computation
(plain NumPy, nothing of armnav's geometry)."""

import math

import numpy as np
import pytest

from armnav.support.errors import ScenarioError
from armnav.scenario.ompl_problems import PROBLEMS, constricted, corridor, horn, problem


def _point_segment(p, a, b):
    ab = b - a
    s = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(a + s * ab - p))


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segment_segment(a, b, c, d):
    """The distance of two segments: 0 when they cross, else the nearest endpoint's."""
    if _cross(a, b, c) * _cross(a, b, d) < 0 and _cross(c, d, a) * _cross(c, d, b) < 0:
        return 0.0
    return min(_point_segment(a, c, d), _point_segment(b, c, d), _point_segment(c, a, b), _point_segment(d, a, b))


def _inside(p, poly):
    """Ray casting (PNPOLY), as OMPL's ConvexPolygon::inside."""
    c = False
    for i in range(len(poly)):
        (xi, yi), (xj, yj) = poly[i], poly[i - 1]
        if (yi > p[1]) != (yj > p[1]) and p[0] < (xj - xi) * (p[1] - yi) / (yj - yi) + xi:
            c = not c
    return c


def distances(pb, angles):
    """Per kind, the smallest distance of the chain at the angles to what it must avoid: the
    box's sides (for the joints), the polygons, the walls, its own non-neighbouring links;
    -1 for a joint inside a polygon."""
    pts = pb.points(angles)
    links = list(zip(pts[:-1], pts[1:]))
    out = dict(box=np.inf, polygons=np.inf, walls=np.inf, self=np.inf)
    if pb.bounds is not None:
        (x0, x1), (y0, y1) = pb.bounds
        out["box"] = min(min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]) for p in pts[1:])
    for poly in pb.polygons:
        if any(_inside(p, poly) for p in pts[1:]):
            out["polygons"] = -1.0
            break
        edges = [(poly[i - 1], poly[i]) for i in range(len(poly))]
        out["polygons"] = min(out["polygons"], min(_segment_segment(a, b, c, d) for c, d in edges for a, b in links))
    for c, d in pb.segments:
        out["walls"] = min(out["walls"], min(_segment_segment(a, b, c, d) for a, b in links))
    if pb.self_collision:
        for i in range(len(links)):
            for j in range(i + 2, len(links)):
                out["self"] = min(out["self"], _segment_segment(*links[i], *links[j]))
    return out


def clearance(pb, angles):
    """The smallest of :func:`distances` (<= 0: invalid by OMPL's rules)."""
    return min(distances(pb, angles).values())


def _convex(poly):
    turns = [_cross(poly[i - 2], poly[i - 1], poly[i]) for i in range(len(poly))]
    return all(t > 0 for t in turns) or all(t < 0 for t in turns)


@pytest.mark.parametrize("name", sorted(PROBLEMS))
@pytest.mark.parametrize("n", [7, 10, 20, 40])
def test_chain_and_start(name, n):
    pb = problem(name, n)
    assert pb.n == n and np.isclose(pb.lengths.sum(), 1.0) and np.all(pb.lengths == 1.0 / n)
    assert np.all(pb.angle_limits == [-math.pi, math.pi])
    assert all(_convex(p) for p in pb.polygons)
    assert clearance(pb, pb.start) > 1e-3
    assert np.linalg.norm(pb.goal - pb.base) <= 1.0 + 1e-12   # within the chain's reach
    if pb.bounds is not None:
        assert pb.bounds.tolist() == [[0, 1.25], [0, 1.25]] and pb.base[0] == 0.0   # base on the left edge
        assert not any(_inside(pb.goal, p) for p in pb.polygons)


def test_corridor_facts():
    pb = corridor(10)
    gap = 0.1 * (1.1 * math.pi + math.log(10) / 10)
    assert np.isclose(gap, 0.368601, atol=1e-6)
    left, right = pb.polygons
    assert np.isclose(right[:, 0].min() - left[:, 0].max(), gap)          # the corridor between them
    assert np.isclose(left[:, 1].min(), gap) and np.isclose(left[:, 1].max(), 1.25 - gap)
    assert left[:, 0].min() == 0.0 and right[:, 0].max() == 1.25
    assert np.allclose(pb.base, [0, gap / 2]) and np.all(pb.start == 1e-7)
    assert np.allclose(pb.goal, [0.95 * 0.625, 0.5])                        # (w + gap) 0.95, min(4 gap, 0.5)
    assert left[:, 0].max() < pb.goal[0] < right[:, 0].min()                # up in the corridor
    assert pb.goal_tolerance == 1e-3


def test_constricted_facts():
    pb = constricted(10)
    g = 2 * math.log10(10) / 10
    lower, upper, bar = pb.polygons
    assert np.isclose(upper[:, 1].min() - lower[:, 1].max(), 2 / 10)        # the slot, 2/n wide
    assert np.allclose(pb.base, [0, 0.5])
    assert np.allclose([bar[:, 0].min(), bar[:, 0].max(), bar[:, 1].min(), bar[:, 1].max()],
                       [0.5 + g, 1.0, 0.5 + g / 2, 0.5 + g])
    assert np.allclose(pb.goal, [0.75, 0.5 + 1.5 * g]) and pb.goal[1] > bar[:, 1].max()


def test_horn_facts():
    n = 10
    pb = horn(n)
    eps = math.log(n) / n
    assert pb.segments.shape == (2 * (n - 1), 2, 2) and pb.bounds is None and pb.polygons == ()
    outer, inner = pb.segments[:n - 1], pb.segments[n - 1:]
    assert np.allclose(outer[0, 0], [0.1, -eps]) and np.allclose(inner[0, 0], [0.1, eps])
    assert np.allclose(np.linalg.norm(outer[:, 1] - outer[:, 0], axis=1), 0.1 * (1 + math.pi * eps))
    assert np.allclose(np.linalg.norm(inner[:, 1] - inner[:, 0], axis=1), 0.1 * (1 - math.pi * eps))
    assert np.allclose(outer[1:, 0], outer[:-1, 1])                          # polylines
    d = np.diff(np.unwrap(np.arctan2(*(outer[:, 1] - outer[:, 0])[:, ::-1].T)))
    assert np.allclose(d, math.pi / n)                                       # turning pi/n a segment
    assert pb.start[0] == 0.0 and np.allclose(pb.start[1:], math.pi / n)
    assert np.allclose(pb.points(pb.goal_angles)[-1], pb.goal)
    assert clearance(pb, pb.goal_angles) > 1e-3                              # the goal state is valid too
    # the start lies in the channel: every joint between the two polylines' distances
    for p in pb.points()[2:]:
        assert min(_point_segment(p, a, b) for a, b in pb.segments) > 0.3 * eps


def test_the_independent_check_finds_collisions():
    pb = corridor(10)
    bent = pb.start.copy()
    bent[0] = 0.6                          # the straight chain turned up into the left block
    assert clearance(pb, bent) <= 0.0
    folded = pb.start.copy()
    folded[3] = folded[5] = 2.9            # links fold back across each other
    assert clearance(pb, folded) <= 1e-12


def test_bad_names_and_sizes():
    with pytest.raises(ScenarioError, match="`problem`"):
        problem("maze", 10)
    with pytest.raises(ScenarioError, match="`n`"):
        corridor(1)
    # small n makes OMPL's geometry degenerate: refused, naming the least n that is not
    with pytest.raises(ScenarioError, match="`n` must be >= 7 for OMPL's corridor"):
        corridor(6)
    with pytest.raises(ScenarioError, match="`n` must be >= 3 for OMPL's constricted"):
        constricted(2)
    with pytest.raises(ScenarioError, match="`n` must be >= 6 for OMPL's horn"):
        horn(5)
    assert corridor(7).n == 7 and constricted(3).n == 3 and horn(6).n == 6


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_the_terms_see_the_independent_clearances(name):
    """At the start and at random valid poses, each geometric term's margin (its smallest W,
    no range, no safety) is the independent check's distance: W = d^2/2 (box: W = d)."""
    from armnav.terms import polygons, self_collision, walls, workspace
    from test_geometry_terms import evaluate
    pb = problem(name, 10)
    packs = {"polygons": (polygons, polygons.pack(pb.polygons)), "walls": (walls, walls.pack(list(pb.segments))),
             "self": (self_collision, self_collision.pack(pb.n)),
             "box": (workspace, workspace.pack(None if pb.bounds is None else pb.bounds.tolist()))}
    rng = np.random.default_rng(7)
    poses, tried = [pb.start], 0
    while len(poses) < 6 and tried < 20000:
        tried += 1
        q = pb.start + rng.normal(0, 0.4, pb.n)
        if clearance(pb, q) > 1e-6:
            poses.append(q)
    assert len(poses) == 6
    for q in poses:
        want = distances(pb, q)
        for kind, (mod, tp) in packs.items():
            if tp.size == 0:
                assert not np.isfinite(want[kind])
                continue
            margin = evaluate(mod, tp, q, pb.lengths, np.zeros(0, np.int64), pb.base)[1]
            got = margin if kind == "box" else math.sqrt(2 * margin)
            assert np.isclose(got, want[kind], rtol=1e-9, atol=1e-12), (kind, got, want[kind])
