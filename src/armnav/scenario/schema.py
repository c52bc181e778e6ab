"""Scenarios: one frozen dataclass per concept, each validating itself when built.

A scenario is the arm, the ordered landmarks, the target, the controller and the simulation
settings (MATH.md sections 1-7). Every check raises :class:`~armnav.support.errors.ScenarioError`
with a message that names the field and the value, before any work starts.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..support import checks
from ..support.text import angle, angle_bound, short
from ..support.one_arm import OneArm
from ..support.errors import OrderingWarning, ScenarioError
from ..integrators import METHODS  # the integrator table decides the `method` values
from ..core.kinematics import reach
from ..core.clearance import distances
from ..core.speed_limit import TIMINGS  # [control] timing: "gradient" or "limit"
from .toml_writer import toml_text
from ..support.tomlfile import MAX_DEPTH, MAX_FILE_BYTES, loads_tables, read_tables  # noqa: F401 (re-exported)

SWITCHING_RULES = ("reach", "paper")
ATTRACTORS = ("target", "landmark")   # the outer factor of L_p for p <= h (MATH.md section 9)


# -- field checks (armnav.support.checks, under the names this module has always used) --------------

_number, _positive, _numbers = checks.number, checks.positive, checks.numbers
_scalar_or_list, _point, _string = checks.scalar_or_list, checks.point, checks.string
check_tolerances, RTOL_MIN = checks.tolerances, checks.RTOL_MIN


def landmark_label(scenario, p: int) -> str:
    """Landmark p's (1-based, among all landmarks) label, as the figures and messages show it:
    the user's landmarks LM1, LM2, .. by their user number, those `armnav plan` added a1, a2, .."""
    return landmark_names([lm.auto for lm in scenario.landmarks[:p]])[-1]


def landmark_names(autos) -> list[str]:
    """The labels (LM1.., a1..) of landmarks whose ``auto`` flags are ``autos``, in order: what
    figures, reports and error messages call them (counted from 1, the user's and the
    planner's apart)."""
    out, count = [], {True: 0, False: 0}
    for auto in autos:
        count[bool(auto)] += 1
        out.append(f"a{count[True]}" if auto else f"LM{count[False]}")
    return out


def expand(value, length: int) -> tuple[float, ...]:
    """A scalar-or-list field as a tuple of ``length`` floats."""
    return tuple(value) if isinstance(value, tuple) else (float(value),) * length


def joint_box(arm) -> np.ndarray:
    """(n, 2) closed ranges of the joint angles, the box around the domain D (MATH.md section 3):
    [theta, pi - theta] for joint 1, then [-phimax_i, phimax_i]; the ``angle_limits`` ranges when
    the arm gives them (section 12). Every module that needs the joints' ranges (reachability
    proofs, URDF limits, random poses) reads them here."""
    if arm.angle_limits is not None:
        return state_box(arm)
    theta = float(arm.link1_limit)
    return np.array([(theta, math.pi - theta)] + [(-m, m) for m in expand(arm.joint_max, arm.n - 1)], float)


def rated_speeds(scenario, velocity=None, default: float = 2 * math.pi) -> tuple[float, ...]:
    """Each joint's speed limit: ``velocity`` (one number: the revolute joints'; or one per
    joint), else ``[control] max_joint_speed``, else ``default`` (rad/s); a prismatic
    joint without a list entry takes ``[control] max_length_speed``, else its stroke
    l_max - l_min per second. The URDF's velocity limits, the MJCF's servo command ranges and
    the rated speeds that size the default torque limits (:mod:`armnav.scenario.physics_table`)."""
    arm = scenario.arm
    n = arm.n
    ctl = scenario.control
    pr = set(arm.prismatic)
    # without a limit: `default` for a revolute joint, a prismatic joint's stroke per second
    values = [default] * n
    for i, (lo, hi) in zip(arm.prismatic, arm.length_limits or ()):
        values[i] = hi - lo
    if velocity is None and hasattr(ctl, "joint_speed_limits"):
        # the scenario's own limits, as the integrators take them (Control.joint_speed_limits)
        limits = ctl.joint_speed_limits([i in pr for i in range(n)])
        if limits is not None:
            values = [float(v) if math.isfinite(v) else d for v, d in zip(limits, values)]
    else:
        if velocity is None:   # a duck-typed control: its max_joint_speed
            velocity = getattr(ctl, "max_joint_speed", None)
        if isinstance(velocity, (list, tuple)):
            values = list(velocity)
            if len(values) != n:
                raise ScenarioError(f"`velocity` must be one number or {n}, got {values!r}")
        else:
            stroke = getattr(ctl, "max_length_speed", None)
            for i in range(n):
                if i not in pr and velocity is not None:
                    values[i] = velocity
                elif i in pr and stroke is not None:
                    values[i] = stroke
    each = isinstance(velocity, (list, tuple))   # a list's entries are named by their index
    return tuple(checks.positive_option(f"velocity[{i}]" if each else "velocity", v,
                                        " (m/s)" if i in pr else " (rad/s)")
                 for i, v in enumerate(values))


def state_scale(box, prismatic) -> np.ndarray:
    """(n,) how much of each joint state's axis counts as one radian, so that distances in the
    joint box compare angles and lengths on one scale: 1 for an angle, a prismatic joint's
    stroke / pi (its whole range counts as pi). ``box`` (n, 2) (:func:`state_box`),
    ``prismatic`` (n,) bool."""
    box = np.asarray(box, float)
    return np.where(np.asarray(prismatic, bool), (box[:, 1] - box[:, 0]) / math.pi, 1.0)


def state_box(arm) -> np.ndarray:
    """(n, 2) closed ranges of the joint states q (MATH.md section 10): a revolute joint's angle
    range of :func:`joint_box`, a prismatic joint's ``[l_min, l_max]`` (``length_limits``):
    each joint type's ``box`` (:mod:`armnav.joints`). An all-revolute arm's box is
    :func:`joint_box` itself."""
    from ..joints import all_limits, of_arm
    return np.array([t.box(lim) for t, lim in zip(of_arm(arm), all_limits(arm))], float).reshape(-1, 2)


# -- the concepts ---------------------------------------------------------------------------

