"""The viewer's "add an arm": another arm in a scenario, placed by the loader's own checks.

The page sends its scenario (one arm or several); the answer is the tables of a scenario of
several arms (``[[arms]]``) with a copy of the last arm appended: its pose, gains, link radius,
landmarks and target moved together to a new base. A one-arm scenario becomes its arms[0] as
:meth:`ArmsScenario.to_dict` writes it (``[arm]``'s keys, ``control.gain`` as the arm's ``gain``,
its landmarks and target as ``[[arms.landmarks]]`` and ``[arms.target]``), so the file the page
downloads is what the loader reads back.

Where the base goes is searched as the page's "add an obstacle" searches: rings around the
last arm's base, at a few multiples of its reach, 24 directions each. A candidate counts only
if the whole scenario loads (:func:`armnav.loading.from_dict`: the arms apart at t = 0 by more
than r_a + r_b, the new arm clear of the obstacles, every centre in reach); of the nearest ring
with a candidate clear of the other arms and their goals by a tenth of its reach
(:func:`start_gap`), the clearest is taken.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from ..errors import ScenarioError

RINGS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0)   # the base's distance from the last arm's, in its reach
DIRECTIONS = 24
CLEAR = 0.1                               # of the reach: a start this clear is taken at once


def arms_tables(data: dict) -> dict:
    """The ``[[arms]]`` tables of the scenario ``data`` (one arm or several), checked by the loader."""
    from ..arms.scenario import ArmsScenario, DEFAULT_ARM_BETA
    from ..loading import from_dict
    sc = from_dict(data)
    if isinstance(sc, ArmsScenario):
        return sc.to_dict()
    return ArmsScenario(arms=(sc,), link_radii=(0.0,), arm_beta=DEFAULT_ARM_BETA, tables=sc.tables).to_dict()


def _moved(table: dict, dx: float, dy: float) -> dict:
    """An [[arms]] table with its base, landmarks and target moved by (dx, dy)."""
    out = copy.deepcopy(table)
    shift = lambda p: [round(p[0] + dx, 6), round(p[1] + dy, 6)]   # noqa: E731
    out["base"] = shift(out["base"])
    for disk in out.get("landmarks", []) + [out["target"]]:
        disk["center"] = shift(disk["center"])
    return out


def start_gap(sc, a: int) -> float:
    """How far arm ``a`` keeps from every other arm b at t = 0: its links and points from b's
    beyond r_a + r_b (what ArmsScenario checks is positive), and each arm's links from the
    other's landmark and target disks (a start on another arm's goal is no place for it)."""
    from ..obstacles import distances
    pts = [s.arm.chain.positions(s.arm.initial_state) for s in sc.arms]
    disks = [(*s.landmarks, s.target) for s in sc.arms]
    goals = [(np.array([d.center for d in ds]), np.array([d.radius for d in ds])) for ds in disks]
    gap = math.inf
    for b in range(sc.n_arms):
        if b != a:
            need = sc.link_radii[a] + sc.link_radii[b]
            gap = min(gap, float(np.min(distances(pts[a], pts[b]))) - need, float(np.min(distances(pts[b], pts[a]))) - need)
            for one, (centers, radii) in ((a, goals[b]), (b, goals[a])):
                gap = min(gap, float(np.min(distances(pts[one], centers) - radii)))
    return gap


def add_arm(data: dict) -> dict:
    """The tables of ``data`` as ``[[arms]]`` with a copy of the last arm added where its start
    keeps clear of the others; ScenarioError when ``data`` is invalid or no place is found."""
    from ..kinematics import reach
    from ..loading import from_dict
    tables = arms_tables(data)
    last = from_dict(tables).arms[-1].arm
    span = reach(last.max_lengths())[1]
    best, best_gap, first_error = None, -math.inf, None
    for ring in RINGS:
        for k in range(DIRECTIONS):
            angle = 2 * math.pi * k / DIRECTIONS
            new = _moved(tables["arms"][-1], ring * span * math.cos(angle), ring * span * math.sin(angle))
            candidate = {**tables, "arms": tables["arms"] + [new]}
            try:
                sc = from_dict(candidate)
            except ScenarioError as exc:
                first_error = first_error or str(exc)
                continue
            gap = start_gap(sc, sc.n_arms - 1)
            if gap > best_gap:
                best, best_gap = candidate, gap
        if best is not None and best_gap >= CLEAR * span:
            break
    if best is None:
        a = len(tables["arms"]) - 1
        raise ScenarioError(f"`arms`: no place found for another arm within {RINGS[-1]:g} times arms[{a}]'s reach "
                            f"of its base ({len(RINGS) * DIRECTIONS} tried; the first said: {first_error})")
    return best
