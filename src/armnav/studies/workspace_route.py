"""A cheap geometric search in the workspace, for ``armnav plan`` in polygon and wall worlds
(issue 26): the end effector's shortest route among the obstacles on a grid, and the waypoints
where it turns.

A reactive controller pulls the end effector straight at its goal; where a polygon, a wall or the
box stands between them (OMPL's "constricted": the goal above a bar the straight chain lies
under) it stalls against it. The route below is what a point would take, kept ``pad`` clear of
everything: Dijkstra on the grid's free cells (8 neighbours, Euclidean steps), shortened by
line of sight (a waypoint is kept only where the route must turn) and, when asked, cut into
pieces of at most ``spacing``. ``armnav plan`` tries its waypoints as a chain of automatic
landmarks; each is judged by a full run, as every candidate is, so the route need only be a good
guess: it knows nothing of the links (whether the chain can follow is for the run to show).

Pure functions of numpy arrays; the world is a :class:`World` (the polygons' vertices, the walls'
end points, the box, the disks).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.switching import disk_gap


@dataclass(frozen=True)
class World:
    """The static geometry a route keeps clear of: convex polygons ((V, 2) each, either
    orientation), wall segments (m, 2, 2), the box [[xmin, xmax], [ymin, ymax]] or None, and
    disks (k, 3): centre x, y and radius (with its safety)."""

    polygons: tuple = ()
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    bounds: np.ndarray | None = None
    disks: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def beyond_disks(self) -> bool:
        """Whether it holds a polygon, a wall or a box (what the disk-only search does not know)."""
        return bool(len(self.polygons) or len(self.walls) or self.bounds is not None)


def segment_distances(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point (k, 2) to the segment [a, b]."""
    u = b - a
    uu = float(u @ u)
    s = np.clip(((pts - a) @ u) / uu, 0.0, 1.0) if uu > 0 else np.zeros(len(pts))
    return np.hypot(*(a + s[:, None] * u - pts).T)


def clearance(world: World, pts: np.ndarray) -> np.ndarray:
    """Each point's (k, 2) distance to the nearest obstacle, negative inside a polygon, a disk
    or outside the box."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    out = np.full(len(pts), np.inf)
    for v in world.polygons:
        v = np.asarray(v, float)
        d = np.min([segment_distances(pts, v[i - 1], v[i]) for i in range(len(v))], axis=0)
        # inside a convex polygon: on the same side of every edge (either orientation)
        sides = np.array([(v[i, 0] - v[i - 1, 0]) * (pts[:, 1] - v[i - 1, 1])
                          - (v[i, 1] - v[i - 1, 1]) * (pts[:, 0] - v[i - 1, 0]) for i in range(len(v))])
        inside = np.all(sides > 0, axis=0) | np.all(sides < 0, axis=0)
        out = np.minimum(out, np.where(inside, -d, d))
    for a, b in np.asarray(world.walls, float).reshape(-1, 2, 2):
        out = np.minimum(out, segment_distances(pts, a, b))
    if world.bounds is not None:
        (x0, x1), (y0, y1) = np.asarray(world.bounds, float)
        out = np.minimum(out, np.min([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0, y1 - pts[:, 1]], axis=0))
    for cx, cy, r in np.asarray(world.disks, float).reshape(-1, 3):
        out = np.minimum(out, disk_gap(pts.T, (cx, cy), r))
    return out


@dataclass(frozen=True)
class Grid:
    """Cells of side ``cell`` over a region from ``origin``, with which are free (a route's)."""

    origin: np.ndarray
    cell: float
    free: np.ndarray        # (nx, ny) bool

    def free_at(self, pts) -> np.ndarray:
        """Whether each point (k, 2) lies in a free cell (outside the region: not)."""
        ij = np.floor((np.asarray(pts, float).reshape(-1, 2) - self.origin) / self.cell).astype(int)
        ok = (ij >= 0).all(axis=1) & (ij[:, 0] < self.free.shape[0]) & (ij[:, 1] < self.free.shape[1])
        out = np.zeros(len(ij), bool)
        out[ok] = self.free[ij[ok, 0], ij[ok, 1]]
        return out


def route(world: World, start, goal, *, region, pad: float, cell: float, allowed=None):
    """The shortest 8-neighbour grid route (k, 2) from ``start`` to ``goal`` through cells of
    ``region`` ([[xmin, xmax], [ymin, ymax]], cells of side ``cell``) whose centres are more than
    ``pad`` clear of everything (and where ``allowed(pts)`` holds, e.g. the arm's reach), from the
    free cell nearest the start to the one nearest the goal, and the :class:`Grid`; (None, grid)
    if they are not connected."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    (x0, x1), (y0, y1) = np.asarray(region, float)
    xs = np.arange(x0 + cell / 2, x1, cell)
    ys = np.arange(y0 + cell / 2, y1, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.c_[gx.ravel(), gy.ravel()]
    free = clearance(world, pts) > pad
    if allowed is not None:
        free &= allowed(pts)
    grid = Grid(np.array([x0, y0]), float(cell), free.reshape(gx.shape))
    if free.sum() < 2:
        return None, grid
    shape = gx.shape
    idx = np.arange(pts.shape[0]).reshape(shape)
    rows, cols, w = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):   # each undirected neighbour pair once
        lo, hi = max(0, -dj), shape[1] - max(0, dj)
        a = idx[:shape[0] - di, lo:hi].ravel()
        b = idx[di:, lo + dj:hi + dj].ravel()
        ok = free[a] & free[b]
        rows.append(a[ok])
        cols.append(b[ok])
        w.append(np.full(ok.sum(), cell * np.hypot(di, dj)))
    graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(len(pts), len(pts))).tocsr()
    cand = np.flatnonzero(free)

    def nearest(p):
        return int(cand[np.argmin(np.hypot(*(pts[cand] - np.asarray(p, float)).T))])
    s, g = nearest(start), nearest(goal)
    dist, pred = dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None, grid
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return pts[path[::-1]], grid


def waypoints(grid: Grid, path: np.ndarray, *, spacing: float = np.inf) -> np.ndarray:
    """The turning points of a grid route: from each kept point, the furthest later point in
    straight sight (every sample of the segment, a quarter cell apart, in a free cell), up to and
    with the route's end; segments longer than ``spacing`` are cut into equal pieces. -> (j, 2),
    the route's start left out (the arm is there)."""
    path = np.asarray(path, float)

    def seen(a, b):
        k = max(2, int(np.ceil(np.hypot(*(b - a)) / (grid.cell / 4))) + 1)
        return bool(np.all(grid.free_at(a + np.linspace(0.0, 1.0, k)[:, None] * (b - a))))
    kept = [0]
    while kept[-1] < len(path) - 1:
        i = kept[-1]
        j = i + 1
        while j + 1 < len(path) and seen(path[i], path[j + 1]):
            j += 1
        kept.append(j)
    corners = path[kept]
    out = []
    for a, b in zip(corners[:-1], corners[1:]):
        pieces = max(1, int(np.ceil(np.hypot(*(b - a)) / spacing))) if np.isfinite(spacing) else 1
        out += [a + (b - a) * f for f in np.arange(1, pieces + 1) / pieces]
    return np.array(out).reshape(-1, 2)
