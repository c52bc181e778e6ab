"""OMPL's planar benchmark problems as plain data, re-created from their published geometry
(issue 26; MATH.md section 12 has the terms that keep a chain in them):

- ``corridor`` and ``constricted`` (OMPL ``demos/PlanarManipulator/PlanarManipulatorPolyWorld.h``,
  run by ``PlanarManipulatorDemo.cpp``): a chain of n links of length 1/n among convex
  polygons in the box [0, 1.25] x [0, 1.25], its base on the box's left edge, every joint
  angle in [-pi, pi], straight at the start (every angle 1e-7, as OMPL's: "zero is dangerous
  for numerical reasons"), the end effector to a goal point within 1e-3, any orientation.
  Valid (OMPL's checker): every joint P_1..P_n strictly inside the box and outside every
  polygon, no link crossing a polygon's edge or another link.
- ``horn`` (OMPL ``demos/KinematicChainBenchmark.cpp`` and ``KinematicChain.h``): a chain of n
  links of length 1/n from the origin, curled along a channel of 2(n-1) wall segments (two
  polylines turning by pi/n per segment, half a width eps = ln(n)/n apart), from the arc
  (0, pi/n, .., pi/n) to the straight chain (pi - 0.001, 0, .., 0); no box. OMPL's goal is that
  joint state; the goal point here is its end effector (``goal_angles`` keeps the state).

Everything is in the frame OMPL uses (relative angles, as eq. 1's, the first from the +x axis).
Build with :func:`problem` (``problem("corridor", 10)``) or the three functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..support.checks import integer
from ..support.errors import ScenarioError

BOX = 1.25            # the PolyWorld's side (corridor, constricted)
GOAL_TOLERANCE = 1e-3  # PlanarManipulatorIKGoal's threshold (the demo's setThreshold)
START_ANGLE = 1e-7    # the demo's start, every joint


@dataclass(frozen=True)
class PlanarProblem:
    """One problem: the chain (base, link lengths, start angles, joint ranges), the world
    (convex polygons as counter-clockwise vertex arrays, wall segments (m, 2, 2), the box
    [[xmin, xmax], [ymin, ymax]] or None) and the goal (a point and its tolerance; the joint
    state when the source gives one). ``self_collision``: links that are not neighbours may
    not cross. ``source``: the OMPL file it comes from."""

    name: str
    n: int
    base: np.ndarray
    lengths: np.ndarray
    start: np.ndarray
    angle_limits: np.ndarray
    goal: np.ndarray
    goal_tolerance: float
    polygons: tuple
    segments: np.ndarray
    bounds: np.ndarray | None
    self_collision: bool
    source: str
    goal_angles: np.ndarray | None = None

    def __post_init__(self):
        n = self.n
        for field, shape in (("base", (2,)), ("lengths", (n,)), ("start", (n,)), ("angle_limits", (n, 2)),
                             ("goal", (2,))):
            if np.shape(getattr(self, field)) != shape:
                raise ScenarioError(f"`{field}` must have shape {shape}, got {np.shape(getattr(self, field))}")
        if np.shape(self.segments)[1:] != (2, 2):
            raise ScenarioError(f"`segments` must be (m, 2, 2), got {np.shape(self.segments)}")
        if self.bounds is not None and np.shape(self.bounds) != (2, 2):
            raise ScenarioError(f"`bounds` must be [[xmin, xmax], [ymin, ymax]], got {np.shape(self.bounds)}")

    def points(self, angles=None) -> np.ndarray:
        """The joint positions P_0..P_n (n+1, 2) at the angles (default: the start), eq. (1)."""
        q = self.start if angles is None else np.asarray(angles, float)
        heading = np.cumsum(q)
        steps = self.lengths[:, None] * np.c_[np.cos(heading), np.sin(heading)]
        return np.vstack([self.base, self.base + np.cumsum(steps, axis=0)])


def _chain(n: int, base, start) -> dict:
    limits = np.tile([-math.pi, math.pi], (n, 1))
    return dict(n=n, base=np.asarray(base, float), lengths=np.full(n, 1.0 / n), start=np.asarray(start, float),
                angle_limits=limits)


def _rect(x0, y0, x1, y1) -> np.ndarray:
    """The rectangle [x0, x1] x [y0, y1], counter-clockwise from (x0, y0)."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _links(n, name: str, degenerate, why: str) -> int:
    """n, an integer >= 2 for which the problem's geometry is what OMPL means (small n makes it
    degenerate: a gap wider than the box, a wall of negative length)."""
    n = integer("n", n, 2)
    # float64 must resolve a link of the unit chain (1/n) at the box's coordinates, as the scale
    # check asks of every run (run/scale.py, default rtol); checked before any (n, .) array exists
    from .schema import Simulation
    most = int(Simulation.rtol / (np.finfo(float).eps * (BOX + 1.0)))
    if n > most:
        raise ScenarioError(f"`n` = {n} is more links than float64 resolves in OMPL's unit chain: a link of 1/n "
                            f"in the {BOX:g} box (rtol {Simulation.rtol:g}) needs n <= {most}")
    if degenerate(n):
        least = next(k for k in range(n, 10_000) if not degenerate(k))
        raise ScenarioError(f"`n` must be >= {least} for OMPL's {name} ({why}), got {n}")
    return n


