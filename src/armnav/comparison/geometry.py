"""The arm's geometry as the baselines need it, on armnav's own kinematics and obstacle code.

Nothing here is new math: end-effector position and Jacobian are eqs. (1)-(2) for any joint
types (:class:`armnav.core.chain.Chain`: a prismatic joint's column is its link's unit vector,
MATH.md section 10); link-obstacle distances are MATH.md section 8 (:mod:`armnav.core.clearance`); a
point's Jacobian is the chain's columns taken about a point of a link instead of the end
effector (:meth:`armnav.core.chain.Chain.point_columns`, as ``terms/obstacles.py`` does for the
barrier, by Danskin's theorem: the closest point is held fixed on its link). The joint box is
the domain D of :func:`armnav.scenario.schema.state_box` (angles and a prismatic joint's lengths).
"""

from __future__ import annotations

import numpy as np

# crossing: a state checker asks it too (a planner's states are not reached continuously)
from ..core.clearance import closest_points, crossing  # noqa: F401
from ..scenario.schema import state_box, state_scale


def links_cross(pa, pb) -> np.ndarray:
    """(n_a, n_b): whether link i of the chain pa (n_a+1, 2) crosses link j of pb."""
    return crossing(pa[:-1, None, :], pa[1:, None, :], pb[None, :-1, :], pb[None, 1:, :])


