"""Families of scenarios built from the paper's example, for scaling and batch studies."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..support import checks
from .schema import Arm, joint_box
from .examples import paper_example


def long_arm(n: int, **simulation):
    """The paper's example with n links of 25.2/n each (same landmarks, target, parameters).

    For scaling studies: the total length stays 25.2. ``long_arm(6)`` is the paper's arm.

    Parameters
    ----------
    n : int
        The number of links. Constraint: >= 2.
    **simulation
        Fields of [`Simulation`][armnav.scenario.schema.Simulation] to set (e.g. ``t_final=50``).

    Returns
    -------
    Scenario
        Initial angles pi/2, -5pi/6, then alternating +7pi/9, -7pi/9.

    Raises
    ------
    ValueError
        ``n`` is not an integer >= 2.

    Examples
    --------
    >>> import armnav
    >>> sc = armnav.long_arm(100, t_final=10.0)
    >>> sc.arm.n, round(sum(sc.arm.lengths), 9)
    (100, 25.2)
    >>> armnav.long_arm(6) == armnav.paper_example()
    True
    """
    checks.integer("n", n, 2)
    base = paper_example(**simulation)
    angles = [math.pi / 2, -5 * math.pi / 6] + [(7 if i % 2 == 0 else -7) * math.pi / 9 for i in range(n - 2)]
    arm = Arm(base=base.arm.base, lengths=(25.2 / n,) * n, initial_angles=tuple(angles),
              link1_limit=base.arm.link1_limit, joint_max=base.arm.joint_max)
    return base.replace(arm=arm)


def paper_like(rng: np.random.Generator, count: int, spread: float = 0.2, **simulation):
    """``count`` copies of the paper's example (rule ``reach``) with random valid initial angles.

    Each angle is the paper's plus a uniform offset in [-spread, spread], kept 0.05 inside D.
    (Poses drawn uniformly over all of D often slide along a kink phi_i = 0 of |phi_i| in
    S_k, where any step-size controlled integrator crawls; see benchmarks/README.md.)
    """
    import warnings

    from ..support.errors import OrderingWarning
    base = paper_example(**simulation)
    arm = base.arm
    box = joint_box(arm)
    lo, hi = box[:, 0] + 0.05, box[:, 1] - 0.05
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)  # random starts need not follow Def. 3
        for _ in range(count):
            phi = np.clip(np.array(arm.initial_angles) + rng.uniform(-spread, spread, arm.n), lo, hi)
            out.append(base.replace(arm=replace(arm, initial_angles=tuple(map(float, phi)))))
    return out
