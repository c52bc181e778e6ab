"""OMPL's corridor and constricted (armnav.scenario.ompl_problems) run by the reactive controller
alone, with the geometric terms of MATH.md section 12 composed through the term seam (issue 26:
before the scenario file carries them). The world is turned by +90 degrees about the base so the
paper's joint-1 range (theta, pi - theta) holds OMPL's straight start; the other joints keep
|phi| < 3.1 (OMPL: [-pi, pi]); the target disk has OMPL's goal tolerance, 1e-3.

    PYTHONPATH=src python benchmarks/ompl_reactive.py [corridor|constricted] [n]

Prints the outcome, the second run's time in seconds (the first compiles the composition and
the kernel for this term set, not cached) and, recomputed from the samples, the smallest
distance of the chain to the box's sides, the polygons and its own non-neighbouring links.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

import armnav
from armnav.scenario.ompl_problems import PlanarProblem, problem
from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation
from armnav.terms import TERMS, Term, polygons, self_collision, workspace


def turned(pb: PlanarProblem) -> PlanarProblem:
    """The problem turned by +90 degrees about its base (its start's first angle + pi/2)."""
    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    f = lambda p: (np.asarray(p, float) - pb.base) @ rot.T + pb.base   # noqa: E731
    corners = f(pb.bounds.T)
    start = pb.start.copy()
    start[0] += math.pi / 2
    return PlanarProblem(name=pb.name, n=pb.n, base=pb.base, lengths=pb.lengths, start=start,
                         angle_limits=pb.angle_limits, goal=f(pb.goal), goal_tolerance=pb.goal_tolerance,
                         polygons=tuple(f(v) for v in pb.polygons), segments=pb.segments,
                         bounds=np.sort(corners, axis=0).T, self_collision=True, source=pb.source)


def smallest_distances(pb: PlanarProblem, angles) -> dict:
    """Over the samples: the joints to the box's sides, the links to the polygons (0 if one
    crosses an edge or a joint is inside), non-neighbouring links to each other."""
    from armnav.terms.barrier import crossing

    def seg(p, a, b):
        s = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return float(np.hypot(*(a + s * (b - a) - p)))

    def seg_seg(a, b, c, d):
        if crossing(*a, *b, *c, *d):
            return 0.0
        return min(seg(a, c, d), seg(b, c, d), seg(c, a, b), seg(d, a, b))

    out = dict(box=np.inf, polygons=np.inf, self=np.inf)
    (x0, x1), (y0, y1) = pb.bounds
    for q in angles:
        pts = pb.points(q)
        links = list(zip(pts[:-1], pts[1:]))
        out["box"] = min(out["box"], float(np.min([pts[1:, 0] - x0, x1 - pts[1:, 0], pts[1:, 1] - y0,
                                                   y1 - pts[1:, 1]])))
        for v in pb.polygons:
            edges = [(v[i - 1], v[i]) for i in range(len(v))]
            out["polygons"] = min(out["polygons"], min(seg_seg(a, b, c, d) for a, b in links for c, d in edges))
        out["self"] = min(out["self"], min(seg_seg(*links[i], *links[j]) for i in range(len(links))
                                           for j in range(i + 2, len(links))))
    return out


def main(name="corridor", n=10):
    pb = turned(problem(name, n))
    sc = Scenario(arm=Arm(base=tuple(pb.base), lengths=tuple(pb.lengths), initial_angles=tuple(pb.start),
                          link1_limit=0.05, joint_max=3.1),
                  landmarks=(), target=Landmark(tuple(pb.goal), pb.goal_tolerance, 0.5),
                  control=Control(xi=1.0, gain=0.5, tau=1e-6, switching="reach"),
                  simulation=Simulation(t_final=200.0))
    rho = 2.0 / n
    terms = TERMS + (Term.with_params("polygons", polygons, polygons.pack(pb.polygons, beta=1e-4, rho=rho)),
                     Term.with_params("workspace", workspace, workspace.pack(pb.bounds.tolist(), beta=1e-4, rho=rho)),
                     Term.with_params("self", self_collision, self_collision.pack(n, beta=1e-4, rho=rho)))
    armnav.simulate(sc, terms=terms)          # compiles
    t0 = time.perf_counter()
    res = armnav.simulate(sc, terms=terms)
    took = time.perf_counter() - t0
    print(f"{name} n={n}: {res.status} ({res.message}); {took:.2f} s; proof {res.proof_ok}")
    print("  smallest distances over the samples:", {k: round(v, 6) for k, v in smallest_distances(pb, res.angles).items()})


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "corridor", int(sys.argv[2]) if len(sys.argv) > 2 else 10)