def _ranges(key: str, value, joints, kind: str, quote=short):
    """(k, joint index, min, max) of a list of one [min, max] per joint of ``joints`` (of the
    type ``kind``): a list of the right length, finite pairs, min < max (``quote``: how the
    messages quote the values)."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"`{key}` must be a list of [min, max] pairs, got {short(value)}")
    if len(value) != len(joints):
        raise ScenarioError(f"`{key}` must have one [min, max] per {kind} joint ({len(joints)}), "
                            f"got {len(value)}: {quote(list(value))}")
    for k, (i, pair) in enumerate(zip(joints, value)):
        lo, hi = _numbers(f"{key}[{k}]", pair, length=2, quote=quote)
        if not lo < hi:
            raise ScenarioError(f"`{key}[{k}]` = {quote([lo, hi])} needs min < max (joint {i + 1})")
        yield k, i, lo, hi


@dataclass(frozen=True)
class Arm:
    """A planar n-link arm (Sec. II; prismatic joints too, MATH.md section 10): the ``[arm]`` table.

    Angles are relative (eq. 1: link i's heading is phi_1 + ... + phi_i) and in radians. The
    initial angles must lie inside the domain D of the joint limits (Sec. V): every margin
    S_k > 0.

    Parameters
    ----------
    base : list of 2 numbers
        Where joint 1 sits in the plane (Sec. VI puts it at (5, 5)). Unit: length.
    lengths : list of numbers
        The link lengths l_1..l_n, one per link; n is their number. Unit: length.
        Constraint: each > 0, at least one.
    initial_angles : list of numbers
        The relative joint angles phi_1..phi_n at t = 0. Unit: rad (deg with
        ``angle_unit = "deg"``). Constraint: n entries inside D: theta < phi_1 < pi - theta,
        abs(phi_i) < phimax_i for i >= 2.
    link1_limit : number
        theta, the limit of joint 1: theta < phi_1 < pi - theta (margins S_1, S_2); required
        unless ``angle_limits`` is given (not with it). Unit: rad (deg with
        ``angle_unit = "deg"``). Constraint: 0 < theta < pi/2.
    joint_max : number or list of numbers
        phimax_i, the limit of joints 2..n: abs(phi_i) < phimax_i (margins S_3..S_{n+1}); one
        number for all or a list of n-1; required unless ``angle_limits`` is given (not with
        it). Unit: rad (deg with ``angle_unit = "deg"``). Constraint: each in (0, pi].
    joint_types : list of str, optional
        Each joint's type, in chain order (MATH.md section 10): ``"revolute"`` (its state is
        the angle phi_i, its length fixed) or ``"prismatic"`` (its state is the length l_i,
        its relative angle fixed: a telescoping link). Default: all revolute. A prismatic
        joint's ``lengths`` entry is its initial length, its ``initial_angles`` entry its
        fixed relative angle; its ``link1_limit`` (joint 1) or ``joint_max`` entry is ignored.
        Constraint: n entries.
    length_limits : list of [min, max], optional
        [l_min, l_max] of each prismatic joint, in chain order: its margins are
        S = l - l_min and S = l_max - l. Unit: length. Constraint: one pair per prismatic joint
        (required with them, not allowed without), 0 < min < max, the initial length strictly
        inside.
    angle_limits : list of [min, max], optional
        Any joint ranges (MATH.md section 12), instead of ``link1_limit`` and ``joint_max``:
        one [min, max] per revolute joint in chain order (the first is link 1's heading, the
        rest relative angles), each a barrier on both sides, min < phi_i < max. Unit: rad
        (deg with ``angle_unit = "deg"``). Constraint: one pair per revolute joint, min < max,
        inside [-2 pi, 2 pi], the initial angle strictly inside; not with ``link1_limit`` or
        ``joint_max``.
    self_collision : bool, default false
        Links that are not neighbours never cross and keep more than 2 ``link_radius`` apart
        (barriers of MATH.md section 12). Constraint: true or false; the start keeps them apart.
    link_radius : number, default 0.0
        The links' radius (0: segments), for self-collision and for the arm-to-arm pairs of
        ``[[arms]]``. Unit: length. Constraint: >= 0.

    Other Parameters
    ----------------
    angle_unit : str, default "rad"
        A key of the TOML table only: ``"deg"`` reads ``initial_angles``, ``link1_limit`` and
        ``joint_max`` in degrees (they are stored in radians). Constraint: "rad" or "deg".

    Raises
    ------
    ScenarioError
        A value of the wrong type, not finite, out of its range, or initial angles outside D
        (naming the joint and the margin S_k it breaks).

    Examples
    --------
    >>> import armnav
    >>> arm = armnav.Arm(base=(0, 0), lengths=(1.0, 1.0), initial_angles=(1.5, 0.5),
    ...                  link1_limit=0.3, joint_max=2.5)
    >>> arm.n
    2
    >>> armnav.Arm(base=(0, 0), lengths=(1.0, 1.0), initial_angles=(0.1, 0.5),
    ...            link1_limit=0.3, joint_max=2.5)
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `arm.initial_angles[0]` = 0.1 is outside D: joint 1 needs S_1 = phi_1 - theta > 0 ...
    """

    base: tuple[float, float]
    lengths: tuple[float, ...]
    initial_angles: tuple[float, ...]
    link1_limit: float | None = None
    joint_max: float | tuple[float, ...] | None = None
    joint_types: tuple[str, ...] | None = None
    length_limits: tuple[tuple[float, float], ...] | None = None
    angle_limits: tuple[tuple[float, float], ...] | None = None
    self_collision: bool = False
    link_radius: float = 0.0

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "base", _point("arm.base", self.base))
        set_(self, "lengths", _numbers("arm.lengths", self.lengths, positive=True, min_length=1))
        n = len(self.lengths)
        set_(self, "initial_angles", _numbers("arm.initial_angles", self.initial_angles, length=n, quote=angle))
        if self.angle_limits is not None:   # the range form replaces the paper's (MATH.md section 12)
            for key in ("link1_limit", "joint_max"):
                if getattr(self, key) is not None:
                    raise ScenarioError(f"`arm.angle_limits` replaces `arm.{key}` = {angle(getattr(self, key))}: "
                                        f"give the joint ranges in one form, not both")
        else:
            for key in ("link1_limit", "joint_max"):
                if getattr(self, key) is None:
                    raise ScenarioError(f"missing key `arm.{key}` (or `arm.angle_limits`, one [min, max] per "
                                        f"revolute joint)")
            theta = _positive("arm.link1_limit", self.link1_limit, angle)
            if theta >= math.pi / 2:
                raise ScenarioError(f"`arm.link1_limit` must be < {angle_bound('pi/2', math.pi / 2)} so that theta < "
                                    f"phi_1 < pi - theta is not empty, got {angle(theta)}")
            set_(self, "link1_limit", theta)
            jm = _scalar_or_list("arm.joint_max", self.joint_max, n - 1, quote=angle)
            for i, v in enumerate(expand(jm, n - 1)):
                if v > math.pi:
                    raise ScenarioError(f"`arm.joint_max` must be <= {angle_bound('pi', math.pi)}, got {angle(v)} "
                                        f"for joint {i + 2}")
            set_(self, "joint_max", jm)
        if not isinstance(self.self_collision, bool):
            raise ScenarioError(f"`arm.self_collision` must be true or false, got {short(self.self_collision)}")
        set_(self, "link_radius", checks.nonnegative("arm.link_radius", self.link_radius))
        self._check_chain()
        self._check_angle_limits()
        self._check_domain()
        if self.self_collision:
            self._check_self_clear()

    @property
    def n(self) -> int:
        """n, the number of links."""
        return len(self.lengths)

    @property
    def types(self) -> tuple[str, ...]:
        """Each joint's type name (all ``"revolute"`` by default)."""
        return self.joint_types if self.joint_types is not None else ("revolute",) * self.n

    @property
    def prismatic(self) -> tuple[int, ...]:
        """The indices (0-based) of the prismatic joints: those whose state is a length (a
        joint type of KIND "length", :mod:`armnav.joints`)."""
        if self.joint_types is None:   # all revolute (the default): asked several times a run
            return ()
        from ..joints import BY_NAME
        return tuple(i for i, t in enumerate(self.types) if BY_NAME[t].kind == "length")

    @property
    def chain(self):
        """The arm as an :class:`armnav.core.chain.Chain` (forward kinematics of any joint types)."""
        from ..core.chain import BY_NAME, Chain
        pr = set(self.prismatic)
        return Chain(self.base, [BY_NAME[t].code for t in self.types],
                     [self.initial_angles[i] if i in pr else self.lengths[i] for i in range(self.n)])

    @property
    def initial_state(self) -> tuple[float, ...]:
        """q at t = 0, one entry per joint: the angle phi_i, or a prismatic joint's length l_i."""
        pr = set(self.prismatic)
        return tuple(self.lengths[i] if i in pr else self.initial_angles[i] for i in range(self.n))

    def max_lengths(self) -> tuple[float, ...]:
        """Every link's longest length: a prismatic joint's l_max, else its fixed length."""
        out = list(self.lengths)
        for i, (_, hi) in zip(self.prismatic, self.length_limits or ()):
            out[i] = hi
        return tuple(out)

    def _check_chain(self):
        from ..core.chain import BY_NAME
        set_ = object.__setattr__
        n = self.n
        if self.joint_types is not None:
            types = self.joint_types
            if not isinstance(types, (list, tuple)):
                raise ScenarioError(f"`arm.joint_types` must be a list of {' or '.join(map(repr, BY_NAME))}, "
                                    f"got {short(types)}")
            if len(types) != n:
                raise ScenarioError(f"`arm.joint_types` must have {n} entries (one per link), got {len(types)}: "
                                    f"{short(list(types))}")
            for i, t in enumerate(types):
                if not isinstance(t, str) or t not in BY_NAME:
                    raise ScenarioError(f"`arm.joint_types[{i}]` must be one of {', '.join(map(repr, BY_NAME))}, "
                                        f"got {short(t)}")
            set_(self, "joint_types", tuple(types))
        pr = self.prismatic
        lim = self.length_limits
        if lim is None:
            if pr:
                raise ScenarioError(f"`arm.length_limits` is required with prismatic joints: one [min, max] per "
                                    f"prismatic joint ({len(pr)} here: joints {', '.join(str(i + 1) for i in pr)})")
            return
        out = []
        for k, i, lo, hi in _ranges("arm.length_limits", lim, pr, "prismatic"):
            if not lo > 0:
                raise ScenarioError(f"`arm.length_limits[{k}]` min must be > 0 (joint {i + 1}), got {short(lo)}")
            if not lo < self.lengths[i] < hi:
                raise ScenarioError(f"`arm.lengths[{i}]` = {short(self.lengths[i])} is outside D: prismatic joint "
                                    f"{i + 1} needs {short(lo)} < l_{i + 1} < {short(hi)} (`arm.length_limits[{k}]`)")
            out.append((lo, hi))
        set_(self, "length_limits", tuple(out))

    @property
    def revolute(self) -> tuple[int, ...]:
        """The indices (0-based) of the angle joints (revolute): those ``angle_limits`` has a
        range for, in order."""
        pr = set(self.prismatic)
        return tuple(i for i in range(self.n) if i not in pr)

    def _check_angle_limits(self):
        """``angle_limits``: one [min, max] per revolute joint, min < max, inside [-2 pi, 2 pi]
        (the initial angle strictly inside is the domain's check)."""
        lim = self.angle_limits
        if lim is None:
            return
        out = []
        for k, i, lo, hi in _ranges("arm.angle_limits", lim, self.revolute, "revolute", angle):
            if lo < -2 * math.pi or hi > 2 * math.pi:
                raise ScenarioError(f"`arm.angle_limits[{k}]` = {angle([lo, hi])} must lie inside "
                                    f"{angle_bound('[-2pi, 2pi]', [-2 * math.pi, 2 * math.pi])} "
                                    f"(joint {i + 1})")
            out.append((lo, hi))
        object.__setattr__(self, "angle_limits", tuple(out))

    def _check_self_clear(self):
        """With ``self_collision``, no two links that are not neighbours touch at the start
        (their distance is more than 2 ``link_radius``)."""
        from ..core.clearance import self_distances
        pts = self.chain.positions(self.initial_state)
        d = self_distances(pts)
        if d.size == 0:
            return
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if not d[i, j] > 2 * self.link_radius:
            raise ScenarioError(f"`arm.initial_angles` = {angle(list(self.initial_angles))}: links {i + 1} and "
                                f"{j + 1} are {d[i, j]:.6g} apart at the start, not more than 2 x `arm.link_radius` "
                                f"= {2 * self.link_radius:g} (`arm.self_collision` = true)")

    def _check_domain(self):
        from ..joints import all_limits, of_arm
        from ..terms.joint_limits import margin_owners   # the names' one table (numba: only here)
        theta, q0 = self.link1_limit, self.initial_state
        owners = margin_owners(self)
        rev = {i: k for k, i in enumerate(self.revolute)}
        k = 0
        for i, (t, lim) in enumerate(zip(of_arm(self), all_limits(self))):
            ((form, a, b),), _ = t.limits(lim)
            q = q0[i]
            # the type's margins, exact |.| (terms.joint_limits smooths it within 1e-9)
            margins = {"low_abs": (q - a, b - abs(q)), "abs": (b - abs(q),), "box": (q - a, b - q)}[form]
            if t.kind == "angle":   # a length joint's are checked with its length_limits (_check_chain)
                for j, margin in enumerate(margins):
                    if not margin > 0:
                        bound = (f"`arm.angle_limits[{rev[i]}]` = {angle([a, b])}" if lim.angle is not None else
                                 f"theta = {angle(theta)}" if i == 0 else
                                 f"phimax_{i + 1} = {angle(expand(self.joint_max, self.n - 1)[i - 1])}")
                        raise ScenarioError(f"`arm.initial_angles[{i}]` = {angle(self.initial_angles[i])} is outside "
                                            f"D: joint {i + 1} needs {owners[k + j][1]} > 0 ({bound})")
            k += len(margins)


