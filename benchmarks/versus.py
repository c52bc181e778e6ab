"""This tree against another checkout of armnav, as ratios measured in the same run.

    PYTHONPATH=src python benchmarks/versus.py /path/to/other/src [--rounds 3]

Each figure is measured in fresh processes taking turns (this tree, the other, this tree, ...),
the best of each kept, so both see the same load of the (shared) machine. Figures: the
compiled RHS per evaluation (the paper example and its prismatic variant,
examples/prismatic.toml), and a full ``armnav.simulate`` of each (compiled Rodas4, warm).
Ratio = other / this: above 1, this tree is faster.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r'''
import json, sys, time
import numpy as np
from numba import njit
import armnav
from armnav.model import Model
from armnav.terms import compose as C

@njit
def loop(reps, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    acc = 0.0
    for _ in range(reps):
        phi[0] += 1e-15
        acc += C.rhs(0.0, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[1]
    return acc

def best(fn, k):
    out = float("inf")
    for _ in range(k):
        t = time.perf_counter(); fn(); out = min(out, time.perf_counter() - t)
    return out

res = {}
for name, sc in (("paper", armnav.paper_example()), ("prismatic", armnav.load_scenario(sys.argv[1]))):
    m = Model.from_scenario(sc)
    n = m.n
    phi, prm = m.phi0.copy(), C.mode_params(m, 1)
    tp, toff = m.term_params
    ws = (np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1)))
    out = np.empty(n)
    reps = 300_000
    run = lambda: loop(reps, phi, prm, m.fixed, m.jt, tp, toff, m.gain, np.zeros(0), *ws, out)
    run()
    res[name + " RHS (ns/eval)"] = best(run, 5) / reps * 1e9
    armnav.simulate(sc)
    res[name + " simulate (ms)"] = best(lambda: armnav.simulate(sc), 7) * 1e3
print(json.dumps(res))
'''


def measure(src: str, scenario: str) -> dict:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.check_output([sys.executable, "-c", CHILD, scenario], env=env, text=True)
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", help="the other checkout's src folder (e.g. ../main/src)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    here = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    scenario = os.path.join(os.path.dirname(here), "examples", "prismatic.toml")
    mine: dict = {}
    theirs: dict = {}
    for _ in range(args.rounds):
        for src, acc in ((here, mine), (args.other, theirs)):
            for k, v in measure(src, scenario).items():
                acc[k] = min(acc.get(k, float("inf")), v)
    print(f"{'figure':<32} {'this':>10} {'other':>10}  ratio other/this")
    for k in mine:
        print(f"{k:<32} {mine[k]:>10.2f} {theirs[k]:>10.2f}  {theirs[k] / mine[k]:.3f}")


if __name__ == "__main__":
    main()
