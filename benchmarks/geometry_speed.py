"""Issue 26's speed goals, as ratios measured in this run (compiles excluded), printed as one table.

    PYTHONPATH=src python benchmarks/geometry_speed.py [--quick]

1. The paper example with 3 convex polygons (``[[obstacles]] polygon``, each on a disk's circle)
   against the obstacle-free paper example: goal <= 1.5x. "aside": in the lower left of the arm's
   reach, which its path never comes within range of (the terms' cost alone); "in its way": at
   examples/obstacle.toml's three disks, where the path itself changes (other evaluations).
2. A 20-link arm (``families.long_arm(20)``) with ``self_collision = true`` (link radius a tenth
   of a link) against the same arm with it off: goal <= 2x. Measured (CPU time, the machine
   shared by four agents): 16x before the self pairs' own range of a quarter link and the result's
   compiled nearest self pair (0.3 s of the 0.39 s run was the NumPy self distances of every
   sample), 2.4-2.9x after (RHS 2.7x, RHS + Jacobian 2.5-3.2x at the start, and the dense solve in
   place of the O(n) structured one). Not met. The quarter-link range was taken back (it broke
   `armnav plan` on OMPL's constricted): see the last run of this script in benchmarks/README.md.
3. Issue 19's two 6-link arms far apart (``benchmarks/arms.py``'s row arm, 30 apart), with the
   pairs' range (``[control] arm_range``, one link length, MATH.md section 11) and without,
   against one of them as a one-arm file: goal <= 3x. Measured (CPU time): with the range 7.6x
   before (kernel 6.5x), 4.3x after the composite's work region and skipped pull-backs (kernel
   3.5x; RHS 2.3x, RHS + Jacobian 5.6x); without it 10.7x before, 7.8x after (every pair is
   evaluated: 1/W never vanishes). Not met; the rest is the composite's Jacobian (each arm's own
   state recomputed, its block copied, the dense 12 x 12 solve) and the several-arms result's
   Python (its model, scale checks and records: about as much as the kernel).

The geometric terms come from the scenario keys (issue 26's, with their range of one mean link
length, ``run.model.GEOMETRY_RANGE_LINKS``, the self pairs' ``run.model.SELF_RANGE_LINKS``,
one link too; MATH.md section 12). Each case and its reference take
turns (best of a few repeats of each, the machine being shared). Besides the whole run, each row
gives the run per right-hand-side evaluation, and one compiled RHS and one RHS + Jacobian at the
start pose (``rhs``; ``rhs_facts`` + ``jacobian_state``, as the kernel calls them, in a numba loop),
each against its reference's: where the time goes when a goal is missed. The rows of 3 time the
composite's (``terms.composite``) against the one arm's ``terms.compose``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

import armnav
from armnav.run.model import Model
from armnav.scenario import families
from armnav.scenario.schema import Polygon

sys.path.insert(0, str(Path(__file__).resolve().parent))
from arms import row, row_arm_alone  # noqa: E402

# examples/obstacle.toml's disks (benchmarks/obstacles.py's OBSTACLES): centre, radius; in the
# paper arm's way (its path bends round them)
DISKS = (((21.5, 20.0), 0.8), ((15.0, 26.5), 0.7), ((8.0, 29.6), 0.6))
# the same sizes in the lower left of the arm's reach (base (5, 5), reach 25.2), which its path
# to the upper left never comes within the range of: the terms' cost alone, the path the paper's
ASIDE = (((-8.0, -6.0), 0.8), ((2.0, -10.0), 0.7), ((-12.0, 4.0), 0.6))


def polygon(center, radius, sides):
    """A regular polygon of ``sides`` vertices on the circle of ``radius`` about ``center``."""
    a = np.arange(sides) * 2 * math.pi / sides + 0.3
    return [[center[0] + radius * math.cos(t), center[1] + radius * math.sin(t)] for t in a]


def three_polygons(sc, where=DISKS):
    """The scenario with three polygons (a triangle, a square, a pentagon), each on the circle of
    one of ``where``'s disks (centre, radius)."""
    return sc.replace(polygons=tuple(Polygon(polygon(c, r, k)) for (c, r), k in zip(where, (3, 4, 5))))


def self_collision(sc):
    """The arm with self-collision on, its link radius a tenth of a link."""
    return sc.replace(arm=dataclasses.replace(sc.arm, self_collision=True, link_radius=0.1 * sc.arm.lengths[0]))