def _corridor_gap(n: int) -> float:
    return (1.1 * math.pi + math.log(n) / n) / n


def corridor(n: int) -> PlanarProblem:
    """OMPL's "corridor": two blocks with a gap of (1.1 pi + ln(n)/n)/n between them, the chain
    straight along the floor below them, the goal up in the gap."""
    n = _links(n, "corridor", lambda k: _corridor_gap(k) >= 0.5 * BOX, "its gap would be as wide as half the box")
    gap = _corridor_gap(n)
    w = 0.5 * BOX - gap                   # each block's width
    h1, h2 = gap, BOX - gap               # their bottom and top
    polys = (_rect(0.0, h1, w, h2), _rect(w + gap, h1, BOX, h2))
    return PlanarProblem(name="corridor", **_chain(n, (0.0, gap / 2), np.full(n, START_ANGLE)),
                         goal=np.array([0.95 * (w + gap), min(4.0 * gap, 0.5)]), goal_tolerance=GOAL_TOLERANCE,
                         polygons=polys, segments=np.zeros((0, 2, 2)), bounds=np.array([[0.0, BOX], [0.0, BOX]]),
                         self_collision=True, source="demos/PlanarManipulator/PlanarManipulatorPolyWorld.h")


def constricted(n: int) -> PlanarProblem:
    """OMPL's "constricted": the first half of the chain in a slot 2/n wide between two blocks
    (x < 0.5), a thin bar beyond (x in [0.5 + g, 1], y in [0.5 + g/2, 0.5 + g], g = 2 log10(n)/n)
    between the straight start and the goal (0.75, 0.5 + 1.5 g)."""
    n = _links(n, "constricted", lambda k: k < 3, "the slot would be as high as the blocks beside it")
    gap = 2.0 * math.log10(n) / n
    inner = 1.0 / n
    y = 0.5                               # the base's height, the slot's middle
    polys = (_rect(0.0, 0.0, 0.5, y - inner), _rect(0.0, y + inner, 0.5, BOX),
             _rect(0.5 + gap, y + gap / 2, 1.0, y + gap))
    return PlanarProblem(name="constricted", **_chain(n, (0.0, y), np.full(n, START_ANGLE)),
                         goal=np.array([0.75, y + 1.5 * gap]), goal_tolerance=GOAL_TOLERANCE,
                         polygons=polys, segments=np.zeros((0, 2, 2)), bounds=np.array([[0.0, BOX], [0.0, BOX]]),
                         self_collision=True, source="demos/PlanarManipulator/PlanarManipulatorPolyWorld.h")