@dataclass(frozen=True)
class Landmark:
    """A disk (Defs. 1-2): a landmark (a ``[[landmarks]]`` table) or the target (``[target]``).

    Landmarks are visited in the order of the file; the target is landmark h+1. Each centre
    must be within the arm's reach (not farther from the base than the sum of the lengths,
    not inside the dead zone).

    Parameters
    ----------
    center : list of 2 numbers
        The centre c_p of the disk. Unit: length. Constraint: within the arm's reach.
    radius : number
        The disk's radius r_p: the ``reach`` rule switches to the next mode once the end
        effector is inside it, and a run has reached the target when it ends inside the
        target's disk. Unit: length. Constraint: > 0.
    eta : number
        eta_p, the weight of the attraction A_p = abs(X - c_p)^2 / 2 in L_p (eq. 8).
        Unit: 1/length^2 (L_p's bracket is dimensionless). Constraint: > 0.
    auto : bool, default false
        Marks a landmark that ``armnav plan`` inserted (an escape landmark between the
        user's); the controller treats it like any other, only figures and reports tell it
        apart. Constraint: true or false; the target cannot be ``auto``.
    name : str, default "landmark"
        How error messages name the disk (the loader passes the label the figures show,
        ``LM1``, ``LM2``, .. counted from 1, ``a1``, .. for ``auto`` ones, or ``target``); not a
        key of the file.

    Raises
    ------
    ScenarioError
        A centre that is not two finite numbers, a radius or eta not > 0, or an ``auto`` that
        is not a bool.

    Examples
    --------
    >>> import armnav
    >>> armnav.Landmark(center=(26.0, 10.0), radius=0.5, eta=0.05).center
    (26.0, 10.0)
    >>> armnav.Landmark(center=(26.0, 10.0), radius=0.0, eta=0.05, name="LM1")
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `LM1.radius` must be > 0, got 0.0
    """

    center: tuple[float, float]
    radius: float
    eta: float
    name: str = field(default="landmark", compare=False, repr=False)
    auto: bool = False

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "center", _point(f"{self.name}.center", self.center))
        set_(self, "radius", _positive(f"{self.name}.radius", self.radius))
        set_(self, "eta", _positive(f"{self.name}.eta", self.eta))
        if not isinstance(self.auto, bool):
            raise ScenarioError(f"`{self.name}.auto` must be true or false, got {short(self.auto)}")


