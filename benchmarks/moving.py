"""Moving obstacles (issue 19, MATH.md section 11): what they cost, and what the time-invariant
runs kept. Every figure is a ratio measured in this run.

    PYTHONPATH=src python benchmarks/moving.py [--baseline /path/to/other/src] [--quick]

1. With ``--baseline`` (a source tree from before moving obstacles, e.g. main's ``src``): the
   paper example's compiled RHS evaluation and whole runs (paper example; the paper example with
   the fixed obstacle of examples/obstacle.toml), this tree against the baseline, each in its own
   fresh process, alternated and best of several; and whether the samples are bit-identical.
   On a shared machine these cross-process ratios move by +-20% from run to run; 1b, in one
   process, compares the composition with and without the moving-obstacle term's slot.
2. The Rodas4 kernel on one mode with moving obstacles (a path with knots and a constant
   velocity): the error at t_end against a reference at rtol 1e-12, and the steps, with and
   without the df/dt part and with and without ending steps at the path's knots.
3. The moving-obstacle example: compiled against SciPy (time, switch times, clearance).
4. The paper's RK4 with a moving obstacle: the cost of its check that no step jumps a link over
   an obstacle (``problem.jumped``, MATH.md section 11), with / without it, in one process.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import hashlib, json, sys, time
import numpy as np
from numba import njit
import armnav
from armnav.run.model import Model
from armnav.terms import compose as C
reps, repeat = int(sys.argv[1]), int(sys.argv[2])

@njit
def loop(reps, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
    acc = 0.0
    for _ in range(reps):
        phi[0] += 1e-15
        acc += C.rhs(0.0, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[1]
    return acc

out = {}
for name in ("paper", "obstacle"):
    sc = armnav.load_scenario(f"{sys.argv[3]}/examples/{name}.toml")
    m = Model.from_scenario(sc)
    n = m.n
    phi, prm = m.phi0.copy(), C.mode_params(m, 1)
    tp, toff = m.term_params
    ws = [np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1))]
    loop(10, phi, prm, m.fixed, m.jt, tp, toff, m.gain, np.zeros(0), *ws, np.empty(n))
    best_rhs = best_run = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        loop(reps, phi, prm, m.fixed, m.jt, tp, toff, m.gain, np.zeros(0), *ws, np.empty(n))
        best_rhs = min(best_rhs, (time.perf_counter() - t0) / reps)
    r = armnav.simulate(sc, method="compiled")
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = armnav.simulate(sc, method="compiled")
        best_run = min(best_run, time.perf_counter() - t0)
    h = hashlib.sha1(np.ascontiguousarray(r.t).tobytes() + np.ascontiguousarray(r.angles).tobytes()).hexdigest()
    out[name] = {"rhs": best_rhs, "run": best_run, "hash": h, "nfev": r.nfev, "switch": r.switch_times}
print(json.dumps(out))
"""


def baseline_table(baseline: str, rounds: int, reps: int, repeat: int) -> None:
    trees = {"this": str(ROOT / "src"), "baseline": baseline}
    got = {k: [] for k in trees}
    for _ in range(rounds):   # alternated, so that a change of load hits both
        for k, src in trees.items():
            env = dict(os.environ, PYTHONPATH=src)
            res = subprocess.run([sys.executable, "-c", CHILD, str(reps), str(repeat), str(ROOT)], env=env,
                                 capture_output=True, text=True, check=True)
            got[k].append(json.loads(res.stdout.strip().splitlines()[-1]))
    print(f"1. time-invariant runs, this tree / baseline ({baseline}), best of {rounds} x {repeat}")
    print(f"   {'scenario':<10} {'RHS eval':>9} {'run t=500':>10} {'bit-identical':>14}")
    for name in ("paper", "obstacle"):
        b = {k: min(g[name]["rhs"] for g in got[k]) for k in trees}
        r = {k: min(g[name]["run"] for g in got[k]) for k in trees}
        same = got["this"][0][name]["hash"] == got["baseline"][0][name]["hash"]
        print(f"   {name:<10} {b['this'] / b['baseline']:>9.3f} {r['this'] / r['baseline']:>10.3f} {str(same):>14}"
              f"   ({b['baseline'] * 1e9:.0f} ns, {r['baseline'] * 1e3:.1f} ms baseline)")