class Arm:
    """One scenario's arm, obstacles and joint box, in flat arrays (built once per comparison)."""

    def __init__(self, scenario, shapes=None):
        arm = scenario.arm
        self.shapes = Shapes.of(scenario) if shapes is None else shapes   # issue 26's geometry, or None
        self.base = np.array(arm.base, float)
        self.chain = arm.chain
        self.n = arm.n
        self.box = state_box(arm)          # (n, 2): D is the open box (eq. S_k > 0), lengths too
        # how much of each state's axis counts as a radian (a prismatic joint's stroke as pi)
        self.unit = state_scale(self.box, self.chain.prismatic)
        obs = scenario.obstacles
        self.centers = np.array([ob.center for ob in obs], float).reshape(-1, 2)
        self.radii = np.array([ob.radius + ob.safety for ob in obs], float)   # what must stay clear
        self.m = len(obs)
        self.reach = float(np.sum(arm.max_lengths()))   # a prismatic link at its longest

    def points(self, phi) -> np.ndarray:
        """P_0..P_n (eq. 1). (n,) -> (n+1, 2)."""
        return self.chain.positions(phi)

    def end_effector(self, phi) -> np.ndarray:
        return self.points(phi)[-1]

    def end_effector_many(self, phi) -> np.ndarray:
        """X at every row. (k, n) -> (k, 2)."""
        return self.chain.positions(phi)[..., -1, :]

    def jacobian(self, points) -> np.ndarray:
        """dX/dq, (2, n) (eq. 2; a prismatic joint's column its link's unit vector)."""
        return self.chain.columns(points).T

    def margin(self, phi) -> float:
        """The smallest distance to the joint box (> 0: inside D)."""
        phi = np.asarray(phi, float)
        return float(min(np.min(phi - self.box[:, 0]), np.min(self.box[:, 1] - phi)))

    def link_gaps(self, points):
        """For every link i and obstacle k: the closest point q_ik, e_ik = q_ik - o_k and the
        distance d_ik. (n+1, 2) -> (n, m, 2), (n, m, 2), (n, m)."""
        q = closest_points(points, self.centers)
        e = q - self.centers
        return q, e, np.sqrt(np.sum(e * e, axis=-1))

    def clearance(self, phi) -> float:
        """min_ik (d_ik - R_k): > 0 when every link is clear of every safety disk (inf without
        obstacles), and of every shape (:class:`Shapes`) when the scenario has some."""
        return self.clearance_at(self.points(phi))

    def clearance_at(self, points) -> float:
        out = np.inf
        if self.m:
            _, _, d = self.link_gaps(points)
            out = float(np.min(d - self.radii))
        if self.shapes is not None:
            out = min(out, self.shapes.clearance(points))
        return out

    def valid(self, phi) -> bool:
        """Inside D and clear of every obstacle: the state validity of the planner."""
        return self.margin(phi) > 0 and self.clearance(phi) > 0

    def point_jacobian(self, points, i: int, q) -> np.ndarray:
        """dq/dphi of a point q held fixed on link i (0-based), (2, n): eq. (2)'s lever about q
        for joints 1..i+1 (a prismatic joint's unit vector), zero beyond (they do not move link i)."""
        return self.chain.point_columns(points, i, q).T

    def point_grads(self, points, links, qs, es) -> np.ndarray:
        """e_m . dQ_m/dq (m, n) for m points Q_m held fixed on links ``links`` (m,), 0-based, and
        directions e_m (m, 2): the rows ``point_jacobian(points, i, Q).T @ e`` all at once (a
        revolute joint's lever e . perp(Q - P_j), a prismatic joint's e . u_j, its own link's
        scaled by Q's fraction along it, zero beyond link i)."""
        links = np.asarray(links, int)
        qs, es = np.asarray(qs, float).reshape(-1, 2), np.asarray(es, float).reshape(-1, 2)
        ra, rl = self.chain.rates()
        rel = qs[:, None, :] - points[None, :-1, :]                                 # (m, n, 2)
        g = ra * (rel[..., 0] * es[:, None, 1] - rel[..., 1] * es[:, None, 0])
        if np.any(rl):
            seg = points[1:] - points[:-1]
            ln = np.linalg.norm(seg, axis=-1)
            frac = np.ones(g.shape)
            rows = np.arange(len(links))
            frac[rows, links] = np.minimum(1.0, np.linalg.norm(qs - points[links], axis=-1) / ln[links])
            g += rl * frac * (es @ (seg / ln[:, None]).T)
        g[np.arange(self.n)[None, :] > links[:, None]] = 0.0
        return g

    def dls(self, jac, err, damping: float) -> np.ndarray:
        """The damped least-squares step J^T (J J^T + (damping L)^2 I)^-1 err (J^+ err, damped;
        L the arm's length). (2, n), (2,) -> (n,)."""
        lam = damping * self.reach
        return jac.T @ np.linalg.solve(jac @ jac.T + lam * lam * np.eye(jac.shape[0]), err)

    def ik(self, center, radius, seeds, rng, *, iterations: int = 200, damping: float = 1e-2,
           tries: int = 8) -> np.ndarray | None:
        """A valid pose whose end effector is inside the disk, by damped least squares
        (Levenberg-Marquardt steps on eq. 1 with eq. 2's Jacobian) toward the centre from each
        seed, then from random poses in D; None when none gets inside. It stops at the first
        pose within radius / 2 of the centre (well inside), else returns the deepest valid pose
        the descents passed inside the disk: where the joint limits keep the centre itself out
        of reach, the rest of the disk still counts, as the judge counts it (strictly inside)."""
        center = np.asarray(center, float)
        inset = 1e-3
        inside = radius * (1.0 - 1e-9)   # strictly inside, with room for the replay's rounding
        lo, hi = self.box[:, 0] + inset, self.box[:, 1] - inset
        starts = [np.asarray(s, float) for s in seeds] + [rng.uniform(lo, hi) for _ in range(tries)]
        best, deepest = None, inside
        for phi in starts:
            phi = np.clip(phi, lo, hi)
            for _ in range(iterations):
                pts = self.points(phi)
                err = center - pts[-1]
                dist = float(np.hypot(*err))
                if dist < deepest and self.valid(phi):
                    best, deepest = phi.copy(), dist
                if dist < 0.5 * radius:
                    break
                jac = self.jacobian(pts)
                step = self.dls(jac, err, damping)
                held = ((phi <= lo) & (step < 0)) | ((phi >= hi) & (step > 0))
                if held.any():   # a joint at its limit: the others take the step (else it stalls there)
                    step = self.dls(np.where(held, 0.0, jac), err, damping)
                phi = np.clip(phi + step, lo, hi)
            if deepest < 0.5 * radius:
                break
        return best


