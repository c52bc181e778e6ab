"""The viewer's "add an arm": another arm in a scenario, placed by the loader's own checks.

The page sends its scenario (one arm or several); the answer is the tables of a scenario of
several arms (``[[arms]]``) with a copy of the last arm appended: its pose, gains, link radius,
landmarks and target moved together to a new base. A one-arm scenario becomes its arms[0] as
:meth:`ArmsScenario.to_dict` writes it (``[arm]``'s keys, ``control.gain`` as the arm's ``gain``,
its landmarks and target as ``[[arms.landmarks]]`` and ``[arms.target]``), so the file the page
downloads is what the loader reads back.

Where the base goes is searched as the page's "add an obstacle" searches: rings around the
last arm's base, at a few multiples of its reach, 24 directions each. A candidate counts only
if the whole scenario loads (:func:`armnav.scenario.loading.from_dict`: the arms apart at t = 0 by more
than r_a + r_b, the new arm clear of the obstacles, every centre in reach). Candidates are
ranked by how clear their start keeps of the other arms and their goals (:func:`start_gap`,
without building a scenario): on the nearest ring with one clear by a tenth of the reach, the
clearest the loader takes wins; failing that, the clearest anywhere that the loader takes.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from ..support.errors import ScenarioError

RINGS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0)   # the base's distance from the last arm's, in its reach
DIRECTIONS = 24
CLEAR = 0.1                               # of the reach: a start this clear is taken at once


def as_arms(data: dict):
    """The scenario ``data`` (one arm or several), checked by the loader, as an ArmsScenario
    (one arm: its only arm, link radius 0, the default arm_beta) and its ``[[arms]]`` tables."""
    from ..scenario.arms import ArmsScenario, DEFAULT_ARM_BETA
    from ..scenario.loading import from_dict
    sc = from_dict(data)
    if not isinstance(sc, ArmsScenario):
        sc = ArmsScenario(arms=(sc,), link_radii=(0.0,), arm_beta=DEFAULT_ARM_BETA, tables=sc.tables)
    return sc, sc.to_dict()


def _moved(table: dict, dx: float, dy: float) -> dict:
    """An [[arms]] table with its base, landmarks and target moved by (dx, dy)."""
    out = copy.deepcopy(table)
    shift = lambda p: [round(p[0] + dx, 6), round(p[1] + dy, 6)]   # noqa: E731
    out["base"] = shift(out["base"])
    for disk in out.get("landmarks", []) + [out["target"]]:
        disk["center"] = shift(disk["center"])
    return out


def _start(s) -> tuple:
    """An arm's points at t = 0 (n+1, 2), its landmark and target centres (m, 2) and radii (m,)."""
    disks = (*s.landmarks, s.target)
    return (s.arm.chain.positions(s.arm.initial_state), np.array([d.center for d in disks], dtype=float),
            np.array([d.radius for d in disks], dtype=float))


def _gap(one, r, others) -> float:
    """How far an arm (``one`` = :func:`_start`, link radius r) keeps from each other arm
    ``(start, radius)`` at t = 0: links from points beyond r_a + r_b both ways (what
    ArmsScenario checks is positive), and each arm's links from the other's landmark and target
    disks (a start on another arm's goal is no place for it)."""
    from ..core.clearance import distances
    gap = math.inf
    (pa, ca, ra) = one
    for (pb, cb, rb), r_b in others:
        need = r + r_b
        gap = min(gap, float(np.min(distances(pa, pb))) - need, float(np.min(distances(pb, pa))) - need,
                  float(np.min(distances(pa, cb) - rb)), float(np.min(distances(pb, ca) - ra)))
    return gap


def start_gap(sc, a: int) -> float:
    """:func:`_gap` of arm ``a`` of the ArmsScenario ``sc`` from the other arms."""
    starts = [_start(s) for s in sc.arms]
    return _gap(starts[a], sc.link_radii[a], [(st, r) for b, (st, r) in enumerate(zip(starts, sc.link_radii)) if b != a])


def add_arm(data: dict) -> dict:
    """The tables of ``data`` as ``[[arms]]`` with a copy of the last arm added where its start
    keeps clear of the others; ScenarioError when ``data`` is invalid or no place is found."""
    from ..core.kinematics import reach
    from ..scenario.loading import from_dict
    sc, tables = as_arms(data)
    last, r_last = sc.arms[-1], sc.link_radii[-1]
    span = reach(last.arm.max_lengths())[1]
    others = list(zip((_start(s) for s in sc.arms), sc.link_radii))
    (p0, c0, d0) = others[-1][0]
    errors = []

    def loads(shift):   # the loader's verdict on the copy moved by shift: its tables, or None
        candidate = {**tables, "arms": tables["arms"] + [_moved(tables["arms"][-1], *map(float, shift))]}
        try:
            from_dict(candidate)
            return candidate
        except ScenarioError as exc:
            errors.append(str(exc))
            return None

    # the copy's start is the last arm's moved, so its gap is ranked without building a
    # scenario (cheap); the loader decides, best first: a clear place on the nearest ring with one
    rest = []
    for ring in RINGS:
        found = []
        for k in range(DIRECTIONS):
            angle = 2 * math.pi * k / DIRECTIONS
            shift = np.array([ring * span * math.cos(angle), ring * span * math.sin(angle)])
            found.append((_gap((p0 + shift, c0 + shift, d0), r_last, others), k, shift))
        found.sort(key=lambda g: (-g[0], g[1]))
        for gap, _, shift in found:
            if gap < CLEAR * span:
                rest.append((gap, shift))
            elif (out := loads(shift)) is not None:
                return out
    rest.sort(key=lambda g: -g[0])     # then any place the loader takes, the clearest first
    for _, shift in rest:
        if (out := loads(shift)) is not None:
            return out
    a = len(tables["arms"]) - 1
    raise ScenarioError(f"`arms`: no place found for another arm within {RINGS[-1]:g} times arms[{a}]'s reach "
                        f"of its base ({len(RINGS) * DIRECTIONS} tried; the first said: {errors[0] if errors else None})")