def horn_walls(n: int, eps: float) -> np.ndarray:
    """The horn's channel: two polylines of n-1 segments from (1/n, -eps) and (1/n, eps), each
    segment turned by pi/n from the last (the first already by pi/n), of lengths
    (1 + pi eps)/n (outer) and (1 - pi eps)/n (inner). -> (2(n-1), 2, 2)."""
    out = []
    for y0, scale in ((-eps, (1.0 + math.pi * eps) / n), (eps, (1.0 - math.pi * eps) / n)):
        heading = math.pi / n * np.arange(1, n)
        pts = np.vstack([[1.0 / n, y0], np.array([1.0 / n, y0]) + np.cumsum(
            scale * np.c_[np.cos(heading), np.sin(heading)], axis=0)])
        out.append(np.stack([pts[:-1], pts[1:]], axis=1))
    return np.concatenate(out)


def horn(n: int) -> PlanarProblem:
    """OMPL's kinematic-chain benchmark: the chain curled in the horn (:func:`horn_walls`, half
    width ln(n)/n), to be straightened out to the left: goal state (pi - 0.001, 0, .., 0)."""
    n = _links(n, "horn", lambda k: math.pi * math.log(k) / k >= 1.0, "its inner wall would have no length")
    eps = math.log(n) / n
    start = np.full(n, math.pi / n)
    start[0] = 0.0
    goal_angles = np.zeros(n)
    goal_angles[0] = math.pi - 0.001
    chain = _chain(n, (0.0, 0.0), start)
    tip = np.array([math.cos(goal_angles[0]), math.sin(goal_angles[0])])   # unit length, straight
    return PlanarProblem(name="horn", **chain, goal=tip, goal_tolerance=GOAL_TOLERANCE, polygons=(),
                         segments=horn_walls(n, eps), bounds=None, self_collision=True,
                         source="demos/KinematicChainBenchmark.cpp", goal_angles=goal_angles)


def tables(pb: PlanarProblem, *, gain: float = 50.0, xi: float = 0.01, tau: float = 1e-4, eta: float = 1.0,
           t_final: float = 100.0, radius: float | None = None) -> dict:
    """The problem as a scenario's tables (``armnav.from_dict``; ``toml_text`` writes the
    file): the chain with its ``angle_limits`` and ``self_collision``, the polygons and walls as
    ``[[obstacles]]``, the box as ``[workspace]``, the goal point as the target (its disk of
    radius ``radius``, default OMPL's goal tolerance). The controller's numbers are a reactive
    controller's own choice, not OMPL's (which plans): a gain for links of length 1/n."""
    out = {
        "arm": {"base": pb.base.tolist(), "lengths": pb.lengths.tolist(), "initial_angles": pb.start.tolist(),
                "angle_limits": pb.angle_limits.tolist(), "self_collision": bool(pb.self_collision)},
        "target": {"center": pb.goal.tolist(), "radius": float(pb.goal_tolerance if radius is None else radius),
                   "eta": eta},
        "control": {"xi": xi, "gain": gain, "tau": tau},
        "simulation": {"t_final": t_final},
        "obstacles": [{"polygon": np.asarray(v, float).tolist()} for v in pb.polygons]
        + [{"segment": np.asarray(w, float).tolist()} for w in pb.segments],
    }
    if pb.bounds is not None:
        out["workspace"] = {"bounds": np.asarray(pb.bounds, float).tolist()}
    if not out["obstacles"]:
        del out["obstacles"]
    return out


PROBLEMS = {"corridor": corridor, "constricted": constricted, "horn": horn}


def problem(name: str, n: int) -> PlanarProblem:
    """The problem called ``name`` (one of :data:`PROBLEMS`) for n links."""
    if name not in PROBLEMS:
        raise ScenarioError(f"`problem` must be one of {', '.join(PROBLEMS)}, got {name!r}")
    return PROBLEMS[name](n)
