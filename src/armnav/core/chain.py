"""The chain: joint types, what each joint's state is, and forward kinematics (NumPy).

MATH.md section 10. Joint i is **revolute** (its state q_i is the relative angle phi_i, its
length l_i fixed) or **prismatic** (its state is the length l_i, its relative angle phi_i
fixed: a telescoping link). Either way eq. (1) holds with the link's angle and length:

    Phi_i = phi_1 + ... + phi_i,   P_i = P_{i-1} + l_i (cos Phi_i, sin Phi_i),   X = P_n.

A :class:`Chain` holds the base, the type codes and the fixed parameter of every joint (the
length of a revolute one, the angle of a prismatic one); :meth:`Chain.positions` is the one
NumPy forward kinematics (``armnav.core.kinematics`` calls it). The compiled twin, with the
derivatives dP_k/dq_j and the one chain rule of every task-space term, is
:mod:`armnav.terms.chain_rule`; both take each joint type's ``link`` and rates from its module
(:mod:`armnav.joints`), by its code.

Examples
--------
>>> import numpy as np
>>> c = Chain(base=(0.0, 0.0), types=(REVOLUTE, PRISMATIC), fixed=(1.0, 0.0))
>>> c.positions(np.array([np.pi / 2, 2.0]))[-1].round(12)   # joint 2 telescopes to 2.0
array([0., 3.])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..joints import BUILTIN, BY_NAME, JointType, registered  # noqa: F401  (BY_NAME: the names' table)


# the codes of the built-in joint types (armnav.joints.BUILTIN); BY_NAME holds every registered one
REVOLUTE, PRISMATIC = 0, 1
MANY_POSES = 64   # from this many poses Chain.positions sums joint by joint (the same bits, faster)
BUILTIN_NAMES = tuple(t.name for t in BUILTIN)
assert BUILTIN[REVOLUTE].name == "revolute" and BUILTIN[PRISMATIC].name == "prismatic"


def joint_types() -> tuple[JointType, ...]:
    """Every registered joint type, in code order (:func:`armnav.joints.registered`)."""
    return registered()


def state_names(types) -> list[str]:
    """The name of each joint's state, in chain order: ``phi_i`` or ``l_i`` (the type's symbol)."""
    reg = registered()
    return [f"{reg[int(c)].symbol}_{i + 1}" for i, c in enumerate(types)]


@dataclass(frozen=True, eq=False)
class Chain:
    """The arm as a chain: base (2,), type codes (n,) and fixed parameters (n,): the length
    of a revolute joint's link, the relative angle of a prismatic one."""

    base: np.ndarray
    types: np.ndarray
    fixed: np.ndarray
    all_revolute: bool = field(init=False)
    kinds: tuple = field(init=False, repr=False)   # each joint's armnav.joints.JointType

    def __post_init__(self):
        object.__setattr__(self, "base", np.asarray(self.base, float))
        object.__setattr__(self, "types", np.asarray(self.types, np.int64))
        object.__setattr__(self, "fixed", np.asarray(self.fixed, float))
        object.__setattr__(self, "all_revolute", not bool(np.any(self.types != REVOLUTE)))
        reg = registered()
        object.__setattr__(self, "kinds", tuple(reg[int(c)] for c in self.types))

    @classmethod
    def revolute(cls, base, lengths) -> "Chain":
        lengths = np.asarray(lengths, float)
        return cls(base, np.zeros(lengths.shape[-1], np.int64), lengths)

    @property
    def n(self) -> int:
        return int(self.types.shape[0])

    @property
    def prismatic(self) -> np.ndarray:
        """(n,) bool: which joints' states are lengths (prismatic; a type of KIND "length")."""
        return np.array([t.kind == "length" for t in self.kinds], bool)

    def rates(self) -> tuple[np.ndarray, np.ndarray]:
        """(n,) each joint's d angle/dq and d length/dq (its type's rates)."""
        kinds = self.kinds
        return np.array([t.angle_rate for t in kinds]), np.array([t.length_rate for t in kinds])

    def angles_lengths(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Every link's relative angle and length at the states q (..., n) -> (..., n) each (an
        all-revolute chain's lengths: (n,), broadcasting): each joint type's ``link``."""
        q = np.asarray(q, float)
        if self.all_revolute:
            return q, self.fixed   # (n,): broadcasts against q
        phi = np.empty(np.broadcast_shapes(q.shape, self.fixed.shape))
        length = np.empty_like(phi)
        for t in set(self.kinds):
            sel = self.types == t.code
            a, ln = t.link(q[..., sel], self.fixed[sel])
            phi[..., sel], length[..., sel] = a, ln
        return phi, length

    def positions(self, q) -> np.ndarray:
        """Joint positions P_0 = base, ..., P_n = X (eq. 1). q (..., n) -> (..., n+1, 2)."""
        phi, length = self.angles_lengths(q)
        if phi.ndim > 1 and phi.size >= MANY_POSES * phi.shape[-1]:
            return self._positions_many(phi, length)
        big = np.cumsum(phi, axis=-1)
        steps = np.stack([length * np.cos(big), length * np.sin(big)], axis=-1)
        out = np.empty(phi.shape[:-1] + (phi.shape[-1] + 1, 2))
        out[..., 0, :] = self.base
        out[..., 1:, :] = self.base + np.cumsum(steps, axis=-2)
        return out

    def _positions_many(self, phi, length) -> np.ndarray:
        """:meth:`positions` of many poses, the same bits: np.cumsum's running sums
        (``add.accumulate``, sequential) taken one joint at a time over every pose, which is
        faster than NumPy's along a short inner axis (a run's samples: a third of the time)."""
        n = phi.shape[-1]
        big = np.empty(phi.shape)
        acc = big[..., 0] = phi[..., 0]
        for j in range(1, n):
            acc = big[..., j] = acc + phi[..., j]
        cx, cy = length * np.cos(big), length * np.sin(big)
        out = np.empty(phi.shape[:-1] + (n + 1, 2))
        out[..., 0, :] = self.base
        sx, sy = cx[..., 0], cy[..., 0]
        for j in range(n):   # base + the running sum of the steps, as base + np.cumsum(steps)
            if j:
                sx, sy = sx + cx[..., j], sy + cy[..., j]
            out[..., j + 1, 0] = self.base[0] + sx
            out[..., j + 1, 1] = self.base[1] + sy
        return out

    def point_columns(self, points, link: int, point) -> np.ndarray:
        """dQ/dq_j (n, 2) of a point Q held fixed on link ``link`` (0-based: the segment
        [P_link, P_link+1]; its fraction s along the link kept, Danskin's closest point): the
        columns of :meth:`columns` about Q for the joints before it, s u_link for the link's own
        prismatic joint (it stretches the segment under Q), zero beyond."""
        points = np.asarray(points, float)
        q = np.asarray(point, float)
        ra, rl = self.rates()
        out = np.zeros((self.n, 2))
        k = link + 1
        rel = q - points[:k]
        out[:k] = ra[:k, None] * np.stack([-rel[:, 1], rel[:, 0]], axis=-1)
        seg = points[1:k + 1] - points[:k]
        ln = np.linalg.norm(seg, axis=-1, keepdims=True)
        frac = np.ones((k, 1))
        frac[-1] = min(1.0, float(np.linalg.norm(q - points[link]) / ln[-1, 0]))
        out[:k] += rl[:k, None] * frac * seg / ln
        return out

    def columns(self, points, q=None) -> np.ndarray:
        """The end effector's Jacobian columns dX/dq_i at the joint positions (n+1, 2) of the
        states q (n,; unused: the points tell the links' directions): a_i rot90(X - P_{i-1}) +
        b_i u_i with the joint type's rates: eq. (2)'s lever for a revolute joint, the link's
        unit vector u_i for a prismatic one (MATH.md section 10). -> (n, 2); batched:
        (..., n+1, 2) -> (..., n, 2)."""
        points = np.asarray(points, float)
        rel = points[..., -1:, :] - points[..., :-1, :]
        out = np.stack([-rel[..., 1], rel[..., 0]], axis=-1)
        if not self.all_revolute:
            ra, rl = self.rates()
            link = points[..., 1:, :] - points[..., :-1, :]
            u = link / np.linalg.norm(link, axis=-1, keepdims=True)
            out = ra[:, None] * out + rl[:, None] * u
        return out


def require_types(scenario, feature: str, names=("revolute",)) -> None:
    """Refuse, before any work, a scenario with a joint type that ``feature`` does not
    implement (one line naming the field, the joints and the feature), instead of treating its
    joints as another type's."""
    other = [(i, t) for i, t in enumerate(scenario.arm.types) if t not in names]
    if other:
        from ..support.errors import ScenarioError
        kinds = sorted({t for _, t in other})
        joints = ", ".join(str(i + 1) for i, _ in other)
        raise ScenarioError(f"`arm.joint_types`: {feature} does not support {' or '.join(kinds)} joints yet (joint"
                            f"{'s' if len(other) > 1 else ''} {joints}); `armnav run` and armnav.simulate do")


def require_revolute(scenario, feature: str) -> None:
    """:func:`require_types` with the revolute joint only."""
    require_types(scenario, feature, ("revolute",))
