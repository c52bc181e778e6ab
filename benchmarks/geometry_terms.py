"""The geometric terms of MATH.md section 12 (issue 26): what one evaluation costs, as ratios
measured in this run, against the chain rule every task-space term already pays
(``terms.chain.pull_back_hess``, O(n^2)), on OMPL's problems at their start poses.

    PYTHONPATH=src python benchmarks/geometry_terms.py

For each problem and n, each term's value_grad and hess_dense (best of 7 batches), with no range
and with a range (rho = 2/n, two link lengths): the range and the box culling make a term cost
what is near.
"""

from __future__ import annotations

import time

import numpy as np

from armnav.scenario.ompl_problems import problem
from armnav.terms import chain_rule as ch
from armnav.terms import polygons, self_collision, walls, workspace


def _best(f, k=400, batches=7):
    out = np.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(k):
            f()
        out = min(out, (time.perf_counter() - t0) / k)
    return out


def main():
    print(f"{'problem':<12}{'n':>4}  {'term':<15}{'range':>7}  {'value_grad':>10}  {'hess_dense':>10}  (x pull_back_hess)")
    for name in ("corridor", "constricted", "horn"):
        for n in (10, 20, 40):
            pb = problem(name, n)
            q, fixed, jt = pb.start, pb.lengths, np.zeros(0, np.int64)
            px, py = np.empty(n + 1), np.empty(n + 1)
            ch.positions(q, pb.base[0], pb.base[1], fixed, jt, px, py)
            gp, hess, hb, yb = np.zeros((2, n + 1)), np.zeros((n, n)), np.zeros((n + 1, 7)), np.empty((2, n + 1))
            grad, diag = np.zeros(n), np.zeros(0)
            unit = _best(lambda: ch.pull_back_hess(q, fixed, jt, px, py, hb, 1.0, hess, yb))
            for rho in (np.inf, 2.0 / n):
                packs = {"polygons": (polygons, polygons.pack(pb.polygons, rho=rho)),
                         "walls": (walls, walls.pack(list(pb.segments), rho=rho)),
                         "workspace": (workspace, workspace.pack(None if pb.bounds is None else pb.bounds.tolist(),
                                                                 rho=rho)),
                         "self_collision": (self_collision, self_collision.pack(n, rho=rho))}
                for term, (mod, tp) in packs.items():
                    if tp.size == 0:
                        continue
                    tv = _best(lambda: mod.value_grad(0.0, q, px, py, tp, 0, grad, diag, gp))
                    th = _best(lambda: mod.hess_dense(0.0, q, px, py, tp, 0, 1.0, hess, hb))
                    print(f"{name:<12}{n:>4}  {term:<15}{rho:>7.3g}  {tv / unit:>10.2f}  {th / unit:>10.2f}")


if __name__ == "__main__":
    main()
