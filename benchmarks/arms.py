"""Several arms (MATH.md section 11): what a run of K arms costs against one arm's.

    PYTHONPATH=src python benchmarks/arms.py [--quick]

The baseline is the paper example (one 6-link arm), run in this process; the cases are that
arm with its mirror image (two 6-link arms whose workspaces overlap), and 2, 3 and 4 copies of
a 6-link arm side by side, each with its own target. Every time is the best of a few repeats
after a warm-up run (compiles excluded), printed as a ratio to the baseline, with the
composite's evaluations of the right-hand side (the arm-pair terms grow as K^2 n^2).
"""

from __future__ import annotations

import argparse
import math
import time

import armnav
from armnav.arms.scenario import parse_arms


def best(fn, repeat):
    out = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        out = min(out, time.perf_counter() - t)
    return out, res


def mirrored_pair():
    """The paper's arm and its mirror image about x = 17.5 (bases 25 apart, reaches 25.2)."""
    d = armnav.paper_example().to_dict()
    one = dict(d["arm"], gain=d["control"]["gain"], landmarks=d["landmarks"], target=d["target"], link_radius=0.1)
    mir = lambda p: [35.0 - p[0], p[1]]   # noqa: E731
    two = dict(one, base=mir(one["base"]),
               initial_angles=[math.pi - one["initial_angles"][0]] + [-x for x in one["initial_angles"][1:]],
               landmarks=[dict(lm, center=mir(lm["center"])) for lm in d["landmarks"]],
               target=dict(d["target"], center=mir(d["target"]["center"])))
    ctl = {k: v for k, v in d["control"].items() if k != "gain"}
    return parse_arms({"arms": [one, two], "control": ctl, "simulation": d["simulation"]})


def row(k):
    """k six-link arms in a row, 3 apart, each reaching up to its own target."""
    arms = [{"base": [3.0 * a, 0.0], "lengths": [0.5] * 6, "initial_angles": [1.2, 0.4, 0.3, 0.2, 0.1, 0.1],
             "link1_limit": 0.2, "joint_max": 2.6, "link_radius": 0.05, "gain": 5.0,
             "target": {"center": [3.0 * a + 0.8, 2.2], "radius": 0.1, "eta": 0.1}} for a in range(k)]
    return parse_arms({"arms": arms, "control": {"xi": 0.01, "tau": 1e-4, "arm_beta": 0.01},
                       "simulation": {"t_final": 50.0}})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    repeat = 2 if ap.parse_args().quick else 5
    base = armnav.paper_example()
    armnav.simulate(base)
    t1, r1 = best(lambda: armnav.simulate(base), repeat)
    print(f"{'case':34s} {'status':8s} {'evals':>7s} {'run / one arm':>14s}")
    print(f"{'one 6-link arm (paper example)':34s} {r1.status!s:8s} {r1.nfev:7d} {1.0:14.2f}")
    one_row = row(1)
    armnav.simulate(one_row)
    t_row, r_row = best(lambda: armnav.simulate(one_row), repeat)
    cases = [("paper arm + its mirror (2 x 6)", mirrored_pair(), t1)]
    cases += [(f"{k} six-link arms in a row", row(k), t_row) for k in (2, 3, 4)]
    print(f"{'one six-link arm of the row':34s} {r_row.status!s:8s} {r_row.nfev:7d} {t_row / t1:14.2f}")
    for name, sc, ref in cases:
        armnav.simulate(sc)   # compiles on the first call
        t, r = best(lambda: armnav.simulate(sc), repeat)
        print(f"{name:34s} {r.status!s:8s} {r.nfev:7d} {t / t1:14.2f}   ({t / ref:.2f} x its one-arm case)")


if __name__ == "__main__":
    main()
