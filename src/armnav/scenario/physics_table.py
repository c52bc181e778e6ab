"""The optional ``[physics]`` table of a scenario: what a real arm adds to the kinematic model.

Units are SI: the scenario's lengths are metres, its time seconds (so ``max_joint_speed``
is rad/s). Every field is optional; the defaults describe a plausible real arm and scale
with it (see :class:`PhysicsSpec`). Checks raise :class:`~armnav.support.errors.ScenarioError`
naming the field and the value, before any work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from ..support.tomlfile import read_tables

DEFAULT_DENSITY = 1000.0        # kg/m^3: MuJoCo's default; a hollow aluminium tube averages ~600-1000
DEFAULT_RADIUS_RATIO = 0.02     # capsule radius / link length
DEFAULT_SERVO_TIME = 0.01       # s: the velocity loop's time constant (at most, over all poses)
DEFAULT_RATED_SPEED = 2 * math.pi   # rad/s: a joint's rated speed when the scenario sets no max_joint_speed
DEFAULT_RATE = 1000.0           # Hz, the controller's rate
DEFAULT_TIMESTEP = 5e-4         # s, the largest physics step (the control period is split evenly)
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)
MIN_INERTIA = 1e-12             # kg, kg m^2: the least mass and moment of inertia of a link   # the arm moves in a horizontal plane (gravity along -z)


@dataclass(frozen=True)
class PhysicsSpec:
    """The ``[physics]`` table: what a real arm adds to the kinematic model.

    Per-link or per-joint fields take one number (for every link or joint) or a list of n.
    Defaults left as none are worked out from the arm (``resolve``), so that they scale
    with it.

    Parameters
    ----------
    density : number, optional
        The links' density; excludes ``masses``; with neither, 1000 (MuJoCo's default).
        Unit: kg/m^3. Constraint: one number > 0.
    masses : number or list of numbers, optional
        Each link's mass (a telescoping link's sleeve and rod, split by volume); excludes
        ``density``. Unit: kg.
        Constraint: each > 0, one number or n.
    link_radius : number or list of numbers, optional
        Each link's capsule radius; default 0.02 x the link's length (a telescoping link's
        longest; its rod 0.7 x as thick). Unit: m.
        Constraint: each > 0, one number or n.
    damping : number or list of numbers, default 0
        Viscous friction of each joint. Unit: N m s/rad. Constraint: each >= 0, one number or n.
    servo_gain : number or list of numbers, optional
        Each joint's velocity servo, torque = gain (target - speed); default sum_j abs(M_ij) / 10 ms,
        with M the mass matrix of the stretched arm (the largest it can be in any pose; with
        prismatic joints a bound on it, the telescopes at their longest): joint
        i's own load and what the other joints' accelerations throw at it, so the velocity
        loop's time constant is at most ~10 ms. Unit: N m s/rad (a prismatic joint's N s/m).
        Constraint: each > 0, one number or n.
    torque_limit : number or list of numbers, optional
        Each motor's peak torque (the servo's output is clipped there); default what the servo
        asks to reverse the joint at the rated speed, 2 x servo_gain x (the largest
        ``max_joint_speed``, else 2 pi rad/s; the largest, since each servo also meets what the
        fastest joints throw at it), plus the torque that holds the stretched arm against the
        part of gravity in the arm's plane (none with the default gravity). Unit: N m. A
        prismatic joint's is a force limit (N), sized the same way for the fastest prismatic
        joint (``max_length_speed``, else its stroke l_max - l_min per second).
        Constraint: each > 0, one number or n.
    control_rate : number, default 1000
        How often the controller reads the angles. Unit: Hz. Constraint: > 0.
    timestep : number, default 0.0005
        The largest physics step: the control period is split into equal steps no longer than
        this. Unit: s. Constraint: 0 < timestep <= 0.1.
    gravity : list of 3 numbers, default [0, 0, -9.81]
        [gx, gy, gz]; the default is perpendicular to the arm's plane (a horizontal, SCARA-like
        arm); [0, -9.81, 0] makes it a vertical arm. Unit: m/s^2. Constraint: each finite.

    Raises
    ------
    ScenarioError
        A value of the wrong type, not finite or out of its range, or both ``density`` and
        ``masses`` (naming the field and the value).
    """

    density: float | None = None
    masses: float | tuple[float, ...] | None = None
    link_radius: float | tuple[float, ...] | None = None
    damping: float | tuple[float, ...] = 0.0
    servo_gain: float | tuple[float, ...] | None = None
    torque_limit: float | tuple[float, ...] | None = None
    control_rate: float = DEFAULT_RATE
    timestep: float = DEFAULT_TIMESTEP
    gravity: tuple[float, float, float] = DEFAULT_GRAVITY

    KEYS = ("density", "masses", "link_radius", "damping", "servo_gain", "torque_limit", "control_rate",
            "timestep", "gravity")

    def __post_init__(self):
        set_ = object.__setattr__
        if self.density is not None and self.masses is not None:
            raise ScenarioError("`physics.density` and `physics.masses` exclude each other, got both "
                                f"({self.density!r} and {self.masses!r})")
        for name in ("density", "masses", "link_radius", "servo_gain", "torque_limit"):
            v = getattr(self, name)
            if v is not None:
                set_(self, name, checks.number_or_list(f"physics.{name}", v, allow_zero=False))
        set_(self, "damping", checks.number_or_list("physics.damping", self.damping, allow_zero=True))
        set_(self, "control_rate", checks.positive_number("physics.control_rate", self.control_rate, " (Hz)"))
        set_(self, "timestep", checks.positive_number("physics.timestep", self.timestep, " (s)"))
        if self.timestep > 0.1:
            raise ScenarioError(f"`physics.timestep` must be <= 0.1 s, got {self.timestep!r}")
        g = self.gravity
        if not isinstance(g, (list, tuple)) or len(g) != 3:
            raise ScenarioError(f"`physics.gravity` must be a list of 3 numbers (m/s^2), got {g!r}")
        set_(self, "gravity", tuple(checks.finite_number(f"physics.gravity[{i}]", v) for i, v in enumerate(g)))
        if isinstance(self.density, tuple):
            raise ScenarioError(f"`physics.density` must be one number (kg/m^3), got {list(self.density)!r}")

    @classmethod
    def from_table(cls, table: Any) -> "PhysicsSpec":
        if not isinstance(table, dict):
            raise ScenarioError(f"`physics` must be a table, got {table!r}")
        unknown = sorted(set(table) - set(cls.KEYS))
        if unknown:
            raise ScenarioError(f"unknown key `physics.{unknown[0]}` (known: {', '.join(sorted(cls.KEYS))})")
        return cls(**table)

    @classmethod
    def from_file(cls, path) -> "PhysicsSpec":
        """The ``[physics]`` table of a scenario file (all defaults when it has none)."""
        return cls.from_table(read_tables(path).get("physics", {}))

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def check(self, n: int) -> None:
        """Raise ScenarioError unless every list has the arm's n entries."""
        for name in ("masses", "link_radius", "damping", "servo_gain", "torque_limit"):
            v = getattr(self, name)
            if isinstance(v, tuple) and len(v) != n:
                raise ScenarioError(f"`physics.{name}` must have {n} entries for a {n}-link arm, "
                                    f"got {len(v)}: {list(v)!r}")

    def substeps(self) -> int:
        """Physics steps per control period."""
        return max(1, math.ceil(1.0 / (self.control_rate * self.timestep) - 1e-9))

    def physics_timestep(self) -> float:
        return 1.0 / (self.control_rate * self.substeps())