@dataclass(frozen=True)
class Control:
    """Controller parameters (eqs. 8, 12) and the switching rule: the ``[control]`` table.

    The lengths of the lists are checked against the arm by [`Scenario`][armnav.scenario.schema.Scenario].

    Parameters
    ----------
    xi : number
        xi, the constant in L_p's bracket (eq. 8): L_p = C (xi + eta_p A_p + sum_k tau_k / S_k).
        Unit: none. Constraint: > 0.
    gain : number or list of numbers
        The gains g_i of the controller v_i = -g_i dL_p/dphi_i (eq. 12; the paper's varphi_i):
        one number for all joints or a list of n. Larger gains move faster along the same path.
        Unit: rad^2 / (length^2 x time) (v_i is in rad per unit time, dL_p/dphi_i in length^2
        per rad). Constraint: each > 0.
    tau : number or list of numbers
        tau_k, the weights of the joint-limit barriers tau_k / S_k in L_p (eq. 8): one number
        for all or a list of one per margin, in chain order: n+1 for a revolute arm (S_1, S_2
        for joint 1, then one per joint 2..n), and one more for every prismatic joint after
        the first (each has two margins, MATH.md section 10). Unit: rad (length for a
        prismatic margin). Constraint: each > 0.
    switching : str, default "reach"
        When to move on to the next landmark: ``"reach"`` once the end effector is inside the
        current landmark's disk; ``"paper"`` by eq. (9), on the distance from the start (which
        needs Def. 3's ordering of the landmarks). Constraint: "reach" or "paper".
    max_joint_speed : number or list of numbers, optional
        Beyond the paper (MATH.md section 8): a limit on every abs(dphi_i/dt), met by scaling
        all joint speeds by one common factor, so the path, the switch points and the proof
        stay and only the timing changes. One number for all revolute joints or a list of n
        (a prismatic joint's entry in length per unit time); none by default. Unit: rad per
        unit time. Constraint: each > 0.
    max_length_speed : number, optional
        The limit on every prismatic joint's abs(dl_i/dt) (MATH.md section 10), met by the
        same common factor; without it a scalar ``max_joint_speed`` leaves the prismatic
        joints unlimited. Unit: length per unit time. Constraint: > 0, and the arm has a
        prismatic joint (else it would limit nothing: refused).
    attractor : str, default "target"
        Beyond the paper (MATH.md section 9): the outer factor of L_p in modes p <= h:
        ``"target"`` (eq. 8, C = abs(X - c_rho)^2 / 2) or ``"landmark"`` (A_p, the active
        landmark's own attractor). Constraint: "target" or "landmark".
    timing : str, optional
        Beyond the paper (MATH.md section 8): ``"gradient"`` (the default when unset: eq. 12's
        v = -g grad L_p, slow where grad L_p is small) or ``"limit"``: the same v scaled by one
        factor so that the fastest joint runs at its limit (``max_joint_speed``, required, and
        ``max_length_speed`` for a prismatic joint), capped at 1000 times eq. (12)'s speed near
        a critical point of L_p. The same path, only faster; the proof stays. Constraint:
        "gradient" or "limit".

    Raises
    ------
    ScenarioError
        A value not a positive finite number (or list of them), or an unknown rule.

    Examples
    --------
    >>> import armnav
    >>> armnav.Control(xi=0.001, gain=0.05, tau=1e-5, switching="paper").switching
    'paper'
    >>> armnav.Control(xi=0.001, gain=[0.05, -1.0], tau=1e-5)
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `control.gain[1]` must be > 0, got -1.0
    """

    xi: float
    gain: float | tuple[float, ...]
    tau: float | tuple[float, ...]
    switching: str = "reach"
    max_joint_speed: float | tuple[float, ...] | None = None
    attractor: str = "target"
    max_length_speed: float | None = None
    timing: str | None = None

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "xi", _positive("control.xi", self.xi))
        if self.max_length_speed is not None:
            set_(self, "max_length_speed", _positive("control.max_length_speed", self.max_length_speed))
        for name in ("gain", "tau", "max_joint_speed"):
            v = getattr(self, name)
            if v is None and name == "max_joint_speed":
                continue
            set_(self, name, _numbers(f"control.{name}", v, positive=True)
                 if isinstance(v, (list, tuple)) else _positive(f"control.{name}", v))
        if self.switching not in SWITCHING_RULES:
            raise ScenarioError(f"`control.switching` must be one of {', '.join(SWITCHING_RULES)}, "
                                f"got {short(self.switching)}")
        if self.attractor not in ATTRACTORS:
            raise ScenarioError(f"`control.attractor` must be one of {', '.join(map(repr, ATTRACTORS))}, "
                                f"got {short(self.attractor)}")
        if self.timing is not None and self.timing not in TIMINGS:
            raise ScenarioError(f"`control.timing` must be one of {', '.join(map(repr, TIMINGS))}, "
                                f"got {short(self.timing)}")
        if self.timing == "limit" and self.max_joint_speed is None:
            raise ScenarioError("`control.max_joint_speed` is required with `control.timing` = \"limit\" "
                                "(the speed the fastest joint runs at), got none")

    def require_limits(self, prismatic) -> None:
        """With timing ``"limit"``, every joint needs a finite speed limit (a prismatic one
        ``max_length_speed`` or a list entry).

        Parameters
        ----------
        prismatic : array_like of bool
            (n,) which joints are prismatic.

        Raises
        ------
        ScenarioError
            Naming ``control.max_length_speed`` when a joint has no limit.
        """
        if self.timing != "limit":
            return
        limits = self.joint_speed_limits(prismatic)
        for i in np.flatnonzero(~np.isfinite(limits)):
            raise ScenarioError(f"`control.max_length_speed` is required with `control.timing` = \"limit\" "
                                f"(joint {i + 1} is prismatic), got none")


    def joint_speed_limits(self, prismatic) -> "np.ndarray | None":
        """Every joint's speed limit, as the integrators take it.

        Parameters
        ----------
        prismatic : array_like of bool
            (n,) which joints are prismatic (their limit is ``max_length_speed``).

        Returns
        -------
        numpy.ndarray or None
            (n,) the limits (rad or length per unit time; inf: none), or None without any.
        """
        pr = np.asarray(prismatic, bool)
        v, vl = self.max_joint_speed, self.max_length_speed
        if v is None and (vl is None or not pr.any()):
            return None
        n = pr.shape[0]
        if isinstance(v, tuple):
            out = np.array(v, float)
        else:
            out = np.full(n, np.inf if v is None else float(v))
            out[pr] = np.inf
        if vl is not None:
            out[pr] = vl
        return out

DEFAULT_OBSTACLE_BETA = 1e-2  # works on the paper example with an obstacle in the way (tests)