class Arms:
    """K arms in one workspace as one compound state q = (q_1, .., q_K) (K = 1: one arm's own
    geometry, nothing added). Validity: every arm's own (:meth:`Arm.valid`) and every link of one
    arm more than r_a + r_b from every point P^b_0..P^b_n of another (MATH.md section 11: two
    separated segments of the plane first touch at an endpoint of one, so the point-to-link
    clearances keep the links apart)."""

    def __init__(self, scenarios, link_radii=None):
        self.arms = [Arm(sc) for sc in scenarios]
        self.k = len(self.arms)
        self.link_radii = np.zeros(self.k) if link_radii is None else np.asarray(link_radii, float)
        sizes = [a.n for a in self.arms]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.slices = [slice(int(lo), int(hi)) for lo, hi in zip(self.offsets[:-1], self.offsets[1:])]
        self.n = int(self.offsets[-1])
        self.box = np.vstack([a.box for a in self.arms])
        self.unit = np.concatenate([a.unit for a in self.arms])
        self.m = self.arms[0].m           # the obstacles are shared
        self.pairs = [(a, b) for a in range(self.k) for b in range(self.k) if a != b]

    def split(self, q) -> list:
        q = np.asarray(q, float)
        return [q[..., s] for s in self.slices]

    def points(self, q) -> list:
        """Every arm's P_0..P_n (eq. 1)."""
        return [arm.points(qa) for arm, qa in zip(self.arms, self.split(q))]

    def margin(self, q) -> float:
        return min(arm.margin(qa) for arm, qa in zip(self.arms, self.split(q)))

    def clearance_of(self, pts) -> float:
        """The smallest link-obstacle clearance of every arm (inf without obstacles)."""
        return min(arm.clearance_at(p) for arm, p in zip(self.arms, pts))

    def pair_gaps(self, pts):
        """Per ordered pair (a, b): a's links against b's points: (a, b, closest points q (n_a,
        n_b + 1, 2), e = q - P^b, d (n_a, n_b + 1), R_ab = r_a + r_b)."""
        return _pair_gaps(self, pts)

    def arm_clearance_of(self, pts) -> float:
        """min over pairs of d - (r_a + r_b): > 0 when the arms keep apart (inf for one arm); two
        links that cross are at d = 0 (:func:`links_cross`: no endpoint need be near then)."""
        out = np.inf
        for a, b, q, e, d, r in _pair_gaps(self, pts):   # the judge's, whatever a method uses
            out = min(out, (0.0 if a < b and links_cross(pts[a], pts[b]).any() else float(np.min(d))) - r)
        return out

    def valid(self, q) -> bool:
        if self.k == 1:
            return self.arms[0].valid(q)
        if not self.margin(q) > 0:
            return False
        pts = self.points(q)
        return bool(self.clearance_of(pts) > 0 and self.arm_clearance_of(pts) > 0)   # OMPL takes a bool only

    def point_jacobian(self, a: int, pts, k: int) -> np.ndarray:
        """dP^a_k/dq_a (2, n_a): the base (k = 0) does not move."""
        if k == 0:
            return np.zeros((2, self.arms[a].n))
        return self.arms[a].point_jacobian(pts, k - 1, pts[k])

    def pair_grads(self, pts, a: int, b: int, q, e, which) -> np.ndarray:
        """For the pairs ``which`` = (i, k) index arrays of :meth:`pair_gaps`' (a, b) entry: the rows
        e_ik . d(q_ik - P^b_k)/dq over the compound state, (m, n) (q_ik held on a's link i,
        Danskin; P^b_k is b's joint k, on b's link k - 1, the base k = 0 fixed)."""
        i, k = which
        out = np.zeros((len(i), self.n))
        out[:, self.slices[a]] = self.arms[a].point_grads(pts[a], i, q[i, k], e[i, k])
        moving = k > 0
        out[np.flatnonzero(moving)[:, None], np.arange(self.offsets[b], self.offsets[b + 1])[None, :]] -= \
            self.arms[b].point_grads(pts[b], k[moving] - 1, pts[b][k[moving]], e[i[moving], k[moving]])
        return out