# -- what the table means for an arm ---------------------------------------------------------

@dataclass(frozen=True)
class ArmPhysics:
    """The numbers of every link and joint (n each), resolved from a spec and an arm.

    A prismatic joint's link (MATH.md section 10) is a telescope: a sleeve of length l_min,
    fixed to the parent at the joint's fixed angle, and a rod of length l_max - l_min (radius
    :data:`ROD_RATIO` x the sleeve's) that slides in it, its end the next joint. The link's
    mass is split between the two by volume; ``body_*`` is the body the joint moves (the whole
    link of a revolute joint, the rod of a prismatic one), ``sleeve_*`` the sleeve (zero for a
    revolute joint)."""

    lengths: np.ndarray        # each link's length (a telescoping link's longest, l_max)
    radius: np.ndarray         # each link's capsule radius (a telescope's sleeve)
    mass: np.ndarray           # each link's mass (a telescope's sleeve and rod)
    inertia: np.ndarray        # (n, 3) principal moments of the moved body about its centre (along, across, z)
    damping: np.ndarray
    servo_gain: np.ndarray     # N m s/rad; a prismatic joint's N s/m
    torque_limit: np.ndarray   # N m; a prismatic joint's force limit, N
    stretched_inertia: np.ndarray   # I_i: what joint i drives with the arm straight (a bound: the diagonal below)
    body_mass: np.ndarray = None        # (n,) the moved body's mass
    sleeve_mass: np.ndarray = None      # (n,) a telescope's sleeve (0: revolute)
    sleeve_inertia: np.ndarray = None   # (n, 3)
    rod_radius: np.ndarray = None       # (n,) a telescope's rod (its link's radius if revolute)
    prismatic: np.ndarray = None        # (n,) bool


