"""Issue 26's geometry where a user looks at it (MATH.md section 12): convex polygons, walls,
the workspace box and the links' radius in the workspace figure and the animation (the viewer's
payload and page: tests/test_viewer.py, tests/test_viewer_browser.py). Every check reads the
drawn artists' coordinates back and compares them with the scenario."""

from dataclasses import replace

import numpy as np
import pytest

import armnav

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import PathPatch, Polygon as PolygonPatch, Rectangle  # noqa: E402
from matplotlib.path import Path  # noqa: E402

from armnav.present import figures  # noqa: E402
from armnav.present.animation import Movie, _limits, choose_warp  # noqa: E402

SQUARE = [(-20.0, 30.0), (-14.0, 30.0), (-14.0, 36.0), (-20.0, 36.0)]
TRIANGLE = [(30.0, 35.0), (32.0, 42.0), (36.0, 38.0)]   # clockwise: drawn as given, either orientation
WALL = [(-30.0, 0.0), (-25.0, 10.0)]
WALL2 = [(30.0, -5.0), (38.0, 0.0)]
BOUNDS = [[-40.0, 40.0], [-10.0, 45.0]]


def with_world(sc, link_radius=0.0):
    """The paper's example with two polygons, two walls and a box, all beyond the arm's reach
    (25.2 from its base (5, 5)) but the box, and the links ``link_radius`` thick."""
    return sc.replace(arm=replace(sc.arm, link_radius=link_radius),
                      polygons=(armnav.Polygon(SQUARE, safety=0.5), armnav.Polygon(TRIANGLE)),
                      walls=(armnav.Wall(WALL, safety=0.3), armnav.Wall(WALL2)),
                      workspace=armnav.Workspace(BOUNDS))


def segment_distance(p, a, b):
    """Distance from points p (k, 2) to the segment [a, b] (an independent formula)."""
    p, a, b = (np.asarray(x, float) for x in (p, a, b))
    ab = b - a
    s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0) if ab @ ab > 0 else np.zeros(len(p))
    return np.hypot(*(p - (a + s[:, None] * ab)).T)


def polygon_distance(p, vertices):
    """Distance from points p outside a convex polygon to it: the nearest edge's."""
    v = np.asarray(vertices, float)
    return np.min([segment_distance(p, v[j], v[(j + 1) % len(v)]) for j in range(len(v))], axis=0)


def signed_area(xy):
    x, y = np.asarray(xy, float).T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def world_artists(ax):
    """The polygon patches (filled, and the outlines), the rectangles and the lines of ``ax``."""
    polys = [p for p in ax.patches if isinstance(p, PolygonPatch)]
    return ([p for p in polys if p.get_fill()], [p for p in polys if not p.get_fill()],
            [p for p in ax.patches if isinstance(p, Rectangle)], ax.lines)


def same_points(xy, vertices):
    """Whether a closed patch's vertices (matplotlib repeats the first) are ``vertices`` in order."""
    xy = np.asarray(xy, float)
    if len(xy) == len(vertices) + 1 and len(vertices) > 2 and np.allclose(xy[0], xy[-1]):
        xy = xy[:-1]
    return xy.shape == np.shape(vertices) and np.allclose(xy, vertices, atol=0)


def check_world(ax, sc):
    """Every polygon filled at its vertices, every safety outline at its distance, every wall a
    line through its ends, the box a rectangle of its bounds: one artist each, no more."""
    filled, outlines, boxes, lines = world_artists(ax)
    world_filled = [p for p in filled if any(same_points(p.get_xy(), pg.vertices) for pg in sc.polygons)]
    assert len(world_filled) == len(sc.polygons) == 2
    for pg in sc.polygons:
        assert sum(same_points(p.get_xy(), pg.vertices) for p in filled) == 1, pg
    # the safety outlines: the square's at 0.5, the first wall's at 0.3; none for the others
    square, wall = sc.polygons[0], sc.walls[0]
    at = {"square": [], "wall": []}
    for p in outlines:
        xy = p.get_xy()
        if np.allclose(polygon_distance(xy, square.vertices), square.safety, atol=1e-9):
            at["square"].append(p)
        elif np.allclose(segment_distance(xy, *wall.segment), wall.safety, atol=1e-9):
            at["wall"].append(p)
    assert len(at["square"]) == 1 and len(at["wall"]) == 1
    for walls in sc.walls:
        assert sum(same_points(line.get_xydata(), walls.segment) for line in lines) == 1, walls
    (x0, x1), (y0, y1) = sc.workspace.bounds
    drawn = [(b.get_x(), b.get_x() + b.get_width(), b.get_y(), b.get_y() + b.get_height()) for b in boxes]
    assert drawn.count((x0, x1, y0, y1)) == 1