def slot_table(repeat: int) -> None:
    """In one process (steadier than across processes on a shared machine): the composition
    with the moving-obstacle term's slot against one built without it (``kernels.build``)."""
    from numba import njit

    import armnav
    from armnav.integrators.kernels import build
    from armnav.run.model import Model
    from armnav.terms import TERMS
    without = tuple(t for t in TERMS if t.name != "moving_obstacles")
    comps = {"with": (build(TERMS)[0], TERMS), "without": (build(without)[0], without)}

    def make(c):
        @njit
        def loop(reps, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out):
            acc = 0.0
            for _ in range(reps):
                phi[0] += 1e-15
                acc += c.rhs(0.0, phi, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, dtj, gp, out)[1]
            return acc
        return loop

    print(f"\n1b. the moving-obstacle term's slot, in one process: with / without it, best of {repeat}")
    print(f"   {'scenario':<10} {'RHS eval':>9} {'run t=500':>10}")
    for name in ("paper", "obstacle"):
        sc = armnav.load_scenario(ROOT / "examples" / f"{name}.toml")
        rhs, run = {}, {}
        loops = {}
        for key, (c, terms) in comps.items():
            m = Model.from_scenario(sc, terms=terms)
            n = m.n
            tp, toff = m.term_params
            args = (m.phi0.copy(), c.mode_params(m, 1), m.fixed, m.jt, tp, toff, m.gain, np.zeros(0),
                    np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1)), np.empty(n))
            loops[key] = (make(c), args, terms)
            loops[key][0](10, *args)
            armnav.simulate(sc, terms=terms, t_final=1.0)
            rhs[key] = run[key] = np.inf
        for _ in range(repeat):
            for key, (loop, args, terms) in loops.items():
                t0 = time.perf_counter()
                loop(200_000, *args)
                rhs[key] = min(rhs[key], time.perf_counter() - t0)
                t0 = time.perf_counter()
                armnav.simulate(sc, terms=terms)
                run[key] = min(run[key], time.perf_counter() - t0)
        print(f"   {name:<10} {rhs['with'] / rhs['without']:>9.3f} {run['with'] / run['without']:>10.3f}")


def kernel_ab_table(baseline: str, repeat: int) -> None:
    """In one process: the baseline's Rodas4 kernel source (compiled here against this tree's
    composition without the moving-obstacle slot, as the baseline had it) against this tree's
    kernel and composition, on mode 5 of each example from its start to t = 500 (thousands of
    steps), and whether both take the same steps."""
    import importlib.util

    import armnav
    from armnav.integrators.kernels import build
    from armnav.run.model import Model
    from armnav.terms import TERMS
    from armnav.integrators.base import KernelInputs
    from armnav.terms.compose import mode_params
    without = tuple(t for t in TERMS if t.name != "moving_obstacles")
    comp_old = build(without)[0]
    spec = importlib.util.spec_from_file_location("baseline_rodas_kernel",
                                                  Path(baseline) / "armnav" / "integrators" / "_rodas_kernel.py")
    old = importlib.util.module_from_spec(spec)
    old.__dict__.update({"_COMPOSE": comp_old, "_CACHE": False})
    spec.loader.exec_module(old)
    print(f"\n1c. the Rodas4 kernel in one process: this tree / the baseline's source, mode 5 to t = 500, best of {repeat}")
    for name in ("paper", "obstacle"):
        sc = armnav.load_scenario(ROOT / "examples" / f"{name}.toml")
        active = np.array([False, True, False])
        calls = {}
        for key, (k, terms, extra) in {"this": (build(TERMS)[1], TERMS, (False, np.zeros(0))),
                                       "baseline": (old, without, ())}.items():
            m = Model.from_scenario(sc, terms=terms)
            tp, toff = m.term_params
            inputs = (mode_params(m, 5), np.zeros(5), m.fixed, m.jt, tp, toff, m.gain, np.zeros(0), active, active)
            if key == "this":   # this tree's kernel takes them as one record
                inputs = (KernelInputs(*inputs),)
            args = inputs + (0.0, m.phi0.copy(), 500.0, 1e-8, 1e-10, False, 10**7, 0.0) + extra
            calls[key] = (k, args)
        best = {key: np.inf for key in calls}
        outs = {key: k.run_mode(*args) for key, (k, args) in calls.items()}
        for _ in range(repeat):
            for key, (k, args) in calls.items():
                t0 = time.perf_counter()
                for _ in range(20):
                    k.run_mode(*args)
                best[key] = min(best[key], (time.perf_counter() - t0) / 20)
        same = np.array_equal(outs["this"][0], outs["baseline"][0]) and np.array_equal(outs["this"][1],
                                                                                         outs["baseline"][1])
        print(f"   {name:<10} {best['this'] / best['baseline']:.3f}  ({len(outs['this'][2])} steps, "
              f"{best['baseline'] * 1e3:.1f} ms baseline; same steps and states: {same})")


