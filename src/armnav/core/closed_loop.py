"""The closed-loop system of one mode: q' = v = -g * dL_p/dq (eqs. 4, 12).

The state is q alone, one entry per joint: its angle phi_i, or a prismatic joint's length
l_i (MATH.md section 10): x and y of the paper's state (eq. 2) are redundant, and eq. (1)
gives them exactly, so integrating them too could only let them drift from it.
With joint speed limits (MATH.md section 8) v is scaled by one factor s in (0, 1]
(:mod:`armnav.core.speed_limit`): the same path, slower.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lyapunov import domain_margin, joint_margins, joint_velocity, lyapunov_hessian
from .clearance import centers_at, clearance_functions, geometry_gaps, geometry_swept_slack, swept_slack
from .speed_limit import limited_jacobian, limited_velocity


class ModeDynamics:
    """Right-hand side, Jacobian and diagnostics of mode p (1..h+1)."""

    def __init__(self, model, p: int):
        self.model = model
        self.p = p
        self.nfev = 0

    def fun(self, t: float, phi: np.ndarray) -> np.ndarray:
        self.nfev += 1
        return self.velocity(phi, t)

    def velocity(self, phi: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The joint velocities the controller commands at time t (a moving obstacle's centre
        depends on it), within the speed limits if any."""
        return limited_velocity(joint_velocity(self.model, self.p, phi, t), self.model.vmax)

    def jac(self, t: float, phi: np.ndarray) -> np.ndarray:
        dv = -self.model.gain[:, None] * lyapunov_hessian(self.model, self.p, phi, t)
        if self.model.vmax is None:
            return dv
        return limited_jacobian(joint_velocity(self.model, self.p, phi, t), dv, self.model.vmax)

    def kernel_inputs(self, events):
        """What the compiled integrator runs this mode with (``Model.kernel_inputs``)."""
        return self.model.kernel_inputs(self.p, events)

    def margins(self, phi: np.ndarray) -> np.ndarray:
        return joint_margins(self.model, phi)

    def clearances(self, phi: np.ndarray, t: float = 0.0) -> np.ndarray:
        """W_ik of every link i and obstacle k at time t, flattened (n*m,); empty without obstacles."""
        m = self.model
        if not m.m:
            return np.zeros(0)
        pts = m.chain.positions(phi)
        return clearance_functions(pts, centers_at(m, t)[0], m.obstacle_radii).ravel()

    def domain_margin(self, phi: np.ndarray, t: float = 0.0) -> float:
        """min over every term's margins at time t: the joint-limit S_k, the obstacle
        clearances W_ik (> 0 in D)."""
        return domain_margin(self.model, self.p, phi, t)

    def outside(self, phi: np.ndarray, t: float = 0.0, who: str = "") -> "Outside | None":
        """None when phi is in D at time t (every S_k > 0 and W_ik > 0), else the first margin
        broken, joint limits first (a fixed-step integrator's per-stage check: rk4). ``who``
        prefixes the joint or link ("arm 2's ")."""
        s = self.margins(phi)
        k = int(np.argmin(s))
        if not s[k] > 0:
            joint, name = constraint_name(k, self.model)
            return Outside("leave the domain D", f": {who}joint {joint} breaks {name} > 0 (value {s[k]:.3g})",
                           joint, name)
        w = self.clearances(phi, t)
        if len(w) and not np.min(w) > 0:
            from ..terms.obstacles import moving_mask
            i, k = divmod(int(np.argmin(w)), self.model.m)
            return Outside(f"hit obstacles[{k}] with {who}link {i + 1}", "", i + 1,
                           f"W_{i + 1},{k + 1} > 0 (obstacles[{k}])",
                           (0, i, k) if moving_mask(self.model)[k] else None)
        g = self.model.geometry
        if g is not None:   # polygons, walls, the box, the arm's own links (MATH.md section 12)
            for kind, k, _, safe in geometry_gaps(self.model.chain.positions(phi), g):
                j = int(np.argmin(safe))
                if not safe.flat[j] > 0:
                    return _touch(kind, k, np.unravel_index(j, safe.shape), g, who, "hit", float(safe.flat[j]))
        return None

    def jumped(self, phi0, t0: float, phi1, t1: float, who: str = "") -> "Outside | None":
        """None when the straight move from (t0, phi0) to (t1, phi1), both in D, cannot have
        touched an obstacle's safety disk (:func:`armnav.core.clearance.swept_slack`), else the link
        and obstacle it may have jumped across: a fixed-step integrator's step checks its
        stages, and a stage's huge velocity (a link squeezed against a joint limit) could carry
        a link over a disk between them."""
        m = self.model
        if m.geometry is not None:
            bad = self._jumped_geometry(phi0, phi1, who)
            if bad is not None:
                return bad
        if not m.m:
            return None
        slack = swept_slack(m.chain.positions(phi0), m.chain.positions(phi1), centers_at(m, t0)[0],
                            centers_at(m, t1)[0], m.obstacle_radii)
        i, k = divmod(int(np.argmin(slack)), m.m)
        if slack[i, k] > 0:
            return None
        from ..terms.obstacles import moving_mask
        return Outside(f"jump {who}link {i + 1} across obstacles[{k}]",
                       " (the step moves it farther than its clearance)", i + 1,
                       f"W_{i + 1},{k + 1} > 0 (obstacles[{k}])", (0, i, k) if moving_mask(m)[k] else None)

    def _jumped_geometry(self, phi0, phi1, who: str = "") -> "Outside | None":
        """:meth:`jumped` for the polygons, walls and the arm's own links
        (:func:`armnav.core.clearance.geometry_swept_slack`)."""
        chain, g = self.model.chain, self.model.geometry
        for kind, k, slack in geometry_swept_slack(chain.positions(phi0), chain.positions(phi1), g):
            j = int(np.argmin(slack))
            if not slack.flat[j] > 0:
                return _touch(kind, k, np.unravel_index(j, slack.shape), g, who, "jump",
                              float(slack.flat[j]))
        return None

    def end_effector(self, phi: np.ndarray) -> np.ndarray:
        return self.model.chain.positions(phi)[-1]

    def end_effector_speed(self, phi: np.ndarray, t: float = 0.0) -> float:
        """|dX/dt| = |sum_i v_i J_i| (eq. 2)."""
        chain = self.model.chain
        return float(np.linalg.norm(self.velocity(phi, t) @ chain.columns(chain.positions(phi), phi)))