def capsules(patch):
    """A body patch's closed rings, one per link."""
    rings, ring = [], []
    for xy, code in patch.get_path().iter_segments(simplify=False, curves=False):
        if code == Path.MOVETO and ring:
            rings.append(np.array(ring))
            ring = []
        if code != Path.CLOSEPOLY:
            ring.append(xy[-2:])
    rings.append(np.array(ring))
    return rings


def check_body(patch, points, r):
    """The patch is the links' capsules at the pose ``points`` (n+1, 2): ring i at distance r
    from link i all round, counter-clockwise (so the fill covers the union once)."""
    rings = capsules(patch)
    assert len(rings) == len(points) - 1
    for i, ring in enumerate(rings):
        np.testing.assert_allclose(segment_distance(ring, points[i], points[i + 1]), r, rtol=1e-12)
        assert signed_area(ring) > 0


# -- the shapes --------------------------------------------------------------------------------

@pytest.mark.parametrize("shape", [SQUARE, TRIANGLE, SQUARE[::-1]])
def test_a_polygons_grown_outline_is_at_its_distance_all_round(shape):
    out = figures.rounded_outline(shape, 0.7)
    np.testing.assert_allclose(polygon_distance(out, shape), 0.7, rtol=1e-12)
    assert signed_area(out) > signed_area(figures.rounded_outline(shape, 0.0)) > 0   # counter-clockwise, outside
    # the arcs: the outline's area is the polygon's + perimeter x r + pi r^2 (Steiner), to the arcs' chords
    v = np.asarray(shape)
    perimeter = np.sum(np.hypot(*(np.roll(v, -1, axis=0) - v).T))
    exact = abs(signed_area(v)) + perimeter * 0.7 + np.pi * 0.7 ** 2
    assert signed_area(figures.rounded_outline(shape, 0.7, arc=400)) == pytest.approx(exact, rel=1e-5)


def test_a_segments_grown_outline_is_its_capsule():
    out = figures.rounded_outline(WALL, 0.3)
    np.testing.assert_allclose(segment_distance(out, *WALL), 0.3, rtol=1e-12)
    assert signed_area(out) > 0
    point = figures.rounded_outline([(1.0, 2.0), (1.0, 2.0)], 0.25)   # a link of length 0: its disk
    np.testing.assert_allclose(np.hypot(*(point - (1.0, 2.0)).T), 0.25)


# -- the figure ----------------------------------------------------------------------------------

def test_draw_world_draws_every_polygon_wall_and_the_box(paper):
    sc = with_world(paper)
    fig = Figure()
    ax = fig.subplots()
    figures.draw_world(ax, sc)
    check_world(ax, sc)
    assert [t.get_text() for t in ax.texts] == ["P1", "P2", "W1", "W2"]
    ax.relim()
    ax.autoscale_view()
    (lo_x, hi_x), (lo_y, hi_y) = ax.get_xlim(), ax.get_ylim()   # the view holds the box
    assert lo_x <= -40 and hi_x >= 40 and lo_y <= -10 and hi_y >= 45


def test_the_paper_example_draws_no_world_and_no_body(paper_reach):
    """Nothing of section 12 in a scenario without it: no box, no polygon, no wall, no capsules."""
    fig = figures.workspace(paper_reach)
    filled, outlines, boxes, _ = world_artists(fig.axes[0])
    assert boxes == [] and outlines == [] and filled == []
    assert not any(isinstance(p, PathPatch) for p in fig.axes[0].patches)


@pytest.fixture(scope="module")
def thick(paper):
    """The paper's example, links 0.4 thick (a drawing only: one arm alone has no pair to keep)."""
    return armnav.simulate(paper.replace(arm=replace(paper.arm, link_radius=0.4),
                                         simulation=replace(paper.simulation, t_final=3.0)))