def _loops(C):
    """A numba loop over a composition's RHS, or its RHS and Jacobian as the kernel calls them
    (``terms.compose`` or ``terms.composite``: one interface)."""
    rhs, facts, jac = C.rhs, C.rhs_facts, C.jacobian_state

    @njit(error_model="numpy", _nrt=False)   # the package's own flags
    def loop(reps, with_jac, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out, jx, jy, rj, w, cdt, hx,
             hb, yb, hmat):
        acc = 0.0
        for _ in range(reps):
            q[0] += 1e-15   # keep the loop from being hoisted
            if not with_jac:
                acc += rhs(0.0, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj[0:0], gp, out)[1]
                continue
            big_r = facts(0.0, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[4]
            acc += jac(0.0, q, big_r, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb,
                       hmat, True)
        return acc
    return loop


def per_eval(sc, terms=None):
    """(RHS, RHS + Jacobian) in ns per evaluation at the start pose, compiled: one arm's
    composition, or the composite's of several arms."""
    if sc.n_arms > 1:
        from armnav.run.arms_model import ArmsModel
        m = ArmsModel.from_scenario(sc, terms=terms)
        prm, fixed, jt, tp, toff = m.args((1,) * m.k)
    else:
        m = Model.from_scenario(sc, terms=terms)
        prm, fixed, jt = m.math.mode_params(m, 1), m.fixed, m.jt
        tp, toff = m.term_params
        tp = tp.copy()
    C = m.math
    n = m.n
    npt = C.n_points(n, prm)
    q = m.phi0.copy()
    px, py, tj, dtj, out = np.empty(npt), np.empty(npt), np.zeros(n), np.zeros(n), np.empty(n)
    jx, jy, rj, w, cdt, hx = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(3)
    gp, hb, yb, hmat = np.zeros((2, npt)), np.zeros((npt, 7)), np.empty((2, npt)), np.empty((n, n))
    loop = _loops(C)
    reps = 3000
    args = (q, prm, fixed, jt, tp, toff, m.gain, np.zeros(0), px, py, tj, dtj, gp, out, jx, jy, rj, w, cdt, hx, hb, yb,
            hmat)
    best = []
    for with_jac in (False, True):
        loop(reps, with_jac, *args)
        t = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            loop(reps, with_jac, *args)
            t = min(t, time.perf_counter() - t0)
        best.append(t / reps * 1e9)
    return best


def timed_pair(case, ref, repeat):
    """Best of ``repeat`` runs of case() and ref() taking turns: (t_case, t_ref, res_case, res_ref)."""
    rc, rr = case(), ref()   # compiles on the first call
    tc = tr = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        rr = ref()
        tr = min(tr, time.perf_counter() - t0)
        t0 = time.perf_counter()
        rc = case()
        tc = min(tc, time.perf_counter() - t0)
    return tc, tr, rc, rr


def row_line(name, goal, tc, tr, rc, rr, evals=None):
    ratio = tc / tr
    per = (tc / rc.nfev) / (tr / rr.nfev)
    ev = "" if evals is None else f"{evals[0][0] / evals[1][0]:9.2f} {evals[0][1] / evals[1][1]:9.2f}"
    ok = "yes" if ratio <= goal else "NO"
    print(f"{name:44s} {str(rc.status):8s} {rc.nfev:6d} ({rr.nfev:5d}) {ratio:7.2f} {goal:5.1f} {ok:4s} {per:8.2f} {ev}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--polygons", action="store_true", help="the polygon rows only")
    args = ap.parse_args()
    repeat = 3 if args.quick else 7
    print(f"{'case':46s} {'status':8s} {'evals':>6s} {'(ref)':>7s} {'ratio':>7s} {'goal':>5s} {'met':4s} "
          f"{'per eval':>8s} {'RHS':>9s} {'RHS+Jac':>9s}")
    paper = armnav.paper_example()
    for where, what in ((ASIDE, "aside"), (DISKS, "in its way")):
        case = three_polygons(paper, where)
        tc, tr, rc, rr = timed_pair(lambda: armnav.simulate(case), lambda: armnav.simulate(paper), repeat)
        row_line(f"paper + 3 polygons ({what}) / paper", 1.5, tc, tr, rc, rr, (per_eval(case), per_eval(paper)))
    if args.polygons:
        return
    long = families.long_arm(20)
    case = self_collision(long)
    tc, tr, rc, rr = timed_pair(lambda: armnav.simulate(case), lambda: armnav.simulate(long), repeat)
    row_line("20 links, self-collision on / off", 2.0, tc, tr, rc, rr, (per_eval(case), per_eval(long)))
    one = row_arm_alone()
    ref_evals = per_eval(one)
    for rho, what in ((0.5, "arm_range 1 link"), (np.inf, "no range")):
        two = dataclasses.replace(row(2, 30.0), arm_range=rho)
        tc, tr, rc, rr = timed_pair(lambda: armnav.simulate(two), lambda: armnav.simulate(one), repeat)
        row_line(f"two 6-link arms 30 apart ({what}) / one", 3.0, tc, tr, rc, rr, (per_eval(two), ref_evals))
    print("ratio: the whole warm run against its reference's; per eval: the same per right-hand-side evaluation;"
          " RHS, RHS+Jac: one compiled evaluation at the start pose (the RHS; the RHS and the Jacobian there, as the"
          " kernel takes them) against the reference's")


if __name__ == "__main__":
    main()
