"""The chain: joint types, what each joint's state is, and forward kinematics (NumPy).

MATH.md section 10. Joint i is **revolute** (its state q_i is the relative angle phi_i, its
length l_i fixed) or **prismatic** (its state is the length l_i, its relative angle phi_i
fixed: a telescoping link). Either way eq. (1) holds with the link's angle and length:

    Phi_i = phi_1 + ... + phi_i,   P_i = P_{i-1} + l_i (cos Phi_i, sin Phi_i),   X = P_n.

A :class:`Chain` holds the base, the type codes and the fixed parameter of every joint (the
length of a revolute one, the angle of a prismatic one); :meth:`Chain.positions` is the one
NumPy forward kinematics (``armnav.kinematics`` calls it). The compiled twin, with the
derivatives dP_k/dq_j and the one chain rule of every task-space term, is
:mod:`armnav.terms.chain`; both use the codes of :data:`JOINT_TYPES`.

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


@dataclass(frozen=True)
class JointType:
    """One row of :data:`JOINT_TYPES`: its scenario name, compiled code, the symbol of its state
    (for column names: ``phi_3``, ``l_3``) and the unit of its state and of its speed."""

    name: str
    code: int
    symbol: str
    unit: str
    speed_unit: str


REVOLUTE, PRISMATIC = 0, 1
JOINT_TYPES: tuple[JointType, ...] = (
    JointType("revolute", REVOLUTE, "phi", "rad", "rad per unit time"),
    JointType("prismatic", PRISMATIC, "l", "length", "length per unit time"),
)
BY_NAME = {t.name: t for t in JOINT_TYPES}


def state_names(types) -> list[str]:
    """The name of each joint's state, in chain order: ``phi_i`` or ``l_i``."""
    return [f"{JOINT_TYPES[int(c)].symbol}_{i + 1}" for i, c in enumerate(types)]


@dataclass(frozen=True, eq=False)
class Chain:
    """The arm as a chain: base (2,), type codes (n,) and fixed parameters (n,): the length
    of a revolute joint's link, the relative angle of a prismatic one."""

    base: np.ndarray
    types: np.ndarray
    fixed: np.ndarray
    all_revolute: bool = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "base", np.asarray(self.base, float))
        object.__setattr__(self, "types", np.asarray(self.types, np.int64))
        object.__setattr__(self, "fixed", np.asarray(self.fixed, float))
        object.__setattr__(self, "all_revolute", not bool(np.any(self.types != REVOLUTE)))

    @classmethod
    def revolute(cls, base, lengths) -> "Chain":
        lengths = np.asarray(lengths, float)
        return cls(base, np.zeros(lengths.shape[-1], np.int64), lengths)

    @property
    def n(self) -> int:
        return int(self.types.shape[0])

    @property
    def prismatic(self) -> np.ndarray:
        """(n,) bool: which joints are prismatic."""
        return self.types == PRISMATIC

    def angles_lengths(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Every link's relative angle and length at the states q (..., n) -> (..., n) each (an
        all-revolute chain's lengths: (n,), broadcasting)."""
        q = np.asarray(q, float)
        if self.all_revolute:
            return q, self.fixed   # (n,): broadcasts against q
        pr = self.prismatic
        return np.where(pr, self.fixed, q), np.where(pr, q, self.fixed)

    def positions(self, q) -> np.ndarray:
        """Joint positions P_0 = base, ..., P_n = X (eq. 1). q (..., n) -> (..., n+1, 2)."""
        phi, length = self.angles_lengths(q)
        big = np.cumsum(phi, axis=-1)
        steps = np.stack([length * np.cos(big), length * np.sin(big)], axis=-1)
        out = np.empty(phi.shape[:-1] + (phi.shape[-1] + 1, 2))
        out[..., 0, :] = self.base
        out[..., 1:, :] = self.base + np.cumsum(steps, axis=-2)
        return out

    def columns(self, points, q) -> np.ndarray:
        """The end effector's Jacobian columns dX/dq_i at the joint positions (n+1, 2) of the
        states q (n,): rot90(X - P_{i-1}) for a revolute joint (eq. 2), the link's unit vector
        u_i for a prismatic one (MATH.md section 10). -> (n, 2); batched: (..., n+1, 2), (..., n)
        -> (..., n, 2)."""
        points = np.asarray(points, float)
        rel = points[..., -1:, :] - points[..., :-1, :]
        out = np.stack([-rel[..., 1], rel[..., 0]], axis=-1)
        if not self.all_revolute:
            pr = self.prismatic
            link = points[..., 1:, :] - points[..., :-1, :]
            out[..., pr, :] = link[..., pr, :] / np.asarray(q, float)[..., pr, None]
        return out


def require_revolute(scenario, feature: str) -> None:
    """Refuse, before any work, a scenario with prismatic joints for a feature that does not
    implement them yet (one line naming the field, the joints and the feature), instead of
    treating the joints as revolute."""
    pr = scenario.arm.prismatic
    if pr:
        from .errors import ScenarioError
        joints = ", ".join(str(i + 1) for i in pr)
        raise ScenarioError(f"`arm.joint_types`: {feature} does not support prismatic joints yet (joint"
                            f"{'s' if len(pr) > 1 else ''} {joints}); `armnav run` and armnav.simulate do")
