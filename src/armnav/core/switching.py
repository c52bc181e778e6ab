"""Switching rules (MATH.md section 5): when the controller moves from L_p to L_{p+1}.

A rule gives, for a mode p <= h, a *gap* g(X) that is positive before the switch and
crosses zero, downwards, at the switch instant; the driver locates that crossing by
root-finding. Switching is forward only: p never decreases. In mode h+1 there is no switch.

- ``reach``: switch the first time X enters landmark p's disk: g = |X - c_p| - r_p.
- ``paper``: eq. (9) on the distance from the start, delta = |X - X_0|: the mode is p while
  delta < delta_p = |X_0 - c_p| (Def. 3), so g = delta_p - |X - X_0|.
"""

from __future__ import annotations

import numpy as np


def disk_gap(x, center, r, sign=1.0):
    """g = sign * (|X - c| - r): with sign 1, > 0 outside the disk and < 0 inside (entering it
    is a downward crossing); with sign -1, the paper rule's delta_p - |X - X_0|. The one
    definition of the gap to a disk: the rules, the integrators' events, the Controller and the
    reachability proofs call it. x (2,) -> float, or its coordinates as rows (2, k) -> (k,)."""
    d = np.hypot(x[0] - center[0], x[1] - center[1])
    return sign * (d - r) if isinstance(d, np.ndarray) else sign * (float(d) - r)


class ReachRule:
    name = "reach"

    def __init__(self, model, x0: np.ndarray):
        self.model = model

    def gap(self, p: int, x: np.ndarray) -> float:
        return disk_gap(x, self.model.centers[p - 1], float(self.model.radii[p - 1]))

    def describe(self, p: int, name: str) -> str:
        """What ends mode p; name is landmark p's label (LM1.., a1..)."""
        return f"entering landmark {name}"

    def disk(self, p: int) -> tuple[float, float, float, float]:
        """(cx, cy, r, sign) with gap = sign * (|X - c| - r)."""
        c = self.model.centers[p - 1]
        return float(c[0]), float(c[1]), float(self.model.radii[p - 1]), 1.0


class PaperRule:
    name = "paper"

    def __init__(self, model, x0: np.ndarray):
        self.model = model
        self.x0 = np.asarray(x0, float)
        self.deltas = np.hypot(*(model.centers - self.x0).T)  # delta_p, Def. 3 (eq. 5)

    def gap(self, p: int, x: np.ndarray) -> float:
        return disk_gap(x, self.x0, float(self.deltas[p - 1]), -1.0)

    def describe(self, p: int, name: str) -> str:
        return f"|X - X_0| reaching delta_{p} = {self.deltas[p - 1]:.6g}"

    def disk(self, p: int) -> tuple[float, float, float, float]:
        """(cx, cy, r, sign) with gap = sign * (|X - c| - r)."""
        return float(self.x0[0]), float(self.x0[1]), float(self.deltas[p - 1]), -1.0


RULES = {"reach": ReachRule, "paper": PaperRule}


def target_gap(model, x: np.ndarray) -> float:
    """Distance from X to the target disk (negative inside)."""
    return disk_gap(x, model.target, float(model.radii[-1]))


def target_disk(model) -> tuple[float, float, float, float]:
    """:func:`target_gap` as (cx, cy, r, sign) with gap = sign * (|X - c| - r)."""
    c = model.target
    return float(c[0]), float(c[1]), float(model.radii[-1]), 1.0