ROD_RATIO = 0.7   # a telescope's rod radius / its sleeve's


def speed_unit(scenario) -> str:
    """A joint speed's unit: rad/s, or m/s for a slide (a prismatic joint)."""
    return "rad/s or m/s" if scenario.arm.prismatic else "rad/s"


def _per(v, n) -> np.ndarray:
    return np.array(v, float) if isinstance(v, tuple) else np.full(n, float(v))


def capsule(mass: np.ndarray, length: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Principal moments (n, 3) of solid capsules (a cylinder of ``length`` capped by two
    half-balls of radius r) about their centres: along the axis, and the two across."""
    vc = math.pi * r * r * length
    vs = 4.0 / 3.0 * math.pi * r ** 3
    rho = mass / (vc + vs)
    mc, mh = rho * vc, rho * vs / 2           # the cylinder, each half-ball
    along = mc * r * r / 2 + 2 * (2.0 / 5.0) * mh * r * r
    # a half-ball about its flat face's diameter: 2/5 m r^2; its centre sits 3r/8 off the face
    across = (mc * (3 * r * r + length * length) / 12
              + 2 * mh * ((2.0 / 5.0) * r * r - (3 * r / 8) ** 2 + (length / 2 + 3 * r / 8) ** 2))
    return np.stack([along, across, across], axis=1)


def resolve(spec: PhysicsSpec, scenario, rated=None) -> ArmPhysics:
    """The spec's numbers for ``scenario``'s arm (defaults filled in; see :class:`PhysicsSpec`).
    ``rated``: the joints' rated speeds (rad/s; a prismatic joint's m/s), one number for the
    revolute joints or one per joint (default ``[control] max_joint_speed`` and
    ``max_length_speed``, as :func:`armnav.present.export.urdf`'s velocity limits), which size the
    default torque limits."""
    # huge inputs (masses 1e308) overflow the derived numbers: the finiteness checks at the end
    # name the field in one line, without NumPy's warnings before it
    with np.errstate(all="ignore"):
        return _resolve(spec, scenario, rated)


def _resolve(spec: PhysicsSpec, scenario, rated) -> ArmPhysics:
    from .schema import rated_speeds
    arm = scenario.arm
    n = arm.n
    spec.check(n)
    pr = np.zeros(n, bool)
    pr[list(arm.prismatic)] = True
    lengths = np.array(arm.max_lengths(), float)
    short = lengths.copy()                       # a telescope's sleeve, l_min
    for i, (lo, _) in zip(arm.prismatic, arm.length_limits or ()):
        short[i] = lo
    stroke = np.where(pr, lengths - short, 0.0)   # a telescope's rod
    radius = DEFAULT_RADIUS_RATIO * lengths if spec.link_radius is None else _per(spec.link_radius, n)
    rod_r = np.where(pr, ROD_RATIO * radius, radius)
    sleeve_len = np.where(pr, short, lengths)
    v_sleeve = math.pi * radius ** 2 * sleeve_len + 4.0 / 3.0 * math.pi * radius ** 3
    v_rod = np.where(pr, math.pi * rod_r ** 2 * stroke + 4.0 / 3.0 * math.pi * rod_r ** 3, 0.0)
    volume = v_sleeve + v_rod
    if spec.masses is not None:
        mass = _per(spec.masses, n)
    else:
        mass = (DEFAULT_DENSITY if spec.density is None else spec.density) * volume
    sleeve_m = np.where(pr, mass * (v_sleeve / volume), 0.0)
    body_m = np.where(pr, mass - sleeve_m, mass)
    inertia = capsule(body_m, np.where(pr, stroke, lengths), rod_r)
    sleeve_i = np.where(pr[:, None], capsule(np.where(pr, sleeve_m, 1.0), sleeve_len, radius), 0.0)
    field = "physics.masses" if spec.masses is not None else "physics.density" if spec.density is not None \
        else "physics.link_radius" if spec.link_radius is not None else "arm.lengths"
    for i in range(n):   # what MuJoCo accepts (mjMINVAL = 1e-15), with room
        parts = [(body_m[i], inertia[i, 2])] + ([(sleeve_m[i], sleeve_i[i, 2])] if pr[i] else [])
        for m_, iz in parts:
            if not (m_ > MIN_INERTIA and iz > MIN_INERTIA):
                raise ScenarioError(f"`{field}` gives link {i + 1} a mass of {m_:.3g} kg and a moment of inertia of "
                                    f"{iz:.3g} kg m^2; both must be > {MIN_INERTIA:g}")
    # the moment about the link's own axis cannot act in a planar arm; MuJoCo wants it > 0
    inertia[:, 0] = np.maximum(inertia[:, 0], MIN_INERTIA)
    sleeve_i[pr, 0] = np.maximum(sleeve_i[pr, 0], MIN_INERTIA)
    # a bound on the mass matrix over all poses: M_ij = sum_b m_b J_ib . J_jb + Izz_b w_ib w_jb over
    # the bodies b both joints move, with |J_ib| at most the distance d_ib from revolute joint i to
    # b's centre along the arm stretched at its longest (1 for a prismatic joint, which moves b
    # along a unit vector and does not turn it). Revolute only: the stretched arm's M itself,
    # M_ij = sum_{k >= max(i,j)} Izz_k + m_k d_ki d_kj
    joint = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])   # base to joint i, stretched at l_max
    # the bodies: every link's moved body (at its joint, or a rod's centre at most (l_max + l_min) / 2
    # from its joint), then the sleeves (on joint k's parent)
    centre = joint + np.where(pr, (lengths + short) / 2, lengths / 2)
    b_centre = np.concatenate([centre, (joint + short / 2)[pr]])
    b_link = np.concatenate([np.arange(n), np.flatnonzero(pr) - 1])   # the last joint that moves each body
    b_mass = np.concatenate([body_m, sleeve_m[pr]])
    b_izz = np.concatenate([inertia[:, 2], sleeve_i[pr, 2]])
    moves = np.arange(n)[:, None] <= b_link[None, :]                  # (i, b)
    d = np.where(moves, np.where(pr[:, None], 1.0, b_centre[None, :] - joint[:, None]), 0.0)
    w = np.where(moves & ~pr[:, None], 1.0, 0.0)
    big_m = (d * b_mass) @ d.T + (w * b_izz) @ w.T
    stretched = np.diag(big_m).copy()
    # holding the stretched arm against the in-plane part of gravity
    g_plane = math.hypot(spec.gravity[0], spec.gravity[1])
    hold = g_plane * (d @ b_mass)
    gain = np.sum(np.abs(big_m), axis=1) / DEFAULT_SERVO_TIME if spec.servo_gain is None else _per(spec.servo_gain, n)
    speeds = np.array(rated_speeds(scenario, rated, DEFAULT_RATED_SPEED), float)
    # every servo also meets what the other joints throw at it: all are sized for the fastest joint
    # of their kind (rad/s or m/s)
    top = np.where(pr, np.max(np.where(pr, speeds, 0.0)), np.max(np.where(pr, 0.0, speeds)))
    limit = 2 * gain * top + hold if spec.torque_limit is None else _per(spec.torque_limit, n)
    # huge inputs (density 1e308, gravity 1e308) overflow the derived numbers: MuJoCo would then
    # integrate NaN, so they are input errors here
    g_field = "physics.gravity" if not np.all(np.isfinite(hold)) else field
    for name, what, v in ((field, "masses", mass), (field, "moments of inertia", inertia[:, 2]),
                          (field, "stretched-arm inertia", big_m), (field, "servo gains", gain),
                          ("physics.torque_limit" if spec.torque_limit is not None else g_field, "torque limits", limit)):
        if not np.all(np.isfinite(v)):
            raise ScenarioError(f"`{name}` makes the arm's {what} non-finite ({np.asarray(v).ravel()[:3].tolist()!r}...); "
                                "use smaller values")
    return ArmPhysics(lengths=lengths, radius=radius, mass=mass, inertia=inertia, damping=_per(spec.damping, n),
                      servo_gain=gain, torque_limit=limit, stretched_inertia=stretched, body_mass=body_m,
                      sleeve_mass=sleeve_m, sleeve_inertia=sleeve_i, rod_radius=rod_r, prismatic=pr)