@dataclass(frozen=True)
class Obstacle:
    """A disk every link must keep clear of (beyond the paper, MATH.md section 8): an
    ``[[obstacles]]`` table.

    L_p gains the avoidance terms beta / W_ik for every link i, where W_ik is half the squared
    distance from link i's segment to the centre minus the squared (radius + safety). The
    obstacle must not overlap the arm at the start, nor cover a landmark's or the target's
    centre.

    Parameters
    ----------
    center : list of 2 numbers, optional
        The obstacle's centre (at t = 0 when it moves); required unless ``path`` gives it.
        Unit: length.
    radius : number
        The obstacle's radius (required for a disk). Unit: length. Constraint: > 0.
    beta : number, default 0.01
        The weight of the avoidance terms beta / W_ik in L_p. Unit: length^2.
        Constraint: > 0.
    safety : number, default 0.0
        Widens the disk the controller keeps out of to radius + safety, without changing what
        is drawn or reported. Unit: length. Constraint: >= 0.
    velocity : list of 2 numbers, optional
        A moving obstacle (MATH.md section 11): its centre moves at this constant velocity
        from ``center`` at t = 0, o(t) = center + velocity t. Unit: length per unit time.
    path : list of [t, x, y], optional
        A moving obstacle: time-stamped centres, the first at t = 0, times strictly
        increasing; the centre moves linearly between them and stays at the last one after its
        time. ``center``, if given too, must be the first point. Not with ``velocity``.
    name : str, default "obstacle"
        How error messages name the obstacle (the loader passes ``obstacles[k]``); not a key
        of the file.

    Other Parameters
    ----------------
    polygon : list of [x, y], optional
        A table with this key instead of ``center``/``path`` and ``radius`` is a convex
        polygon ([`Polygon`][armnav.scenario.schema.Polygon], MATH.md section 12): its
        vertices in order, either orientation; ``beta`` and ``safety`` as a disk's. Unit:
        length. Constraint: 3 or more, convex, not crossing itself, no three in a line; not
        touching the arm at the start.
    segment : list of 2 [x, y], optional
        A table with this key is a wall ([`Wall`][armnav.scenario.schema.Wall]): a segment
        every link keeps clear of (the base may sit on it); ``beta`` and ``safety`` as a
        disk's. Unit: length. Constraint: two distinct points; not touching the arm at the
        start.

    Raises
    ------
    ScenarioError
        A value of the wrong type or out of range.

    Examples
    --------
    >>> import armnav
    >>> sc = armnav.paper_example()
    >>> sc = sc.replace(obstacles=(armnav.Obstacle(center=(21.5, 20.0), radius=0.8),))
    >>> sc.obstacles[0].beta
    0.01
    """

    center: tuple[float, float] | None = None
    radius: float = None   # type: ignore[assignment]  (required: checked below)
    beta: float = DEFAULT_OBSTACLE_BETA
    safety: float = 0.0
    velocity: tuple[float, float] | None = None
    path: tuple[tuple[float, float, float], ...] | None = None
    name: str = field(default="obstacle", compare=False, repr=False)

    def __post_init__(self):
        set_ = object.__setattr__
        name = self.name
        if self.velocity is not None and self.path is not None:
            raise ScenarioError(f"`{name}` gives both `velocity` and `path`: a moving obstacle takes one of them")
        if self.path is not None:
            set_(self, "path", _path(f"{name}.path", self.path))
            first = self.path[0][1:]
            if self.center is None:
                set_(self, "center", first)
        elif self.center is None:
            raise ScenarioError(f"missing key `{name}.center` (or a `path`, whose first point is the centre)")
        set_(self, "center", _point(f"{name}.center", self.center))
        if self.path is not None and self.center != self.path[0][1:]:
            raise ScenarioError(f"`{name}.center` = {short(list(self.center))} must be the first point of "
                                f"`{name}.path`, {short(list(self.path[0][1:]))}")
        if self.velocity is not None:
            set_(self, "velocity", _point(f"{name}.velocity", self.velocity))
        set_(self, "radius", _positive(f"{name}.radius", self.radius))
        set_(self, "beta", _positive(f"{name}.beta", self.beta))
        set_(self, "safety", checks.nonnegative(f"{name}.safety", self.safety))

    @property
    def moving(self) -> bool:
        """Whether the centre moves (a non-zero ``velocity``, or a ``path`` of several points)."""
        if self.velocity is not None:
            return any(v != 0.0 for v in self.velocity)
        return self.path is not None and len(self.path) > 1

    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """The motion as :mod:`armnav.terms.obstacles` packs it.

        Returns
        -------
        tuple of numpy.ndarray
            Knots (K, 3) of (t, x, y) from t = 0, and (2,) the velocity after the last one
            (the ``velocity``, else 0).

        Examples
        --------
        >>> import armnav
        >>> kn, v = armnav.Obstacle(center=(1.0, 2.0), radius=0.5, velocity=(0.5, 0.0)).knots()
        >>> kn.tolist(), v.tolist()
        ([[0.0, 1.0, 2.0]], [0.5, 0.0])
        """
        if self.path is not None:
            return np.array(self.path, float), np.zeros(2)
        v = np.zeros(2) if self.velocity is None else np.array(self.velocity, float)
        return np.array([(0.0, *self.center)], float), v

    def center_at(self, t) -> np.ndarray:
        """o(t), the centre at time(s) t (MATH.md section 11).

        Parameters
        ----------
        t : float or array_like of float
            One time or k times.

        Returns
        -------
        numpy.ndarray
            (2,) for a number, (k, 2) for k times.

        Examples
        --------
        >>> import armnav
        >>> ob = armnav.Obstacle(radius=0.5, center=None, path=[[0.0, 1.0, 2.0], [2.0, 3.0, 2.0]])
        >>> ob.center_at(1.0).tolist(), ob.center_at(9.0).tolist()
        ([2.0, 2.0], [3.0, 2.0])
        """
        from ..core.clearance import track
        ts = np.atleast_1d(np.asarray(t, float))
        out = track((self,), ts)[:, 0]
        return out[0] if np.ndim(t) == 0 else out


def _vertices(name: str, value, count: int | None = None) -> tuple[tuple[float, float], ...]:
    """A list of [x, y] points (``count`` of them, else 3 or more), finite."""
    if not isinstance(value, (list, tuple)) or (count is not None and len(value) != count) \
            or (count is None and len(value) < 3):
        want = f"{count} [x, y] points" if count is not None else "a list of 3 or more [x, y] vertices"
        raise ScenarioError(f"`{name}` must be {want}, got {short(value)}")
    return tuple(_point(f"{name}[{j}]", v) for j, v in enumerate(value))


@dataclass(frozen=True)
class Polygon:
    """A convex polygon every link keeps clear of (MATH.md section 12): an ``[[obstacles]]``
    table with ``polygon``.

    L_p gains the barriers beta psi(W) of every joint P_1..P_n against the polygon and of every
    vertex against every link (:mod:`armnav.terms.polygons`). It must not touch the arm at the
    start.

    Parameters
    ----------
    vertices : list of [x, y]
        The corners, in order around the polygon (either orientation): the file's ``polygon``
        key. Unit: length. Constraint: 3 or more, convex, no three in a line, no repeated
        vertex, not crossing itself.
    beta : number, default 0.01
        The weight of its barriers in L_p. Unit: length^2. Constraint: > 0.
    safety : number, default 0.0
        The controller keeps the links this much farther away (what is drawn and reported is
        the polygon). Unit: length. Constraint: >= 0.
    name : str, default "polygon"
        How messages name it (the loader passes ``obstacles[k]``, its table's index in the
        file); not a key of the file.

    Raises
    ------
    ScenarioError
        A vertex that is not two finite numbers, a polygon that is not convex (or crosses
        itself, or is degenerate), a beta not > 0 or a negative safety.

    Examples
    --------
    >>> import armnav
    >>> armnav.Polygon(vertices=[(0, 0), (1, 0), (1, 1), (0, 1)]).vertices[2]
    (1.0, 1.0)
    >>> armnav.Polygon(vertices=[(0, 0), (1, 0), (0.2, 0.2), (0, 1)], name="obstacles[1]")
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `obstacles[1].polygon` = [[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]] must be convex ...
    """

    vertices: tuple[tuple[float, float], ...]
    beta: float = DEFAULT_OBSTACLE_BETA
    safety: float = 0.0
    name: str = field(default="polygon", compare=False, repr=False)

    def __post_init__(self):
        set_ = object.__setattr__
        key = f"{self.name}.polygon"
        set_(self, "vertices", _vertices(key, self.vertices))
        from ..terms.polygons import convex_ccw
        try:
            convex_ccw(self.vertices)
        except ValueError as e:
            why = str(e).split(", got")[0].replace("a polygon", "it")
            raise ScenarioError(f"`{key}` = {short(_plain(self.vertices))} {_polygon_fault(why)}") from None
        set_(self, "beta", _positive(f"{self.name}.beta", self.beta))
        set_(self, "safety", checks.nonnegative(f"{self.name}.safety", self.safety))


def _polygon_fault(why: str) -> str:
    """convex_ccw's reason, as the rest of a one-line message."""
    if "overflow" in why:
        return "overflows float64: its edges are not finite; move the origin near the arm or use larger units"
    if "convex" in why:
        return "must be convex (every turn the same way), and it is not"
    if "cross itself" in why:
        return "crosses itself (it winds round more than once)"
    return "is degenerate: a vertex repeats or three lie in a line"