def test_the_workspace_figure_draws_each_snapshots_links_with_their_radius(thick):
    fig = figures.workspace(thick)
    ax = fig.axes[0]
    bodies = [p for p in ax.patches if isinstance(p, PathPatch)]
    idx = figures.snapshot_indices(thick)
    assert len(bodies) == len(idx) > 2
    for patch, i in zip(bodies, idx):
        check_body(patch, thick.joint_positions(i), 0.4)


@pytest.fixture(scope="module")
def world_run(paper):
    """A run among polygons, walls and the box (compiles the geometric terms' kernel once)."""
    return armnav.simulate(with_world(paper.replace(simulation=replace(paper.simulation, t_final=2.0)),
                                      link_radius=0.3))


@pytest.mark.slow   # the kernel with the geometric terms compiles (~1 min of CPU, once per cache)
def test_a_run_among_polygons_and_walls_draws_them_in_every_figure_and_frame(world_run):
    from test_figure_layout import layout_problems
    sc = world_run.scenario
    fig = figures.workspace(world_run)
    check_world(fig.axes[0], sc)
    assert layout_problems(fig) == []        # the box and the labels fit, the legend hides none of them
    movie = Movie(world_run, choose_warp(world_run), 12)
    ax = movie.axes[0]
    check_world(ax, sc)
    lo, hi = _limits(world_run, movie.frames)
    assert lo[0] < -40 and hi[0] > 40 and lo[1] < -10 and hi[1] > 45   # the view holds the box
    (body,) = [b for b in movie._bodies]
    assert body in movie.moving                                       # redrawn every frame, not frozen
    for k in (0, 5, 11):
        movie.draw(k)
        check_body(body, movie.frames[0].arm[k], 0.3)
    assert not np.allclose(movie.frames[0].arm[0], movie.frames[0].arm[11])   # so the frames differ


def test_an_animation_of_a_thick_arm_moves_its_capsules(thick):
    movie = Movie(thick, choose_warp(thick), 10)
    (body,) = movie._bodies
    for k in (0, 9):
        movie.draw(k)
        check_body(body, movie.frames[0].arm[k], 0.4)
    thin = armnav.simulate(armnav.paper_example(t_final=1.0))
    assert Movie(thin, choose_warp(thin), 4)._bodies == [None]        # r = 0: a link is its segment


# -- several arms: the world is shared, each arm's links have their own radius ----------------------

@pytest.fixture(scope="module")
def two_run():
    from armnav.scenario.arms import two_arm_example
    return armnav.simulate(two_arm_example(t_final=2.0))     # links 0.1 thick, both arms


def test_several_arms_share_the_world_in_the_figure(two_run):
    sc = two_run.scenario.replace(
        polygons=(armnav.Polygon([(6.0, 6.0), (7.0, 6.0), (7.0, 7.0), (6.0, 7.0)], safety=0.5),
                  armnav.Polygon([(-6.0, 6.0), (-5.0, 6.5), (-6.0, 7.0)])),
        walls=(armnav.Wall([(-8.0, -8.0), (-7.0, -6.0)], safety=0.3), armnav.Wall([(6.0, -8.0), (8.0, -7.0)])),
        workspace=armnav.Workspace([[-10.0, 10.0], [-10.0, 10.0]]))
    fig = Figure()
    ax = fig.subplots()
    figures.draw_world(ax, sc)
    check_world(ax, sc)


def test_several_arms_draw_every_arms_links_with_its_radius(two_run):
    fig = figures.workspace(two_run)
    bodies = [p for p in fig.axes[0].patches if isinstance(p, PathPatch)]
    idx = figures.snapshot_indices(two_run)
    assert len(bodies) == two_run.n_arms * len(idx)
    for a, r in enumerate(two_run.arms):   # arm by arm, snapshot by snapshot, in its own colour
        mine = bodies[a * len(idx):(a + 1) * len(idx)]
        for patch, i in zip(mine, idx):
            check_body(patch, r.joint_positions(i), r.scenario.arm.link_radius)
        assert mine[-1].get_facecolor()[:3] == pytest.approx(to_rgb(figures.arm_colour(a)))   # the last pose: its colour
    movie = Movie(two_run, choose_warp(two_run), 6)
    assert len(movie._bodies) == 2 and all(b in movie.moving for b in movie._bodies)
    movie.draw(5)
    for body, f, r in zip(movie._bodies, movie.frames, two_run.arms):
        check_body(body, f.arm[5], 0.1)