def _pair_gaps(arms: Arms, pts) -> list:
    out = []
    for a, b in arms.pairs:
        q = closest_points(pts[a], pts[b])
        e = q - pts[b]
        out.append((a, b, q, e, np.sqrt(np.sum(e * e, axis=-1)), arms.link_radii[a] + arms.link_radii[b]))
    return out


def _point_set(p, verts):
    """Distance from points p (m, 2) to the convex set of ``verts`` (k, 2; k = 2: a segment),
    and the nearest points (m, 2); 0 (and p itself) for a point inside a polygon."""
    a, b = verts, np.roll(verts, -1, axis=0)
    if len(verts) == 2:
        a, b = verts[:1], verts[1:]
    u = b - a
    s = np.clip(np.einsum("mkj,kj->mk", p[:, None, :] - a[None], u) / np.sum(u * u, axis=-1), 0.0, 1.0)
    q = a[None] + s[..., None] * u[None]                               # (m, k, 2)
    d = np.linalg.norm(p[:, None, :] - q, axis=-1)
    best = np.argmin(d, axis=1)
    rows = np.arange(len(p))
    dist, near = d[rows, best], q[rows, best]
    if len(verts) > 2:
        side = u[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - u[None, :, 1] * (p[:, None, 0] - a[None, :, 0])
        inside = np.all(side > 0, axis=1) | np.all(side < 0, axis=1)
        dist = np.where(inside, 0.0, dist)
        near = np.where(inside[:, None], p, near)
    return dist, near


class Shapes:
    """Convex polygons, walls, a workspace box and the arm's own links (issue 26, MATH.md section
    12) as the baselines see them: exact clearances for validity and the judge, and every pair's
    point-to-segment distance with its gradient for the CBF-QP's constraints and the potential
    field's repulsion (section 12's pairs: every joint P_1..P_n against each set, each set's
    vertices against every link, the box's four sides per joint, and for the own links each end
    of a link against every link not next to it)."""

    def __init__(self, polygons=(), walls=(), bounds=None, self_collision=False, link_radius=0.0,
                 polygon_safety=(), wall_safety=()):
        self.sets = [np.asarray(v, float) for v in polygons] + [np.asarray(w, float).reshape(2, 2) for w in walls]
        safety = list(polygon_safety) or [0.0] * len(polygons)
        safety += list(wall_safety) or [0.0] * len(walls)
        self.safety = np.asarray(safety, float)
        self.bounds = None if bounds is None else np.asarray(bounds, float)
        self.self_collision = bool(self_collision)
        self.link_radius = float(link_radius)

    @classmethod
    def of(cls, scenario) -> "Shapes | None":
        """The scenario's shapes (issue 26's keys: ``polygons``, ``walls``, ``workspace``,
        ``arm.self_collision``, ``arm.link_radius``), None without any."""
        polys, walls, ws, arm = scenario.polygons, scenario.walls, scenario.workspace, scenario.arm
        if not (polys or walls or ws is not None or arm.self_collision):
            return None
        return cls([p.vertices for p in polys], [w.segment for w in walls], None if ws is None else ws.bounds,
                   arm.self_collision, arm.link_radius, [p.safety for p in polys], [w.safety for w in walls])

    def _self_pairs(self, n):
        """(point index k, link index j): an end of a link not next to link j (section 12)."""
        out = []
        for j in range(n):
            for k in range(n + 1):
                if k in (j, j + 1):
                    continue
                ends_of = [i for i in (k - 1, k) if 0 <= i < n]     # the links k is an end of
                if all(abs(i - j) >= 2 for i in ends_of):
                    out.append((k, j))
        return out

    def clearance(self, points) -> float:
        """The smallest clearance of the chain (n+1, 2) to every shape (> 0: valid): link-set
        distance less the set's safety (0 once a link crosses an edge or a joint is inside),
        the joints' distance to the box's sides, non-neighbouring links' distance less 2r."""
        out = np.inf
        a, b = points[:-1], points[1:]
        for verts, r in zip(self.sets, self.safety):
            edges = np.stack([verts, np.roll(verts, -1, axis=0)], 1) if len(verts) > 2 else verts[None]
            if crossing(a[:, None], b[:, None], edges[None, :, 0], edges[None, :, 1]).any():
                return -r
            dj = _point_set(points[1:], verts)[0].min()
            dv = closest_points(points, verts)
            dv = np.linalg.norm(dv - verts[None], axis=-1).min()
            out = min(out, min(dj, dv) - r)
        if self.bounds is not None:
            (x0, x1), (y0, y1) = self.bounds
            j = points[1:]
            out = min(out, float(np.min([j[:, 0] - x0, x1 - j[:, 0], j[:, 1] - y0, y1 - j[:, 1]])))
        if self.self_collision and len(points) > 3:
            n = len(points) - 1
            i, j = np.triu_indices(n, 2)
            if crossing(a[i], b[i], a[j], b[j]).any():
                return -2.0 * self.link_radius
            k, l = np.array(self._self_pairs(n)).T
            q = closest_points(points, points)                     # (n links, n+1 points, 2)
            out = min(out, float(np.min(np.linalg.norm(q[l, k] - points[k], axis=-1))) - 2.0 * self.link_radius)
        return out

    def pairs(self, arm, points):
        """Every pair's (distance d, the distance it keeps R, dd/dq (m, n)) of section 12."""
        ds, rs, gs = [], [], []
        n = arm.n
        joints = points[1:]
        for verts, r in zip(self.sets, self.safety):
            d, near = _point_set(joints, verts)                      # joints P_1..P_n against the set
            e = (joints - near) / np.maximum(d, 1e-300)[:, None]
            ds.append(d), rs.append(np.full(n, r)), gs.append(arm.point_grads(points, np.arange(n), joints, e))
            q = closest_points(points, verts)                        # (n, k, 2): each vertex against each link
            e = q - verts[None]
            d = np.linalg.norm(e, axis=-1)
            li, vi = np.nonzero(np.ones_like(d, bool))
            ds.append(d[li, vi]), rs.append(np.full(len(li), r))
            gs.append(arm.point_grads(points, li, q[li, vi], e[li, vi] / np.maximum(d[li, vi], 1e-300)[:, None]))
        if self.bounds is not None:
            (x0, x1), (y0, y1) = self.bounds
            for col, lo, sign in ((0, x0, 1.0), (0, x1, -1.0), (1, y0, 1.0), (1, y1, -1.0)):
                e = np.zeros((n, 2))
                e[:, col] = sign
                ds.append(sign * (joints[:, col] - lo)), rs.append(np.zeros(n))
                gs.append(arm.point_grads(points, np.arange(n), joints, e))
        if self.self_collision and n > 2:
            k, l = np.array(self._self_pairs(n)).T
            q = closest_points(points, points)[l, k]                  # on link l, nearest to point k
            e = q - points[k]
            d = np.linalg.norm(e, axis=-1)
            e = e / np.maximum(d, 1e-300)[:, None]
            g = arm.point_grads(points, l, q, e)
            moving = k > 0
            g[moving] -= arm.point_grads(points, k[moving] - 1, points[k[moving]], e[moving])
            ds.append(d), rs.append(np.full(len(d), 2.0 * self.link_radius)), gs.append(g)
        if not ds:
            return np.zeros(0), np.zeros(0), np.zeros((0, n))
        return np.concatenate(ds), np.concatenate(rs), np.vstack(gs)
