"""Obstacle benchmark (issue #9): the compiled path with obstacles against SciPy, same run.

    PYTHONPATH=src python benchmarks/obstacles.py [--quick]

1. The paper's example with 3 obstacles (``three_obstacles()``): ``compiled`` against
   ``scipy`` (LSODA, the same exact Jacobian), both through ``simulate`` with the Result;
   switch times (relative) and final positions compared.
2. 1000 random poses of it (``armnav.scenario.sampling.random_poses``, seed 1: uniform in D, 0.05 rad
   inside the limits, one validated draw per pose) on all cores with ``simulate_many``: runs
   per second.
3. The obstacle-free paper example in the same process, as a reference for the dispatch.
Each time is the best of a few repeats (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

import armnav
from armnav.scenario import sampling
from armnav.studies.batch import simulate_many
from armnav.scenario.schema import Obstacle

OBSTACLES = (Obstacle(center=(21.5, 20.0), radius=0.8),      # examples/obstacle.toml's
             Obstacle(center=(15.0, 26.5), radius=0.7),
             Obstacle(center=(8.0, 29.6), radius=0.6))


def three_obstacles(**kw):
    return armnav.paper_example(**kw).replace(obstacles=OBSTACLES)


def best(fn, repeat):
    out, value = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        value = fn()
        out = min(out, time.perf_counter() - t)
    return out, value


def random_poses(sc, k, seed=1, inset=0.05):
    """k copies of sc with initial angles from :func:`armnav.scenario.sampling.random_poses` (uniform in D,
    inset from every limit, one validated draw per pose: clear of every obstacle, in reach).
    Same seed, same poses as ``armnav.scenario.sampling.random_poses(sc, k, seed, inset)``."""
    return [sampling.with_values(sc, sampling.pose_values(pose))
            for pose in sampling.random_poses(sc, k, seed, inset)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    # random poses often break Def. 3's ordering, which rule "reach" does not need
    warnings.simplefilter("ignore", armnav.OrderingWarning)
    sc = three_obstacles()
    armnav.simulate(sc, method="compiled")        # compile / load the cache
    t_c, rc = best(lambda: armnav.simulate(sc, method="compiled"), 30)
    t_s, rs = best(lambda: armnav.simulate(sc, method="scipy"), 2 if args.quick else 4)
    t_0, _ = best(lambda: armnav.simulate(armnav.paper_example()), 30)
    sw = np.max(np.abs(np.subtract(rc.switch_times, rs.switch_times)) / np.abs(rs.switch_times))
    dx = float(np.max(np.abs(rc.end_effector[-1] - rs.end_effector[-1])))
    rows = [("paper example + 3 obstacles, compiled", f"{t_c * 1e3:.2f} ms", f"scipy {t_s:.2f} s", f"{t_s / t_c:.0f}x faster"),
            ("  status compiled / scipy", f"{rc.status} / {rs.status}", "", ""),
            ("  switch times, max relative difference", f"{sw:.1e}", "scipy", ""),
            ("  final position, max difference", f"{dx:.1e}", "scipy", ""),
            ("  min clearance compiled / scipy", f"{rc.min_clearance:.6f} / {rs.min_clearance:.6f}", "", ""),
            ("  RHS evaluations compiled / scipy", f"{rc.nfev}/{rs.nfev}", "", ""),
            ("paper example, no obstacles, compiled", f"{t_0 * 1e3:.2f} ms", "", "")]
    k = 200 if args.quick else 1000
    poses = random_poses(sc, k)
    simulate_many(poses[:4], workers=2)
    workers = os.cpu_count() or 1
    t = time.perf_counter()
    res = simulate_many(poses, workers=workers)
    dt = time.perf_counter() - t
    counts = {s: sum(r.status == s for r in res) for s in ("reached", "stalled", "timeout", "failed")}
    kept = all(r.clearance_kept and r.domain_kept for r in res)
    rows.append((f"{k} random poses + 3 obstacles, workers={workers}", f"{k / dt:.0f} runs/s", "", str(counts)))
    rows.append(("  every run kept D and its clearance", str(kept), "", ""))
    for r in rows:
        print(f"{r[0]:<46} {r[1]:>22}   {r[2]:<18} {r[3]}")


if __name__ == "__main__":
    main()
