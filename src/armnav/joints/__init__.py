"""The joint types: one module each, listed once in :data:`BUILTIN` (MATH.md section 10).

A joint type says what its state q_i does to its link: ``link(q, f) -> (relative angle,
length)``, f the joint's fixed parameter. The map is affine in q with the constant rates
``ANGLE_RATE`` = d angle/dq and ``LENGTH_RATE`` = d length/dq, one of them 0 (a planar joint
turns its link or slides it: revolute-like or prismatic-like). From these the chain
(:mod:`armnav.core.chain`, compiled :mod:`armnav.terms.chain_rule`) derives everything else, once, for
every type: the joint positions P(q), the columns dP_k/dq_j = ANGLE_RATE rot90(P_k - P_{j-1})
+ LENGTH_RATE u_j, and their second derivatives.

How to add a joint type
-----------------------
Write one module (see :mod:`.revolute`, :mod:`.prismatic`) with

- ``NAME`` (the scenario's ``[arm] joint_types`` entry), ``SYMBOL`` (its state's column name:
  ``phi_3``, ``l_3``), ``KIND``: ``"angle"`` (its initial state is the ``initial_angles``
  entry, its fixed parameter the ``lengths`` one; its speed limit ``max_joint_speed``) or
  ``"length"`` (the other way round; ``length_limits``, ``max_length_speed``), ``UNIT``,
  ``SPEED_UNIT``, ``URDF`` and ``MJCF`` (what those formats call it; None: not exportable);
- ``ANGLE_RATE``, ``LENGTH_RATE`` and ``link(q, f)``, plain arithmetic (compiled with numba for
  the integrators, called with NumPy arrays by the NumPy chain);
- ``limits(lim) -> (rows, names)``: its margins S as rows ``(form, a, b)`` of
  :mod:`armnav.terms.joint_limits` (``"low_abs"``: q - a, b - |q|; ``"abs"``: b - |q|;
  ``"box"``: q - a, b - q) and their formulas; ``box(lim) -> (lo, hi)``: its state's closed
  range. ``lim`` is a :class:`Limits` (the joint's number and its scenario limits);

then add one line to :data:`BUILTIN`. Without touching the package, :func:`register` adds a
module at run time: the compiled modules are then built afresh for the longer list
(:func:`armnav.integrators.kernels.build`), see ``tests/test_joint_seam.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Callable

from . import prismatic, revolute

KINDS = ("angle", "length")


@dataclass(frozen=True, eq=False)
class JointType:
    """One registered joint type (its module's names; :data:`BUILTIN`, :func:`register`)."""

    name: str
    code: int
    symbol: str
    kind: str
    unit: str
    speed_unit: str
    urdf: str | None
    mjcf: str | None
    angle_rate: float
    length_rate: float
    link: Callable
    limits: Callable
    box: Callable
    module: object

    @classmethod
    def from_module(cls, mod, code: int) -> "JointType":
        need = ("NAME", "SYMBOL", "KIND", "UNIT", "SPEED_UNIT", "ANGLE_RATE", "LENGTH_RATE", "link", "limits", "box")
        missing = [k for k in need if not hasattr(mod, k)]
        name = getattr(mod, "NAME", getattr(mod, "__name__", "?"))
        if missing:
            raise ValueError(f"joint type {name!r} lacks {', '.join(missing)}")
        if mod.KIND not in KINDS:
            raise ValueError(f"joint type {name!r}: KIND must be one of {KINDS}, got {mod.KIND!r}")
        ra, rl = float(mod.ANGLE_RATE), float(mod.LENGTH_RATE)
        if (ra != 0.0) == (rl != 0.0):
            raise ValueError(f"joint type {name!r} must turn its link or slide it: exactly one of ANGLE_RATE, "
                             f"LENGTH_RATE non-zero, got {ra}, {rl}")
        return cls(str(mod.NAME), code, str(mod.SYMBOL), mod.KIND, str(mod.UNIT), str(mod.SPEED_UNIT),
                   getattr(mod, "URDF", None), getattr(mod, "MJCF", None), ra, rl, mod.link, mod.limits,
                   mod.box, mod)


@dataclass(frozen=True)
class Limits:
    """What a joint type's ``limits``/``box`` read: the joint's number (1-based), the arm's
    theta, this joint's phimax (joint >= 2), its [l_min, l_max] (a length joint) and its
    [min, max] of ``[arm] angle_limits`` (an angle joint of an arm that gives them: then theta
    and phimax are unused, MATH.md section 12)."""

    joint: int
    theta: float | None
    phimax: float | None
    length: tuple[float, float] | None
    angle: tuple[float, float] | None = None


# the package's joint types, in code order (code 0 is the revolute joint: the all-revolute
# fast path of the compiled chain)
BUILTIN: tuple[JointType, ...] = tuple(JointType.from_module(m, k) for k, m in enumerate((
    revolute,
    prismatic,
)))
MAX_TYPES = 8   # slots in terms.chain (raise it there too)

_registry: list[JointType] = list(BUILTIN)
BY_NAME: dict[str, JointType] = {t.name: t for t in BUILTIN}


def registered() -> tuple[JointType, ...]:
    """Every joint type, in code order: :data:`BUILTIN`, then those of :func:`register`."""
    return tuple(_registry)


def register(module: ModuleType | object) -> JointType:
    """Add a joint type (a module, or any object with its names) at run time; it gets the next
    code. Returns its :class:`JointType`."""
    name = getattr(module, "NAME", None)
    if name in BY_NAME:
        raise ValueError(f"a joint type named {name!r} is registered already")
    if len(_registry) >= MAX_TYPES:
        raise ValueError(f"at most {MAX_TYPES} joint types")
    jt = JointType.from_module(module, len(_registry))
    _registry.append(jt)
    BY_NAME[jt.name] = jt
    return jt


def unregister(name: str) -> None:
    """Remove the last type added by :func:`register` (codes stay dense; built-ins stay)."""
    if not _registry or _registry[-1].name != name or len(_registry) <= len(BUILTIN):
        raise ValueError(f"only the last registered joint type can be removed, not {name!r}")
    del BY_NAME[_registry.pop().name]


def needed(codes) -> tuple[JointType, ...]:
    """The joint types the compiled modules must know for these codes: :data:`BUILTIN` when
    it has them all (the package's disk-cached modules), else every registered type."""
    top = max((int(c) for c in codes), default=0)
    return BUILTIN if top < len(BUILTIN) else registered()


def of_arm(arm) -> list[JointType]:
    """Each joint's type, of a scenario's ``Arm`` (type names) or a ``Model`` (codes)."""
    types = arm.types
    if len(types) and isinstance(types[0], str):
        return [BY_NAME[t] for t in types]
    reg = registered()
    return [reg[int(c)] for c in types]


def limits_of(arm, i: int) -> Limits:
    """Joint i's (0-based) :class:`Limits`, of a scenario's ``Arm`` or a ``Model``."""
    return all_limits(arm)[i]


def all_limits(arm) -> list[Limits]:
    """Every joint's :class:`Limits`, in chain order, of a scenario's ``Arm`` or a ``Model``."""
    n = len(arm.types)
    ranges = getattr(arm, "angle_limits", None)   # one [min, max] per angle joint, in order (or None)
    angles = iter(() if ranges is None else ranges)
    if hasattr(arm, "link1_limit"):   # a scenario's Arm: one [min, max] per length joint, in order
        theta = None if arm.link1_limit is None else float(arm.link1_limit)
        jm = arm.joint_max
        lengths = iter(arm.length_limits or ())
        out = []
        for i, t in enumerate(of_arm(arm)):
            phimax = None if i == 0 or jm is None else float(jm[i - 1] if isinstance(jm, (tuple, list)) else jm)
            length = tuple(map(float, next(lengths))) if t.kind == "length" and arm.length_limits else None
            angle = tuple(map(float, next(angles))) if t.kind == "angle" and ranges is not None else None
            out.append(Limits(i + 1, theta, phimax, length, angle))
        return out
    ll = arm.length_limits
    kinds = [t.kind for t in of_arm(arm)]
    return [Limits(i + 1, float(arm.theta), None if i == 0 else float(arm.joint_max[i - 1]),
                   None if ll is None or not (ll[i][0] == ll[i][0]) else (float(ll[i][0]), float(ll[i][1])),
                   tuple(map(float, next(angles))) if kinds[i] == "angle" and ranges is not None else None)
            for i in range(n)]