@dataclass(frozen=True)
class Wall:
    """A wall: a segment every link keeps clear of (MATH.md section 12), an ``[[obstacles]]``
    table with ``segment``; its barriers are a two-vertex polygon's (:mod:`armnav.terms.walls`).

    Parameters
    ----------
    segment : list of 2 [x, y]
        Its two ends. Unit: length. Constraint: distinct (length > 0).
    beta : number, default 0.01
        The weight of its barriers in L_p. Unit: length^2. Constraint: > 0.
    safety : number, default 0.0
        The controller keeps the links this much farther away. Unit: length. Constraint: >= 0.
    name : str, default "wall"
        How messages name it (the loader passes ``obstacles[k]``); not a key of the file.

    Raises
    ------
    ScenarioError
        A point that is not two finite numbers, a zero-length segment, a beta not > 0 or a
        negative safety.

    Examples
    --------
    >>> import armnav
    >>> armnav.Wall(segment=[(0, 0), (0, 0)], name="obstacles[0]")
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `obstacles[0].segment` = [[0.0, 0.0], [0.0, 0.0]] has length 0: a wall needs two distinct ends
    """

    segment: tuple[tuple[float, float], tuple[float, float]]
    beta: float = DEFAULT_OBSTACLE_BETA
    safety: float = 0.0
    name: str = field(default="wall", compare=False, repr=False)

    def __post_init__(self):
        set_ = object.__setattr__
        key = f"{self.name}.segment"
        set_(self, "segment", _vertices(key, self.segment, 2))
        from ..terms.walls import segments
        try:
            segments([self.segment])
        except ValueError:
            (x0, y0), (x1, y1) = self.segment
            if (x0, y0) == (x1, y1):
                raise ScenarioError(f"`{key}` = {short(_plain(self.segment))} has length 0: a wall needs two "
                                    f"distinct ends") from None
            raise ScenarioError(f"`{key}` = {short(_plain(self.segment))} has length "
                                f"{math.hypot(x1 - x0, y1 - y0):.3g}, too short to resolve at its coordinates "
                                f"(under 1e-12 of them): move the origin near the arm or use larger units") from None
        set_(self, "beta", _positive(f"{self.name}.beta", self.beta))
        set_(self, "safety", checks.nonnegative(f"{self.name}.safety", self.safety))

    @property
    def vertices(self) -> tuple[tuple[float, float], ...]:
        """Its two ends, as a polygon's vertices (the barrier's packing)."""
        return self.segment


@dataclass(frozen=True)
class Workspace:
    """The workspace box every joint P_1..P_n stays inside (MATH.md section 12): the
    ``[workspace]`` table. The base may sit on its edge (as OMPL's problems put it).

    Parameters
    ----------
    bounds : [[xmin, xmax], [ymin, ymax]]
        The box. Unit: length. Constraint: xmin < xmax, ymin < ymax.
    beta : number, default 0.01
        The weight of its barriers (four linear clearances per joint) in L_p. Unit: length.
        Constraint: > 0.

    Raises
    ------
    ScenarioError
        Bounds of the wrong shape, not finite, or empty; a beta not > 0.

    Examples
    --------
    >>> import armnav
    >>> armnav.Workspace(bounds=[[0, 1.25], [0, 1.25]]).bounds
    ((0.0, 1.25), (0.0, 1.25))
    """

    bounds: tuple[tuple[float, float], tuple[float, float]]
    beta: float = DEFAULT_OBSTACLE_BETA

    def __post_init__(self):
        b = self.bounds
        if not isinstance(b, (list, tuple)) or len(b) != 2:
            raise ScenarioError(f"`workspace.bounds` must be [[xmin, xmax], [ymin, ymax]], got {short(b)}")
        out = tuple(_numbers(f"workspace.bounds[{i}]", r, length=2) for i, r in enumerate(b))
        for i, (lo, hi) in enumerate(out):
            if not lo < hi:
                raise ScenarioError(f"`workspace.bounds[{i}]` = {short([lo, hi])} needs min < max "
                                    f"({'x' if i == 0 else 'y'})")
        object.__setattr__(self, "bounds", out)
        object.__setattr__(self, "beta", _positive("workspace.beta", self.beta))


def _path(name: str, value) -> tuple[tuple[float, float, float], ...]:
    """A moving obstacle's path: a non-empty list of [t, x, y], finite, from t = 0, times
    strictly increasing (MATH.md section 11)."""
    if not isinstance(value, (list, tuple)) or not value:
        raise ScenarioError(f"`{name}` must be a non-empty list of [t, x, y] points, got {short(value)}")
    out = []
    for j, entry in enumerate(value):
        pt = checks.numbers(f"{name}[{j}]", entry, length=3)
        if j == 0 and pt[0] != 0.0:
            raise ScenarioError(f"`{name}[0]` must start at t = 0 (the obstacle's place at the start), got "
                                f"{short(list(entry))}")
        if j and not pt[0] > out[-1][0]:
            raise ScenarioError(f"`{name}[{j}]`: the times must increase strictly, got t = {pt[0]:g} after "
                                f"t = {out[-1][0]:g}")
        out.append(pt)
    return tuple(out)


@dataclass(frozen=True)
class Simulation:
    """How to integrate, and for how long: the ``[simulation]`` table.

    Parameters
    ----------
    t_final : number
        Where the run ends (a stall may end it earlier with ``stop_on_stall``).
        Unit: time. Constraint: > 0.
    method : str, default "auto"
        The integrator: ``"auto"`` (``compiled`` when it supports the scenario, else
        ``scipy``), ``"compiled"`` (the numba Rodas4 path; an error when it does not support
        the scenario), ``"scipy"`` (SciPy's LSODA, the reference) or ``"rk4"`` (the paper's
        fixed-step method, which needs ``dt``). Constraint: one of "auto", "compiled", "scipy",
        "rk4".
    dt : number, optional
        The RK4 step; required with ``method = "rk4"``, unused otherwise. Unit: time.
        Constraint: > 0.
    rtol : number, default 1e-08
        Relative error tolerance of the adaptive integrators. Unit: none.
        Constraint: 100 eps (2.2e-14) <= rtol < 1.
    atol : number, default 1e-10
        Absolute error tolerance of the adaptive integrators. Unit: rad. Constraint: > 0.
    stall_speed : number, optional
        The end-effector speed under which an unfinished run counts as stopped (stalled); by
        default 1e-6 times the arm's total length, per unit time. Unit: length per unit time.
        Constraint: > 0.
    stop_on_stall : bool, default false
        End a stalled run once the stall has lasted 1% of ``t_final``, instead of going on to
        ``t_final``. Constraint: true or false.

    Raises
    ------
    ScenarioError
        A value out of range, an unknown method, or ``rk4`` without ``dt``.

    Examples
    --------
    >>> import armnav
    >>> armnav.Simulation(t_final=50.0, method="scipy").rtol
    1e-08
    >>> armnav.Simulation(t_final=50.0, method="rk4")
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `simulation.dt` is required with method = "rk4", got none
    """

    t_final: float
    method: str = "auto"
    dt: float | None = None
    rtol: float = 1e-8
    atol: float = 1e-10
    stall_speed: float | None = None
    stop_on_stall: bool = False

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "t_final", _positive("simulation.t_final", self.t_final))
        if self.method not in METHODS:
            raise ScenarioError(f"`simulation.method` must be one of {', '.join(METHODS)}, got {short(self.method)}")
        if self.dt is not None:
            set_(self, "dt", _positive("simulation.dt", self.dt))
        if self.method == "rk4" and self.dt is None:
            raise ScenarioError("`simulation.dt` is required with method = \"rk4\", got none")
        rtol, atol = check_tolerances(self.rtol, self.atol, "simulation.")
        set_(self, "rtol", rtol)
        set_(self, "atol", atol)
        if self.stall_speed is not None:
            set_(self, "stall_speed", _positive("simulation.stall_speed", self.stall_speed))
        if not isinstance(self.stop_on_stall, bool):
            raise ScenarioError(f"`simulation.stop_on_stall` must be true or false, got {short(self.stop_on_stall)}")