def kernel_table(quick: bool) -> None:
    import armnav
    from armnav import Obstacle
    from armnav.integrators.base import KernelInputs
    from armnav.terms.compose import mode_params
    sc = armnav.paper_example(t_final=6.0).replace(obstacles=(
        Obstacle(radius=0.8, center=None, path=((0.0, 12.0, 12.0), (1.0, 9.0, 10.5), (3.0, 8.0, 13.0),
                                                (4.5, 10.0, 15.0))),
        Obstacle(center=(16.0, 2.0), radius=0.6, velocity=(-0.5, 0.2))))
    model = armnav.Model.from_scenario(sc)
    k = model.kernel
    tp, toff = model.term_params
    active = np.array([False, True, False])
    args = (KernelInputs(mode_params(model, 5), np.zeros(5), model.fixed, model.jt, tp, toff, model.gain, np.zeros(0),
                         active, active),)
    breaks = model.time_breaks
    t_end = 6.0

    def run(rtol, dfdt, stops, repeat=3):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = k.run_mode(*args, 0.0, model.phi0.copy(), t_end, rtol, rtol * 1e-2, False, 10**7, 0.0, dfdt,
                             breaks if stops else np.zeros(0))
            best = min(best, time.perf_counter() - t0)
        return out, best

    ref = run(1e-12, True, True, 1)[0][1][-1]
    print("\n2. Rodas4 on mode 5 of the paper example, t in [0, 6], a path obstacle (knots at 1, 3, 4.5) and a")
    print("   constant-velocity one: error |y(6) - ref|_inf (ref: rtol 1e-12, df/dt and stops), accepted steps,")
    print("   RHS evaluations, time relative to the first row")
    for rtol in ((1e-8,) if quick else (1e-6, 1e-8, 1e-10)):
        base = None
        for dfdt, stops in ((True, True), (True, False), (False, True), (False, False)):
            out, sec = run(rtol, dfdt, stops)
            base = base or sec
            err = float(np.max(np.abs(out[1][-1] - ref)))
            print(f"   rtol {rtol:.0e}  df/dt {'on ' if dfdt else 'off'}  stops at knots {'on ' if stops else 'off'}"
                  f"  error {err:9.2e}  steps {len(out[2]):6d}  nfev {int(out[7]):7d}  time {sec / base:5.2f}")


def example_table() -> None:
    import armnav
    sc = armnav.load_scenario(ROOT / "examples" / "moving_obstacle.toml")
    runs = {}
    for method in ("compiled", "scipy"):
        armnav.simulate(sc, method=method, t_final=1.0)
        t0 = time.perf_counter()
        runs[method] = (armnav.simulate(sc, method=method), time.perf_counter() - t0)
    (a, ta), (b, tb) = runs["compiled"], runs["scipy"]
    print("\n3. examples/moving_obstacle.toml to t = 100: compiled / scipy")
    print(f"   time {ta / tb:.3f} ({ta * 1e3:.0f} ms / {tb * 1e3:.0f} ms), nfev {a.nfev} / {b.nfev}, status {a.status} / "
          f"{b.status}")
    print(f"   switch times differ by {np.max(np.abs(np.subtract(a.switch_times, b.switch_times))):.2e}, min clearance "
          f"{a.min_clearance:.6f} / {b.min_clearance:.6f}, proof {a.proof_ok} / {b.proof_ok}")


def rk4_jump_table(repeat: int) -> None:
    import armnav
    from armnav import Obstacle
    from armnav.core.closed_loop import ModeDynamics
    sc = armnav.paper_example(t_final=0.3).replace(
        obstacles=(Obstacle(center=(16.0, 9.0), radius=0.8, velocity=(-1.0, 0.0)),))
    checked = ModeDynamics.jumped
    best = {"with": np.inf, "without": np.inf}
    same = True
    ref = None
    armnav.simulate(sc, method="rk4", dt=1e-4, t_final=0.01)
    try:
        for _ in range(repeat):
            for label in best:
                ModeDynamics.jumped = checked if label == "with" else (lambda self, *a, **kw: None)
                t0 = time.perf_counter()
                res = armnav.simulate(sc, method="rk4", dt=1e-4)
                best[label] = min(best[label], time.perf_counter() - t0)
                ref = res.angles if ref is None else ref
                same = same and np.array_equal(ref, res.angles)
    finally:
        ModeDynamics.jumped = checked
    print(f"\n4. rk4 (dt = 1e-4, 3000 steps) with a moving obstacle: with / without the jump check, best of {repeat}")
    print(f"   time {best['with'] / best['without']:.3f} ({best['with'] * 1e3:.0f} ms / {best['without'] * 1e3:.0f} ms), "
          f"samples identical: {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="the src folder of a tree from before moving obstacles")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    if a.baseline:
        baseline_table(a.baseline, 2 if a.quick else 6, 400_000, 3 if a.quick else 7)
    slot_table(3 if a.quick else 9)
    if a.baseline:
        kernel_ab_table(a.baseline, 3 if a.quick else 9)
    kernel_table(a.quick)
    example_table()
    rk4_jump_table(2 if a.quick else 5)


if __name__ == "__main__":
    main()
