"""armnav benchmarks: one command, ratios measured in the same run.

    PYTHONPATH=src python benchmarks/run.py [--quick]

Prints one table. Every time is the best of a few repeats (the machine is shared); every
figure that has a reference is given as a ratio to that reference, measured in this run.

    PYTHONPATH=src python benchmarks/run.py --baseline 3b63127 [--quick]   # a commit or a src folder

also compares this tree with another checkout (e.g. one from before a change: issue 18's
"no speed is lost"), in this process (``versus.py``): the compiled RHS per evaluation, a full
``simulate``, the kernel alone and the Python around it, for the paper example and its
prismatic variant, each as other / this (1 or more: this tree is no slower).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from numba import njit

import armnav
from armnav.studies.batch import simulate_many
from armnav.scenario.families import long_arm, paper_like
from armnav.core.lyapunov import joint_velocity
from armnav.run.model import Model
from armnav.terms import compose as C
from armnav.terms.compose import mode_params


def best(fn, repeat):
    out = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t)
    return out


@njit
def _rhs_loop(reps, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    acc = 0.0
    for _ in range(reps):
        phi[0] += 1e-15  # keep the loop from being hoisted
        acc += C.rhs(0.0, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[1]
    return acc


def per_eval(n, repeat=5):
    """Seconds per compiled RHS evaluation (timed inside compiled code), and per NumPy one."""
    model = Model.from_scenario(long_arm(n))
    phi, prm = model.phi0.copy(), mode_params(model, 1)
    ws = [np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0),   # a stage's RHS: no Hessian diagonal
          np.zeros((2, n + 1))]
    out = np.empty(n)
    reps = max(2000, 2_000_000 // n)
    tp, toff = model.term_params

    def compiled():
        _rhs_loop(reps, phi, prm, model.fixed, model.jt, tp, toff, model.gain, np.zeros(0), *ws, out)

    def numpy_rhs():
        for _ in range(200):
            joint_velocity(model, 1, phi)
    compiled()
    return best(compiled, repeat) / reps, best(numpy_rhs, 3) / 200


def first_run_seconds():
    """Import plus first compiled simulation in a fresh process (numba loads its cache)."""
    code = ("import time; t = time.perf_counter(); import armnav; "
            "armnav.simulate(armnav.paper_example(t_final=1.0)); print(time.perf_counter() - t)")
    env = dict(os.environ)
    src = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    warm = "import time; t = time.perf_counter(); import armnav, scipy.integrate; print(time.perf_counter() - t)"
    with_c = min(float(subprocess.check_output([sys.executable, "-c", code], env=env)) for _ in range(3))
    base = min(float(subprocess.check_output([sys.executable, "-c", warm], env=env)) for _ in range(3))
    return with_c, base


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer scenarios and repeats")
    ap.add_argument("--baseline", metavar="COMMIT", help="a commit (e.g. 3b63127) or another checkout's src folder: this tree against it")
    args = ap.parse_args()
    rows = []

    def row(name, value, unit, ref="", ratio=""):
        rows.append((name, value, unit, ref, ratio))
        print(f"{name:<46} {value:>12} {unit:<9} {ref:<28} {ratio}", flush=True)

    print(f"{'figure':<46} {'value':>12} {'unit':<9} {'compared with':<28} ratio")
    print("-" * 112)
    paper = armnav.paper_example()
    armnav.simulate(paper)  # compile / load cache
    t_auto = best(lambda: armnav.simulate(paper), 5 if args.quick else 10)
    t_scipy = best(lambda: armnav.simulate(paper, method="scipy"), 2 if args.quick else 3)
    ra, rs = armnav.simulate(paper), armnav.simulate(paper, method="scipy")
    row("paper example, auto (compiled Rodas4)", f"{t_auto * 1e3:.2f}", "ms", "method=scipy (LSODA)",
        f"{t_scipy / t_auto:.0f}x faster")
    row("paper example, method=scipy", f"{t_scipy * 1e3:.1f}", "ms")
    dsw = max(abs(a - b) / b for a, b in zip(ra.switch_times, rs.switch_times))
    dx = float(np.max(np.abs(ra.final_end_effector - rs.final_end_effector)) / np.max(np.abs(rs.final_end_effector)))
    row("  switch times, max relative difference", f"{dsw:.1e}", "", "scipy at the same rtol 1e-8")
    row("  final position, max relative difference", f"{dx:.1e}", "", "scipy at the same rtol 1e-8")
    row("  RHS evaluations auto / scipy", f"{ra.nfev}/{rs.nfev}", "")

    count = 200 if args.quick else 1000
    scs = paper_like(np.random.default_rng(1), count)
    simulate_many(scs[:8], workers=1)
    t1 = best(lambda: simulate_many(scs, workers=1), 1)
    tw = best(lambda: simulate_many(scs), 2)
    cores = len(os.sched_getaffinity(0))
    row(f"batch, {count} paper-like, workers=1", f"{count / t1:.0f}", "scen/s")
    row(f"batch, {count} paper-like, workers={cores}", f"{count / tw:.0f}", "scen/s", "workers=1", f"{t1 / tw:.2f}x")

    base_eval = None
    base_sim = None
    for n in (6, 24, 96, 384, 1000):
        ce, ne = per_eval(n)
        sc = long_arm(n)
        armnav.simulate(sc, t_final=0.01)
        ts = best(lambda: armnav.simulate(sc), 1 if n >= 384 or args.quick else 2)
        r = armnav.simulate(sc, t_final=0.01)
        base_eval = base_eval or ce
        base_sim = base_sim or ts
        row(f"n={n}: time per RHS evaluation", f"{ce * 1e6:.3f}", "us", "n=6 (linear: n/6)",
            f"{ce / base_eval:.1f} ({n / 6:.0f})")
        row(f"n={n}:   NumPy RHS (lyapunov.py)", f"{ne * 1e6:.1f}", "us", "compiled", f"{ne / ce:.0f}x slower")
        rr = armnav.simulate(sc)
        row(f"n={n}: simulation to t=500 ({rr.status})", f"{ts:.3f}", "s", "n=6", f"{ts / base_sim:.1f} ({rr.nfev} ev)")
    c, b = first_run_seconds()
    row("first run in a fresh process (import+cache+run)", f"{c:.2f}", "s", "import armnav+scipy only",
        f"+{c - b:.2f} s")
    if args.baseline:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from versus import compare
        rounds = 20 if args.quick else 100
        mine, theirs, load0, load1 = compare(args.baseline, rounds)
        for k in mine:
            row(f"vs baseline: {k}", f"{mine[k]:.3g}", "", f"baseline {theirs[k]:.3g}",
                f"{theirs[k] / mine[k]:.3f} (baseline/this)")
        if "prismatic RHS (ns/eval)" in mine:
            for what in ("RHS (ns/eval)", "kernel (ns/RHS eval)"):
                row(f"prismatic / revolute, {what}", f"{mine[f'prismatic {what}'] / mine[f'paper {what}']:.3f}", "",
                    "same n, all revolute")
        row("  load average before / after the comparison", f"{load0:.2f}/{load1:.2f}", "",
            f"best of {rounds} rounds")


if __name__ == "__main__":
    main()
