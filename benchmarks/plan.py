"""Benchmark of `armnav plan` (issue #10): success from random poses, and plan times.

    PYTHONPATH=src python benchmarks/plan.py [--poses 1000] [--budget-s 5] [--scenarios paper,obstacle,...]

For each scenario, random initial poses uniform within the joint limits (``--inset`` rad inside
them, default 0.03) are drawn with a fixed seed. For each pose it runs, in worker processes
(one pose per process at a time, ``--workers``, default all cores):

- the scenario as given (the paper's controller, attractor "target"),
- each attractor alone, without automatic landmarks (when the controller has more than one),
- ``armnav.plan`` with the given budget,

and prints the success rates (reached the target through every user landmark in order, proof
checks kept) with Wilson 95% intervals, and the plan times (median, 90%, max), wall clock per
plan inside its worker. Scenarios: ``paper`` (Sec. VI), ``obstacle`` (examples/obstacle.toml)
and two more with obstacles in the way, ``gate`` and ``pair`` (defined below); several arms:
``two_arms`` and ``three_arms`` (examples/two_arms.toml, three_arms.toml; every arm's pose drawn
within its limits, as ``armnav sweep`` draws them, arms overlapping at the start drawn again).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

import armnav
from armnav.scenario import sampling
from armnav.studies.plan import _Search, attractors, plan, user_only
from armnav.scenario.schema import Obstacle

ROOT = Path(__file__).resolve().parents[1]


def scenarios() -> dict:
    paper = armnav.paper_example()
    obstacle = armnav.load_scenario(ROOT / "examples" / "obstacle.toml")
    # an obstacle between LM1 and LM2, and one near the route from LM4 to the target
    gate = paper.replace(obstacles=(Obstacle((25.6, 13.5), 0.9), Obstacle((7.5, 27.0), 0.6)))
    # one on the end effector's way from LM3 to LM4, one inside where folded arms pass
    pair = paper.replace(obstacles=(Obstacle((15.0, 25.0), 0.7), Obstacle((16.0, 12.0), 0.8)))
    two, three = (armnav.load_scenario(ROOT / "examples" / f"{k}_arms.toml") for k in ("two", "three"))
    return {"paper": paper, "obstacle": obstacle, "gate": gate, "pair": pair, "two_arms": two, "three_arms": three}


def posed(sc, count: int, seed: int, inset: float) -> list:
    """``count`` scenarios: ``sc`` from random valid initial poses (every arm's, for several)."""
    if sc.n_arms > 1:
        spec = sampling.SweepSpec(samples=count, vary=("initial_angles",), angle_inset=inset, seed=seed)
        return [s for _, s in sampling.draw(sc, spec)]
    return [sampling.with_values(sc, sampling.pose_values(pose))
            for pose in sampling.random_poses(sc, count, seed, inset)]


def wilson(k: int, n: int, z: float = 1.959963984540054):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


_JOBS = {}


def _one(i):
    budget = _JOBS["budget"]
    s = _JOBS["posed"][i]
    out = {}
    for a in attractors():
        alone = user_only(s, a)
        out[f"alone_{a}"] = _Search._through(alone, armnav.simulate(alone))
    t = time.perf_counter()
    p = plan(s, budget_s=budget)
    out["plan_time"] = time.perf_counter() - t
    out["plan"] = p.reached
    out["trials"] = len(p.attempts) - 1
    out["auto"] = len(p.auto_landmarks)
    out["attractor"] = p.attractor
    out["given"] = p.attempts[0].status == "reached"
    out["proof"] = p.result.proof_ok
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=200)
    ap.add_argument("--budget-s", type=float, default=5.0)
    ap.add_argument("--inset", type=float, default=0.03)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--scenarios", default="paper")
    args = ap.parse_args(argv)
    all_sc = scenarios()
    names = [s for s in args.scenarios.split(",") if s]
    for name in names:
        if name not in all_sc:
            sys.exit(f"unknown scenario {name!r} (known: {', '.join(all_sc)})")
    armnav.simulate(armnav.paper_example(), t_final=1.0)   # compile / load the kernels before forking
    if any(n.endswith("_arms") for n in names):
        armnav.simulate(all_sc["two_arms"], t_final=1.0)
    workers = args.workers or len(__import__("os").sched_getaffinity(0))
    print(f"armnav plan benchmark: {args.poses} poses per scenario (inset {args.inset} rad, seed {args.seed}), "
          f"budget {args.budget_s:g} s, {workers} worker processes, attractors {', '.join(attractors())}")
    for name in names:
        sc = all_sc[name]
        _JOBS.update(budget=args.budget_s, posed=posed(sc, args.poses, args.seed, args.inset))
        start = time.perf_counter()
        with mp.get_context("fork").Pool(workers) as pool:
            rows = pool.map(_one, range(args.poses), chunksize=1)
        wall = time.perf_counter() - start
        n = len(rows)

        def rate(key):
            k = sum(bool(r[key]) for r in rows)
            lo, hi = wilson(k, n)
            return f"{k}/{n} = {k / n:.1%} (95% {lo:.1%}-{hi:.1%})"
        times = np.array([r["plan_time"] for r in rows])
        arms = sc.arms
        print(f"\n[{name}] {len(arms)} arm(s), {sum(len(a.landmarks) for a in arms)} landmarks, "
              f"{len(sc.obstacles)} obstacles; wall {wall:.1f} s")
        print(f"  as given (paper's controller):   {rate('given')}")
        for a in attractors():
            print(f"  attractor {a!r} alone:{' ' * (12 - len(a))}{rate(f'alone_{a}')}")
        print(f"  armnav plan:                     {rate('plan')}")
        print(f"  plan time: median {np.median(times):.3f} s, 90% {np.quantile(times, 0.9):.3f} s, "
              f"max {times.max():.3f} s; trials median {int(np.median([r['trials'] for r in rows]))}, "
              f"auto landmarks median {np.median([r['auto'] for r in rows]):.0f}")
        used = {}
        for r in rows:
            used[r["attractor"]] = used.get(r["attractor"], 0) + 1
        print(f"  planned attractor: {used}; proof checks kept in every planned run: "
              f"{all(r['proof'] for r in rows)}")


if __name__ == "__main__":
    main()
