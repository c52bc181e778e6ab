"""The numeric form of a scenario: the flat arrays the math functions and integrators use.

A :class:`Model` is built once per run from a validated :class:`~armnav.scenario.schema.Scenario`;
it holds no behaviour, only arrays, so that compiled code can take its fields directly.
Modes are numbered 1..h+1; ``centers[p-1]`` is landmark p and ``centers[h]`` is the target.
``attractors[p-1]`` is the centre a_p of mode p's outer factor F_p = |X - a_p|^2 / 2: the target
in every mode (eq. 8, ``attractor = "target"``) or landmark p (``"landmark"``).
``terms`` are the joint-space terms of the bracket (:mod:`armnav.terms`); ``term_params``
packs their parameters for the compiled functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..core.chain import Chain
from ..core.speed_limit import timing_factor
from ..integrators.compiled import one_arm_inputs
from ..integrators.kernels import build
from ..joints import needed, registered
from ..terms import GEOMETRY_NAMES, GEOMETRY_TERMS, TERMS, pack
from ..terms.joint_limits import count, pack_of, rows_of

# the range rho of the geometric barriers (MATH.md section 12), in mean link lengths: a pair
# farther apart than this adds exactly nothing (and is culled), so a far wall or a long arm's
# distant self pairs neither cost nor bend the path
GEOMETRY_RANGE_LINKS = 1.0
# the self pairs' own range, in mean link lengths (MATH.md section 12, "The self pairs' range"):
# one link, as the other kinds: a quarter (or a half, or three quarters) of one made a folded
# 20-link arm's run 1.5x cheaper, but `armnav plan` then no longer reaches OMPL's constricted
# (n = 10) within 10 trials (its runs time out still moving at t = 2000)
SELF_RANGE_LINKS = 1.0
SELF_BETA = 1e-2   # the weight of the self-collision barriers (as an obstacle's default beta)


@dataclass(frozen=True, eq=False)
class Geometry:
    """The world of MATH.md section 12 as the geometric terms pack it (:data:`armnav.terms.GEOMETRY_TERMS`):
    convex polygons (each (V, 2)), walls (m, 2, 2), each with its safety and beta, the workspace
    box (or None) and its beta, self-collision with the link radius and its beta, the
    barriers' range rho (inf: none) and the self pairs' own, and the names messages give the
    polygons and walls."""

    polygons: tuple = ()
    polygon_safety: np.ndarray = field(default_factory=lambda: np.zeros(0))
    polygon_beta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    walls: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    wall_safety: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wall_beta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bounds: np.ndarray | None = None
    bounds_beta: float = 0.0
    self_collision: bool = False
    link_radius: float = 0.0
    self_beta: float = SELF_BETA
    range: float = np.inf
    self_range: float = np.inf   # the self pairs' rho
    polygon_names: tuple = ()   # how messages name them: their file's `obstacles[k]`
    wall_names: tuple = ()

    @classmethod
    def of(cls, sc) -> "Geometry | None":
        """The scenario's (None when it has none of them: the paper's model is unchanged)."""
        arm = sc.arm
        polys, walls, ws = tuple(getattr(sc, "polygons", ())), tuple(getattr(sc, "walls", ())), \
            getattr(sc, "workspace", None)
        selfc = bool(getattr(arm, "self_collision", False))
        if not (polys or walls or ws is not None or selfc):
            return None
        return cls(polygons=tuple(np.array(p.vertices, float) for p in polys),
                   polygon_safety=np.array([p.safety for p in polys], float),
                   polygon_beta=np.array([p.beta for p in polys], float),
                   walls=np.array([w.segment for w in walls], float).reshape(-1, 2, 2),
                   wall_safety=np.array([w.safety for w in walls], float),
                   wall_beta=np.array([w.beta for w in walls], float),
                   bounds=None if ws is None else np.array(ws.bounds, float),
                   bounds_beta=0.0 if ws is None else float(ws.beta),
                   self_collision=selfc, link_radius=float(getattr(arm, "link_radius", 0.0)),
                   range=GEOMETRY_RANGE_LINKS * float(np.mean(arm.max_lengths())),
                   self_range=SELF_RANGE_LINKS * float(np.mean(arm.max_lengths())),
                   polygon_names=tuple(p.name for p in polys), wall_names=tuple(w.name for w in walls))


@dataclass(frozen=True, eq=False)
class Model:
    """The flat arrays of a scenario, as the math functions and the integrators take them.

    Build it with ``Model.from_scenario(scenario)``. Sizes, named as in the paper and MATH.md:
    ``n`` links, ``h`` landmarks (modes 1..h+1, h+1 the target), ``m`` obstacles; the arrays
    below are shaped by them. ``centers[p-1]`` is landmark p and ``centers[h]`` the target.

    Parameters
    ----------
    base : numpy.ndarray
        (2,) the base.
    lengths : numpy.ndarray
        (n,) the link lengths (a prismatic joint's: its initial length).
    theta : float
        The link-1 limit angle (rad).
    joint_max : numpy.ndarray
        (n-1,) phimax_i for joints 2..n (rad).
    tau : numpy.ndarray
        (n+1,) the joint-limit weights (one per margin: n+1 plus one per prismatic joint
        after the first, ``terms.joint_limits.count``).
    gain : numpy.ndarray
        (n,) the controller gains (the paper's varphi_i), times ``speed_limit.LIMIT_CAP``
        under ``[control] timing = "limit"`` (MATH.md section 8).
    xi : float
        The constant of L_p's bracket.
    centers : numpy.ndarray
        (h+1, 2) the landmark centres, then the target's.
    radii : numpy.ndarray
        (h+1,) their radii.
    eta : numpy.ndarray
        (h+1,) their attraction weights.
    phi0 : numpy.ndarray
        (n,) the initial joint states: angles (rad), a prismatic joint's length.
    vmax : numpy.ndarray or None, default None
        (n,) joint speed limits (rad per unit time, a prismatic joint's in length per unit
        time; inf: none), None without.
    obstacle_centers : numpy.ndarray, default empty
        (m, 2) obstacle centres.
    obstacle_radii : numpy.ndarray, default empty
        (m,) obstacle radius + safety.
    obstacle_beta : numpy.ndarray, default empty
        (m,) the weights of the avoidance terms.
    obstacle_motion : tuple or None, default None
        When an obstacle moves (MATH.md section 11): (knots, velocities), one (K_k, 3) array
        of (t, x, y) per obstacle from t = 0 and (m, 2) the velocity after each one's last
        knot (``Obstacle.knots``); None when every centre is fixed.
    attractor : str, default "target"
        The outer factor of L_p in modes p <= h: ``"target"`` (eq. 8) or ``"landmark"``
        (MATH.md section 9).
    terms : tuple, default armnav.terms.TERMS
        The joint-space terms of L_p's bracket (see ``armnav.terms``).
    joint_types : numpy.ndarray or None, default None
        (n,) the joint type codes of :mod:`armnav.joints` (MATH.md section 10);
        None: all revolute.
    fixed_angles : numpy.ndarray or None, default None
        (n,) the fixed relative angles of the prismatic joints (rad; other entries unused).
    length_limits : numpy.ndarray or None, default None
        (n, 2) [l_min, l_max] of the prismatic joints (other rows unused).
    angle_limits : numpy.ndarray or None, default None
        (r, 2) [min, max] of each revolute joint, in chain order (``[arm] angle_limits``,
        MATH.md section 12: then ``theta`` and ``joint_max`` are NaN, unused); None: the
        paper's limits.
    geometry : Geometry or None, default None
        The walls, convex polygons, workspace box and self-collision of MATH.md section 12
        (their terms, :data:`armnav.terms.GEOMETRY_TERMS`, are in ``terms`` then); None when
        the scenario has none.

    Examples
    --------
    >>> import armnav
    >>> m = armnav.Model.from_scenario(armnav.paper_example())
    >>> m.n, m.h, m.tau.shape, m.m
    (6, 4, (7,), 0)
    """

    base: np.ndarray        # (2,)
    lengths: np.ndarray     # (n,)
    theta: float            # link-1 limit angle
    joint_max: np.ndarray   # (n-1,) phimax_i for joints 2..n
    tau: np.ndarray         # (n+1,) joint-limit weights
    gain: np.ndarray        # (n,) controller gains (paper's varphi_i)
    xi: float
    centers: np.ndarray     # (h+1, 2) landmark centres, then the target's
    radii: np.ndarray       # (h+1,)
    eta: np.ndarray         # (h+1,)
    phi0: np.ndarray        # (n,) initial angles
    # beyond the paper (MATH.md section 8); empty / None when a scenario has none
    vmax: np.ndarray | None = None   # (n,) joint speed limits, rad per unit time
    obstacle_centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (m, 2)
    obstacle_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (m,) radius + safety
    obstacle_beta: np.ndarray = field(default_factory=lambda: np.zeros(0))   # (m,) barrier gains
    obstacle_motion: tuple | None = None   # (knots, velocities) when one moves (MATH.md section 11)
    attractor: str = "target"   # "target" (eq. 8) or "landmark" (MATH.md section 9)
    terms: tuple = TERMS
    # the chain (MATH.md section 10); None: all revolute
    joint_types: np.ndarray | None = None   # (n,) codes of armnav.joints
    fixed_angles: np.ndarray | None = None  # (n,) relative angles of the prismatic joints
    length_limits: np.ndarray | None = None  # (n, 2) [l_min, l_max] of the prismatic joints
    # MATH.md section 12; None when a scenario has none
    angle_limits: np.ndarray | None = None   # (r, 2) [min, max] of each revolute joint, in order
    geometry: Geometry | None = None         # walls, polygons, the box, self-collision

    @cached_property
    def types(self) -> np.ndarray:
        """(n,) int64 joint type codes (0 revolute, 1 prismatic: :mod:`armnav.joints`)."""
        if self.joint_types is None:
            return np.zeros(self.n, np.int64)
        return np.ascontiguousarray(self.joint_types, dtype=np.int64)

    @cached_property
    def prismatic(self) -> np.ndarray:
        """(n,) bool: which joints' states are lengths (prismatic: a joint type of KIND "length")."""
        reg = registered()
        return np.array([reg[int(c)].kind == "length" for c in self.types], bool)

    @cached_property
    def jt(self) -> np.ndarray:
        """The type codes as the compiled chain takes them: empty for an all-revolute arm (its
        fast path, no joint type tests), else :attr:`types`."""
        return np.zeros(0, np.int64) if self.all_revolute else self.types

    @cached_property
    def all_revolute(self) -> bool:
        """Whether every joint is revolute (type code 0)."""
        return not bool(np.any(self.types != 0))

    @property
    def joint_set(self) -> tuple:
        """The joint types the compiled modules must know (:func:`armnav.joints.needed`)."""
        return needed(self.types)

    @cached_property
    def fixed(self) -> np.ndarray:
        """(n,) each joint's fixed parameter: a revolute link's length, a prismatic joint's angle."""
        if self.all_revolute:
            return self.lengths
        return np.ascontiguousarray(np.where(self.prismatic, self.fixed_angles, self.lengths), dtype=float)

    @cached_property
    def limit_params(self) -> np.ndarray:
        """The joint-limit term's parameters (``terms.joint_limits.pack``), once: the scale
        check, the kernel's packed terms and the result's margins take them."""
        return pack_of(self)

    @cached_property
    def margin_rows(self) -> list:
        """Each joint's joint-limit row and formulas (``terms.joint_limits.rows_of``), once."""
        return rows_of(self)

    @cached_property
    def chain(self):
        """The :class:`armnav.core.chain.Chain`: base, types and fixed parameters (forward kinematics)."""
        return Chain(self.base, self.types, self.fixed)

    @property
    def state_names(self) -> list[str]:
        """Each joint's state, in chain order: ``phi_i`` (revolute) or ``l_i`` (prismatic)."""
        from ..core.chain import state_names
        return state_names(self.types)

    @cached_property
    def attractors(self) -> np.ndarray:
        """(h+1, 2): the centre a_p of each mode's outer factor F_p."""
        if self.attractor == "landmark":
            return self.centers
        return np.broadcast_to(self.target, self.centers.shape)

    @cached_property
    def term_params(self) -> tuple[np.ndarray, np.ndarray]:
        """(tp, toff): every term's parameters, flat, and where each term's start."""
        return pack(self.terms, self)

    @cached_property
    def time_breaks(self) -> np.ndarray | None:
        """None when L_p does not depend on t (every active term time-invariant); else the
        times where a term's t-derivative jumps (a moving obstacle's knots), sorted: the
        compiled integrator then adds Rodas4's df/dt part and ends steps there."""
        found = [t.time_dependence(self) for t in self.terms if t.active(self)]
        found = [b for b in found if b is not None]
        if not found:
            return None
        return np.unique(np.concatenate([np.asarray(b, float).ravel() for b in found]))

    @cached_property
    def math(self):
        """The compiled composition module (:mod:`armnav.terms.compose`) for ``terms``."""
        return build(self.terms, self.joint_set)[0]

    @cached_property
    def kernel(self):
        """The compiled Rodas4 kernel module (``integrators/_rodas_kernel``) for ``terms``."""
        return build(self.terms, self.joint_set)[1]

    def kernel_inputs(self, p: int, events):
        """What the compiled integrator runs mode p with (``integrators.compiled.one_arm_inputs``).

        Parameters
        ----------
        p : int
            The mode, 1..h+1.
        events : list
            The mode's typed events (:mod:`armnav.integrators.base`).

        Returns
        -------
        KernelCall
            (kernel module, where, the mode's ``KernelInputs`` record, structured, n, timing):
            :class:`armnav.integrators.base.KernelCall`.
        """
        return one_arm_inputs(self, p, events)

    @property
    def structured_ok(self) -> bool:
        """Whether the O(n) structured solve applies: an all-revolute chain, every active term
        separable."""
        return self.all_revolute and all(t.separable or not t.active(self) for t in self.terms)

    @property
    def n(self) -> int:
        return self.lengths.shape[0]

    @property
    def h(self) -> int:
        """Number of landmarks (the target is mode h+1)."""
        return self.centers.shape[0] - 1

    @property
    def m(self) -> int:
        """Number of obstacles."""
        return self.obstacle_centers.shape[0]

    @property
    def has_extras(self) -> bool:
        """True when the model uses a feature beyond the paper (speed limits, obstacles)."""
        return self.vmax is not None or self.m > 0 or self.geometry is not None

    @property
    def target(self) -> np.ndarray:
        return self.centers[-1]

    @classmethod
    def from_scenario(cls, sc, terms=None) -> "Model":
        """The arrays of a scenario, scalars broadcast to their lengths.

        Parameters
        ----------
        sc : Scenario
            A validated scenario.
        terms : sequence of terms, optional
            The joint-space terms of the bracket (default ``armnav.terms.TERMS``).

        Returns
        -------
        Model
            Its numeric form.
        """
        arm, ctl = sc.arm, sc.control
        disks = list(sc.landmarks) + [sc.target]
        n = len(arm.lengths)
        obs = tuple(getattr(sc, "obstacles", ()))
        pr = np.zeros(n, bool)
        pr[list(arm.prismatic)] = True
        nb = count(arm)   # the margins
        mixed = any(t != "revolute" for t in arm.types)
        chain = arm.chain if mixed else None
        limits = np.full((n, 2), np.nan)
        if pr.any():
            limits[pr] = np.array(arm.length_limits, float).reshape(-1, 2)
        ranges = getattr(arm, "angle_limits", None)   # then theta and joint_max are unused (NaN)
        geometry = Geometry.of(sc)
        if terms is None:
            terms = TERMS if geometry is None else GEOMETRY_TERMS
        elif geometry is not None:   # a caller's own terms keep the scenario's geometry
            terms = with_geometry(terms)
        return cls(
            base=np.array(arm.base, float),
            lengths=np.array(arm.lengths, float),
            theta=float("nan") if ranges is not None else float(arm.link1_limit),
            joint_max=np.full(n - 1, np.nan) if ranges is not None else
            _spread(arm.joint_max, n - 1),
            tau=_spread(ctl.tau, nb),
            # timing "limit": the gains S g, which the speed limit turns into the factor
            # min(S, vmax / |v|) (speed_limit.timing_factor, MATH.md section 8)
            gain=timing_factor(ctl) * _spread(ctl.gain, n),
            xi=float(ctl.xi),
            centers=np.array([d.center for d in disks], float).reshape(-1, 2),
            radii=np.array([d.radius for d in disks], float),
            eta=np.array([d.eta for d in disks], float),
            phi0=np.array(arm.initial_state, float),
            vmax=ctl.joint_speed_limits(pr),
            obstacle_centers=np.array([ob.center for ob in obs], float).reshape(-1, 2),
            obstacle_radii=np.array([ob.radius + ob.safety for ob in obs], float),
            obstacle_beta=np.array([ob.beta for ob in obs], float),
            obstacle_motion=_motion(obs),
            attractor=getattr(ctl, "attractor", "target"),
            terms=tuple(terms),
            joint_types=None if not mixed else chain.types.copy(),
            fixed_angles=None if not mixed else np.array(arm.initial_angles, float),
            length_limits=None if not pr.any() else limits,
            angle_limits=None if ranges is None else np.array(ranges, float).reshape(-1, 2),
            geometry=geometry,
        )


def _spread(value, size: int) -> np.ndarray:
    """A number, or one per entry, as a new float array of ``size`` entries (np.broadcast_to's,
    copied; np.full for a number, at a third of its cost)."""
    a = np.asarray(value, float)
    return np.full(size, a) if a.ndim == 0 else np.broadcast_to(a, (size,)).copy()


def with_geometry(terms) -> tuple:
    """``terms`` and the geometric terms of MATH.md section 12 it does not have (by name):
    GEOMETRY_TERMS itself for TERMS."""
    have = {t.name for t in terms}
    return tuple(terms) + tuple(t for t in GEOMETRY_TERMS if t.name in GEOMETRY_NAMES and t.name not in have)


def _motion(obstacles):
    """Model.obstacle_motion of the scenario's obstacles: None unless one moves."""
    if not any(getattr(ob, "moving", False) for ob in obstacles):
        return None
    knots, vel = zip(*(ob.knots() for ob in obstacles))
    return tuple(knots), np.array(vel, float).reshape(-1, 2)