@dataclass(frozen=True)
class Outside:
    """Where a state leaves the domain D: what a step there would do ("hit obstacles[0] with
    link 2"), the broken margin and its value (``why``, may be empty), the joint (1-based) and
    margin of a :class:`~armnav.support.errors.DomainError`; and ``contact`` (arm, link, obstacle),
    0-based, when a moving obstacle is hit (MATH.md section 11: possibly the obstacle outrunning
    the arm rather than a step too large)."""

    what: str
    why: str
    joint: int
    constraint: str
    contact: tuple[int, int, int] | None = None


def geometry_name(kind: str, k: int, geometry) -> str:
    """How messages name a thing of MATH.md section 12: ``obstacles[2] (polygon)`` (its file
    index), ``the workspace box``."""
    if kind == "workspace":
        return "the workspace box"
    names = geometry.polygon_names if kind == "polygon" else geometry.wall_names
    return f"{names[k] if k < len(names) else f'{kind}s[{k}]'} ({kind})"


def _touch(kind, k, where, geometry, who, verb, value) -> Outside:
    """The Outside of a broken (``verb`` "hit") or possibly jumped ("jump") clearance of section 12."""
    i = int(where[0])
    if kind == "self":
        j = int(where[1])
        lo, hi = min(i, j) + 1, max(i, j) + 1
        what = f"{'cross' if verb == 'hit' else 'jump'} {who}link {lo} {'with' if verb == 'hit' else 'across'} link {hi}"
        return Outside(what, f" (clearance {value:.3g})", lo, f"links {lo} and {hi} apart (self_collision)")
    name = geometry_name(kind, k, geometry)
    if kind == "workspace":
        return Outside(f"leave the workspace box with the end of {who}link {i + 1} (P_{i + 1})",
                       f" (clearance {value:.3g})", i + 1, "inside the workspace box")
    what = f"hit {name} with {who}link {i + 1}" if verb == "hit" else f"jump {who}link {i + 1} across {name}"
    return Outside(what, f" (clearance {value:.3g})", i + 1, f"clear of {name}")


def constraint_name(k: int, model=None) -> tuple[int, str]:
    """The joint a margin (0-based k, in chain order) belongs to, and its formula (the table of
    :func:`armnav.terms.joint_limits.margin_name`); without a model, of an all-revolute arm."""
    from ..terms.joint_limits import margin_name
    return margin_name(k, model)
