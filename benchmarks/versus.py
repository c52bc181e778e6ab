"""This tree against another checkout of armnav, as ratios measured in one process.

    PYTHONPATH=src python benchmarks/versus.py /path/to/other/src [--rounds 100]

The other checkout's package is copied to a temporary folder as ``armnav_other`` and imported
beside this one, so both run in the same process under the same load of the (shared)
machine; their measurements take turns (this, other; then other, this: the second of a pair
runs in caches the first warmed) and the best of each is kept. Figures: the compiled RHS per
evaluation (the paper example, and its prismatic variant examples/prismatic.toml), a full
warm ``simulate`` of each (compiled Rodas4), the kernel alone (the same run's compiled Rodas4
calls, ``run_mode``, replayed with their recorded arguments; also per RHS evaluation of that
run) and the Python around it alone (``simulate`` with the kernel's calls answered from that
record). Ratio = other / this: above 1, this tree is faster. Last, this tree's prismatic
variant against its own all-revolute paper arm (the same n = 6), per evaluation.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time

import numpy as np
from numba import njit


def _loop_for(compose):
    rhs = compose.rhs

    @njit
    def loop(reps, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
        acc = 0.0
        for _ in range(reps):
            phi[0] += 1e-15   # keep the loop from being hoisted
            acc += rhs(0.0, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[1]
        return acc
    return loop


def _kernel_calls(pkg, sc):
    """(kernel module, its run_mode, [(args, output)]) of every compiled Rodas4 call that one
    ``simulate(sc)`` makes."""
    model_mod = importlib.import_module(pkg.__name__ + ".model")
    kern = model_mod.Model.from_scenario(sc).kernel
    calls, run_mode = [], kern.run_mode

    def record(*args):
        out = run_mode(*args)
        calls.append((args, out))
        return out
    kern.run_mode = record
    try:
        pkg.simulate(sc)
    finally:
        kern.run_mode = run_mode
    return kern, run_mode, calls


def _python_only(pkg, sc, kern, run_mode, calls):
    """Milliseconds of one ``simulate(sc)`` with the kernel's calls answered from the record
    (the same outputs, in order): the Python around the kernel, alone."""
    answers = iter([out for _, out in calls])
    kern.run_mode = lambda *args: next(answers)
    try:
        t = time.perf_counter()
        pkg.simulate(sc)
        return (time.perf_counter() - t) * 1e3
    finally:
        kern.run_mode = run_mode


def _figures(pkg, scenario_path):
    """name -> a function timing one measurement (seconds per unit), for package pkg."""
    model_mod = importlib.import_module(pkg.__name__ + ".model")
    compose = importlib.import_module(pkg.__name__ + ".terms.compose")
    loop = _loop_for(compose)
    out = {}
    for name, sc in (("paper", pkg.paper_example()), ("prismatic", pkg.load_scenario(scenario_path))):
        m = model_mod.Model.from_scenario(sc)
        n = m.n
        phi, prm = m.phi0.copy(), compose.mode_params(m, 1)
        tp, toff = m.term_params
        ws = (np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1)))
        vec = np.empty(n)
        reps = 50_000
        args = (reps, phi, prm, m.fixed, m.jt, tp, toff, m.gain, np.zeros(0), *ws, vec)
        loop(*args)
        pkg.simulate(sc)

        def rhs(args=args):
            t = time.perf_counter()
            loop(*args)
            return (time.perf_counter() - t) / reps * 1e9

        def run(sc=sc):
            t = time.perf_counter()
            pkg.simulate(sc)
            return (time.perf_counter() - t) * 1e3
        kern, run_mode, calls = _kernel_calls(pkg, sc)

        def kernel(run_mode=run_mode, calls=calls):
            t = time.perf_counter()
            for a, _ in calls:
                run_mode(*a)
            return (time.perf_counter() - t) * 1e3

        def python(sc=sc, kern=kern, run_mode=run_mode, calls=calls):
            return _python_only(pkg, sc, kern, run_mode, calls)
        kernel.nfev = sum(int(o[7]) for _, o in calls)   # the run's RHS evaluations
        out[f"{name} RHS (ns/eval)"] = rhs
        out[f"{name} simulate (ms)"] = run
        out[f"{name} kernel (ms)"] = kernel
        out[f"{name} Python (ms)"] = python
    return out


def compare(other_src, rounds=100):
    """Best of ``rounds`` of every figure, this tree (the ``armnav`` imported) and the checkout
    at other_src (its src folder), taking turns in this process: (this, other, load average
    before, after), the first two dicts figure -> value."""
    import armnav
    tmp = tempfile.mkdtemp(prefix="armnav-versus-")
    try:
        shutil.copytree(os.path.join(other_src, "armnav"), os.path.join(tmp, "armnav_other"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        sys.path.insert(0, tmp)
        other = importlib.import_module("armnav_other")
        scenario = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples",
                                "prismatic.toml")
        mine, theirs = _figures(armnav, scenario), _figures(other, scenario)
        load0 = os.getloadavg()[0]
        best_mine = {k: np.inf for k in mine}
        best_theirs = dict(best_mine)
        for r in range(rounds):
            for k in mine:   # who goes first alternates: the second of a pair finds warmer caches
                if r % 2:
                    best_theirs[k] = min(best_theirs[k], theirs[k]())
                    best_mine[k] = min(best_mine[k], mine[k]())
                else:
                    best_mine[k] = min(best_mine[k], mine[k]())
                    best_theirs[k] = min(best_theirs[k], theirs[k]())
        for best, figs in ((best_mine, mine), (best_theirs, theirs)):   # the kernel per RHS evaluation
            for k in [k for k in figs if k.endswith("kernel (ms)")]:
                best[k.replace("(ms)", "(ns/eval)")] = best[k] * 1e6 / figs[k].nfev
        return best_mine, best_theirs, load0, os.getloadavg()[0]
    finally:
        if tmp in sys.path:
            sys.path.remove(tmp)
        shutil.rmtree(tmp, ignore_errors=True)


def in_tree(best):
    """This tree's prismatic variant against its own all-revolute arm of the same n (the paper
    example): (figure, ratio prismatic / revolute) per evaluation, the RHS alone and the kernel
    (Jacobians, solves and events included) per RHS evaluation."""
    return [(f"prismatic / revolute, {what}", best[f"prismatic {what}"] / best[f"paper {what}"])
            for what in ("RHS (ns/eval)", "kernel (ns/eval)")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", help="the other checkout's src folder (e.g. ../main/src)")
    ap.add_argument("--rounds", type=int, default=100)
    args = ap.parse_args()
    mine, theirs, load0, load1 = compare(args.other, args.rounds)
    print(f"{'figure':<28} {'this':>9} {'other':>9}  other/this")
    for k in mine:
        print(f"{k:<28} {mine[k]:>9.2f} {theirs[k]:>9.2f}  {theirs[k] / mine[k]:.3f}")
    for name, ratio in in_tree(mine):
        print(f"this tree: {name:<44} {ratio:.3f}")
    print(f"load average (1 min) before / after: {load0:.2f} / {load1:.2f}; best of {args.rounds} rounds")


if __name__ == "__main__":
    main()