@dataclass(frozen=True)
class Scenario(OneArm):
    """A whole scenario: arm, landmarks in visiting order, target, controller, simulation.

    Built from a file by [`load_scenario`][armnav.scenario.loading.load_scenario] or from tables by
    [`from_dict`][armnav.scenario.loading.from_dict]; checked as a whole when built: list lengths
    against the arm, every centre within reach, obstacles clear of the arm and of the centres,
    and Def. 3's ordering (an error with rule ``paper``, an
    [`OrderingWarning`][armnav.support.errors.OrderingWarning] with ``reach``).

    Parameters
    ----------
    arm : Arm
        The arm and its initial pose.
    landmarks : tuple of Landmark
        The landmarks, in visiting order (may be empty).
    target : Landmark
        The target disk (landmark h+1).
    control : Control
        The controller's parameters and switching rule.
    simulation : Simulation
        How to integrate and for how long.
    obstacles : tuple of Obstacle, default ()
        Disks every link keeps clear of (beyond the paper).
    tables : dict, default {}
        The file's tables for other commands (``physics``, ``sweep``, ``tune``), as read:
        checked by [`from_dict`][armnav.scenario.loading.from_dict] with their own readers, carried by
        :meth:`replace` and written back by :meth:`to_toml`, so that a scenario armnav writes
        (``planned.toml``, ``best.toml``, the viewer's download) keeps them. Not compared: two
        scenarios that run the same are equal whatever other commands would read.
    polygons : tuple of Polygon, default ()
        Convex polygons every link keeps clear of (MATH.md section 12; the file's
        ``[[obstacles]]`` tables with ``polygon``).
    walls : tuple of Wall, default ()
        Wall segments every link keeps clear of (``[[obstacles]]`` tables with ``segment``).
    workspace : Workspace, optional
        The box every joint stays inside (``[workspace]``); none by default.

    Raises
    ------
    ScenarioError
        A part that does not fit the others (see above), naming the field and the value.

    Examples
    --------
    >>> import armnav
    >>> sc = armnav.paper_example()
    >>> sc.arm.n, len(sc.landmarks)
    (6, 4)
    >>> from dataclasses import replace
    >>> faster = sc.replace(control=replace(sc.control, gain=0.1))
    >>> faster.control.gain
    0.1
    >>> armnav.from_dict(faster.to_dict()) == faster
    True
    """

    arm: Arm
    landmarks: tuple[Landmark, ...]
    target: Landmark
    control: Control
    simulation: Simulation
    obstacles: tuple[Obstacle, ...] = ()
    tables: dict = field(default_factory=dict, hash=False, compare=False)
    polygons: tuple[Polygon, ...] = ()
    walls: tuple[Wall, ...] = ()
    workspace: Workspace | None = None

    def __post_init__(self):
        object.__setattr__(self, "landmarks", tuple(self.landmarks))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "polygons", tuple(self.polygons))
        object.__setattr__(self, "walls", tuple(self.walls))
        for name, kind in (("polygons", Polygon), ("walls", Wall)):
            for k, ob in enumerate(getattr(self, name)):
                if not isinstance(ob, kind):
                    raise ScenarioError(f"`{name}[{k}]` must be an armnav.{kind.__name__}, got {short(ob)}")
        if self.workspace is not None and not isinstance(self.workspace, Workspace):
            raise ScenarioError(f"`workspace` must be an armnav.Workspace or None, got {short(self.workspace)}")
        if not isinstance(self.tables, dict) or set(self.tables) - set(EXTRA_TABLES):
            raise ScenarioError(f"`tables` must be a table of some of {', '.join(EXTRA_TABLES)}, got "
                                f"{short(self.tables)}")
        object.__setattr__(self, "tables", _plain(self.tables))   # a copy, as TOML reads it back
        if self.target.auto:
            raise ScenarioError("`target.auto` must be false: only landmarks can be inserted by `armnav plan`")
        n = self.arm.n
        pr = self.arm.prismatic
        n_margins = n + 1 + sum(1 for i in pr if i > 0)   # terms.joint_limits.count
        kind = f"{n}-link arm" + (f" with {len(pr)} prismatic joint{'s' if len(pr) > 1 else ''}" if pr else "")
        if self.control.max_length_speed is not None and not pr:   # a limit on nothing is a mistake, not a no-op
            raise ScenarioError(f"`control.max_length_speed` = {self.control.max_length_speed!r} limits prismatic "
                                f"joints, and this {kind} has none (`arm.joint_types`): remove it, or limit the "
                                f"revolute joints with `control.max_joint_speed`")
        for name, size in (("gain", n), ("tau", n_margins), ("max_joint_speed", n)):
            v = getattr(self.control, name)
            if isinstance(v, tuple) and len(v) != size:
                raise ScenarioError(f"`control.{name}` must have {size} entries for a {kind}, "
                                    f"got {len(v)}: {short(list(v))}")
        self.control.require_limits([i in pr for i in range(n)])
        if pr:   # the links at their longest bound the reach; the dead zone is not checked
            inner, outer = 0.0, reach(self.arm.max_lengths())[1]
        else:
            inner, outer = reach(self.arm.lengths)
        for label, d in self._disks():
            dist = math.dist(d.center, self.arm.base)
            if dist > outer:
                raise ScenarioError(f"`{label}.center` = {short(list(d.center))} is out of reach: {dist:.6g} "
                                    f"from the base, farther than the arm's length {outer:.6g}")
            if dist < inner:
                raise ScenarioError(f"`{label}.center` = {short(list(d.center))} is out of reach: {dist:.6g} "
                                    f"from the base, inside the dead zone of radius {inner:.6g}")
        self._check_obstacles()
        self._check_geometry()
        bad = self.ordering_violation()
        if bad is not None:
            if self.control.switching == "paper":
                raise ScenarioError(f"`landmarks` break Def. 3's ordering, which rule \"paper\" needs: {bad}")
            if not any(lm.auto for lm in self.landmarks):  # `armnav plan` breaks it on purpose
                warnings.warn(f"landmarks break Def. 3's ordering (rule \"reach\" does not need it): {bad}",
                              OrderingWarning, stacklevel=3)

    def _check_obstacles(self):
        """No obstacle may touch a link at the start, nor cover a landmark's or the target's centre."""
        if not self.obstacles:
            return
        pts = self.arm.chain.positions(self.arm.initial_state)
        centers = np.array([ob.center for ob in self.obstacles]).reshape(-1, 2)
        d = distances(pts, centers)                               # (n, m)
        for k, ob in enumerate(self.obstacles):
            label = f"obstacles[{k}]"
            reach_k = ob.radius + ob.safety
            i = int(np.argmin(d[:, k]))
            if not d[i, k] > reach_k:
                extra = f" + safety {ob.safety:g}" if ob.safety else ""
                raise ScenarioError(f"`{label}` (centre {short(list(ob.center))}, radius {ob.radius:g}{extra}) "
                                    f"overlaps link {i + 1} of the arm at the start: the link is "
                                    f"{d[i, k]:.6g} from its centre")
            # where it stays for good: a fixed obstacle's centre, a path's last point (one
            # with a velocity moves on: it blocks a centre for a while only)
            if ob.velocity is not None and ob.moving:
                continue
            rest = ob.path[-1][1:] if ob.path is not None else ob.center
            for where, disk in self._disks():
                if math.dist(disk.center, rest) <= reach_k:
                    at = f"ends its path at {short(list(rest))}" if ob.moving else f"centre {short(list(rest))}"
                    raise ScenarioError(f"`{label}` ({at}, radius {reach_k:g}) "
                                        f"covers the centre of `{where}` {short(list(disk.center))}, "
                                        f"which the arm then can never approach")

    def _check_geometry(self):
        """No polygon or wall may touch a link at the start (as its barriers count it: the base
        may sit on a wall), nor a polygon cover a landmark's or the target's centre; every joint
        P_1..P_n starts strictly inside the workspace box, the base inside or on its edge, and
        every centre inside it (MATH.md section 12)."""
        from ..core.clearance import box_clearances, inside_convex, shape_clearances
        if not (self.polygons or self.walls or self.workspace is not None):
            return
        pts = self.arm.chain.positions(self.arm.initial_state)
        for ob, key in [(p, "polygon") for p in self.polygons] + [(w, "segment") for w in self.walls]:
            with np.errstate(all="ignore"):
                d = shape_clearances(pts, ob.vertices)
            if not np.all(np.isfinite(d * d)):   # its barriers' W = d^2 / 2 would overflow
                top = float(np.max(np.abs(np.asarray(ob.vertices, float))))
                raise ScenarioError(f"`{ob.name}.{key}` = {short(_plain(ob.vertices))} overflows float64: its squared "
                                    f"distance to the arm is not finite (coordinates up to {top:.3g}); move the "
                                    f"origin near the arm or use larger units")
            i = int(np.argmin(d))
            if not d[i] > ob.safety:
                extra = f", not more than its safety {ob.safety:g}" if ob.safety else ""
                raise ScenarioError(f"`{ob.name}.{key}` = {short(_plain(ob.vertices))} touches link {i + 1} of the "
                                    f"arm at the start: the link is {d[i]:.6g} from it{extra}")
            if key == "polygon":
                for where, disk in self._disks():
                    if inside_convex(disk.center, ob.vertices):
                        raise ScenarioError(f"`{ob.name}.polygon` = {short(_plain(ob.vertices))} covers the centre "
                                            f"of `{where}` {short(list(disk.center))}, which the arm then can "
                                            f"never approach")
        if self.workspace is not None:
            (x0, x1), (y0, y1) = bounds = self.workspace.bounds
            value = short(_plain(bounds))
            bx, by = self.arm.base
            if not (x0 <= bx <= x1 and y0 <= by <= y1):
                raise ScenarioError(f"`workspace.bounds` = {value} leaves out the arm's base "
                                    f"{short(list(self.arm.base))}")
            d = box_clearances(pts, bounds)
            i = int(np.argmin(d))
            if not d[i] > 0:
                what = "the end effector" if i == self.arm.n - 1 else f"joint {i + 2}"
                raise ScenarioError(f"`workspace.bounds` = {value}: {what} (P_{i + 1}) starts at "
                                    f"{short(pts[i + 1].tolist())}, not strictly inside the box")
            for where, disk in self._disks():
                cx, cy = disk.center
                if not (x0 < cx < x1 and y0 < cy < y1):
                    raise ScenarioError(f"`workspace.bounds` = {value} leaves out the centre of `{where}` "
                                        f"{short(list(disk.center))}")

    @property
    def user_landmarks(self) -> tuple[Landmark, ...]:
        """The landmarks the user gave (not those ``armnav plan`` inserted), in order."""
        return tuple(lm for lm in self.landmarks if not lm.auto)

    def _disks(self):
        """(label, disk) of every landmark (LM1.., a1..) and the target, as messages name them."""
        yield from zip(landmark_names([lm.auto for lm in self.landmarks]), self.landmarks)
        yield "target", self.target

    def start_point(self) -> tuple[float, float]:
        """X_0, the end effector at t = 0 (eq. 1).

        Returns
        -------
        tuple of float
            (x, y).
        """
        x, y = self.arm.chain.positions(self.arm.initial_state)[-1]
        return float(x), float(y)

    def deltas(self) -> list[float]:
        """delta_p = abs(X_0 - c_p) for p = 1..h+1 (Def. 3, eq. 5).

        Returns
        -------
        list of float
            One distance per landmark, then the target's.
        """
        x0 = self.start_point()
        return [math.dist(x0, d.center) for _, d in self._disks()]

    def ordering_violation(self) -> str | None:
        """Where the landmarks break Def. 3's ordering delta_1 < ... < delta_{h+1}, if they do.

        Returns
        -------
        str or None
            None when the ordering holds; else a sentence saying where it breaks.
        """
        d = self.deltas()
        for p in range(1, len(d)):
            if not d[p - 1] < d[p]:
                who = "the target" if p == len(d) - 1 else f"landmark {p + 1}"
                return (f"delta_{p} = {d[p - 1]:.6g} (landmark {p}) is not less than "
                        f"delta_{p + 1} = {d[p]:.6g} ({who})")
        return None

    def replace(self, **changes) -> "Scenario":
        """A copy with some parts replaced, validated again.

        The ordering warning is not repeated when the parts it depends on (arm, landmarks,
        target) are unchanged: it was given when this scenario was built.

        Parameters
        ----------
        **changes
            New values of fields: ``arm``, ``landmarks``, ``target``, ``control``,
            ``simulation``, ``obstacles``, ``tables``.

        Returns
        -------
        Scenario
            The new scenario.
        """
        if {"arm", "landmarks", "target"} & changes.keys():
            return replace(self, **changes)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OrderingWarning)
            return replace(self, **changes)

    def to_dict(self) -> dict:
        """The scenario as the nested tables of its TOML file.

        Returns
        -------
        dict
            What [`from_dict`][armnav.scenario.loading.from_dict] takes back (optional fields that are
            unset are left out).
        """
        def table(obj, skip=()):
            out = {}
            for f in fields(obj):
                v = getattr(obj, f.name)
                if f.name in skip or v is None:
                    continue
                out[f.name] = _plain(v) if isinstance(v, tuple) else v
            return out
        out = {
            "arm": table(self.arm),
            "landmarks": [table(lm, skip=("name",) if lm.auto else ("name", "auto")) for lm in self.landmarks],
            "target": table(self.target, skip=("name", "auto")),
            "control": table(self.control),
            "simulation": table(self.simulation),
        }
        out["arm"] = {k: v for k, v in out["arm"].items()   # defaults left out: the paper's file is unchanged
                      if not (k == "self_collision" and v is False) and not (k == "link_radius" and v == 0.0)}
        obstacles = ([table(ob, skip=("name",)) for ob in self.obstacles]
                     + [{"polygon": _plain(p.vertices), "beta": p.beta, "safety": p.safety} for p in self.polygons]
                     + [{"segment": _plain(w.segment), "beta": w.beta, "safety": w.safety} for w in self.walls])
        if obstacles:
            out["obstacles"] = obstacles
        if self.workspace is not None:
            out["workspace"] = {"bounds": _plain(self.workspace.bounds), "beta": self.workspace.beta}
        import copy
        out.update(copy.deepcopy(self.tables))
        return out

    def to_toml(self) -> str:
        """The scenario as a TOML file that [`load_scenario`][armnav.scenario.loading.load_scenario] reads back unchanged.

        Every table of [`to_dict`][armnav.scenario.schema.Scenario.to_dict] is written, whatever its
        keys (``[physics]``, ``[sweep]``, ``[tune]`` included).

        Returns
        -------
        str
            The file's text (angles in radians, full precision).
        """
        return toml_text(self.to_dict())


EXTRA_TABLES = ("physics", "sweep", "tune")   # read by physics/spec.py, sampling.py, tune.py


def _plain(value):
    """A copy of nested tables as ``tomllib`` returns them: tuples as lists, NumPy scalars as
    Python numbers (so that a scenario equals what its TOML reads back)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
