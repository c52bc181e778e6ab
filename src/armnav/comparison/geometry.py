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

from ..core.clearance import closest_points
from ..scenario.schema import state_box, state_scale


class Arm:
    """One scenario's arm, obstacles and joint box, in flat arrays (built once per comparison)."""

    def __init__(self, scenario):
        arm = scenario.arm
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
        """min_ik (d_ik - R_k): > 0 when every link is clear of every safety disk (inf without obstacles)."""
        if not self.m:
            return np.inf
        _, _, d = self.link_gaps(self.points(phi))
        return float(np.min(d - self.radii))

    def valid(self, phi) -> bool:
        """Inside D and clear of every obstacle: the state validity of the planner."""
        return self.margin(phi) > 0 and self.clearance(phi) > 0

    def point_jacobian(self, points, i: int, q) -> np.ndarray:
        """dq/dphi of a point q held fixed on link i (0-based), (2, n): eq. (2)'s lever about q
        for joints 1..i+1 (a prismatic joint's unit vector), zero beyond (they do not move link i)."""
        return self.chain.point_columns(points, i, q).T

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
