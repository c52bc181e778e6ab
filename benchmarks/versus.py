"""This tree against another commit (or checkout) of armnav, as ratios measured in one process.

    PYTHONPATH=src python benchmarks/versus.py 3b63127 [--rounds 150]
    PYTHONPATH=src python benchmarks/versus.py /path/to/other/src

The other tree's package (``git archive`` of the commit's ``src/armnav``, or the folder given) is
copied once per machine to ``~/.cache/armnav-versus/<name>/armnav_other`` (numba caches its
compiled code beside it, so the other tree compiles once) and imported beside this one: both
run in the same process under the same load of the (shared) machine; their measurements take
turns (this, other; then other, this: the second of a pair runs in caches the first warmed)
and the best of each is kept. Figures, each on the paper example (and on
examples/prismatic.toml where both trees load it): a full warm ``simulate`` (compiled Rodas4),
the kernel alone (the run's compiled Rodas4 calls, ``run_mode``, replayed with their recorded
arguments), the Python around it alone (``simulate`` with the kernel's calls answered from that
record), the kernel per RHS evaluation of that run, and the compiled RHS and state + Jacobian
(what each step's matrix is built from) per evaluation at the start. Ratio = other / this:
above 1, this tree is faster. The trees' APIs differ (3b63127's chain takes link lengths,
today's joint types and time): :class:`Tree` adapts to each.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import io
import os
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import numpy as np
from numba import njit

HERE = Path(__file__).resolve().parents[1]
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "armnav-versus"


def other_package(other: str) -> Path:
    """A folder holding ``armnav_other``: the commit's (or src folder's) package, copied once."""
    src = Path(other)
    if (src / "armnav" / "__init__.py").is_file():
        key = "src-" + hashlib.sha1(str(src.resolve()).encode()).hexdigest()[:12]
    else:
        sha = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--verify", f"{other}^{{commit}}"],
                             capture_output=True, text=True)
        if sha.returncode:
            raise SystemExit(f"versus: `{other}` is neither a src folder nor a commit of {HERE}")
        key = sha.stdout.strip()[:12]
        src = None
    root = CACHE / key
    pkg = root / "armnav_other"
    if not (pkg / "__init__.py").is_file():
        tmp = root.with_name(root.name + f".tmp{os.getpid()}")
        (tmp / "armnav_other").mkdir(parents=True, exist_ok=True)
        if src is None:
            tar = subprocess.run(["git", "-C", str(HERE), "archive", key, "src/armnav"], capture_output=True,
                                 check=True).stdout
            with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
                for m in tf.getmembers():
                    if m.isfile():
                        dest = tmp / "armnav_other" / Path(m.name).relative_to("src/armnav")
                        dest.parent.mkdir(parents=True, exist_ok=True)
                        dest.write_bytes(tf.extractfile(m).read())
        else:
            import shutil
            shutil.copytree(src / "armnav", tmp / "armnav_other", dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__"))
        if root.exists():
            import shutil
            shutil.rmtree(root)
        tmp.rename(root)
    return root


class Tree:
    """One armnav package (``armnav`` or ``armnav_other``) behind one interface."""

    def __init__(self, pkg):
        self.pkg = pkg
        name = pkg.__name__
        try:
            self.model_mod = importlib.import_module(name + ".run.model")
        except ImportError:
            self.model_mod = importlib.import_module(name + ".model")
        self.compose = importlib.import_module(name + ".terms.compose")
        self.timed = self.compose.rhs.py_func.__code__.co_varnames[0] == "t"   # rhs(t, q, ...) today

    def scenario(self, which: str):
        if which == "paper":
            return self.pkg.paper_example()
        return self.pkg.load_scenario(str(HERE / "examples" / "prismatic.toml"))

    def figures(self, sc) -> dict:
        """figure -> a function timing it once (ms, or ns per evaluation)."""
        C, m = self.compose, self.model_mod.Model.from_scenario(sc)
        n = m.n
        prm = C.mode_params(m, 1)
        tp, toff = m.term_params
        q = m.phi0.copy()
        px, py, tj, dtj, out = np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(n), np.empty(n)
        jx, jy, rj, w, cdt, hx = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(3)
        hmat, vmax = np.empty((n, n)), np.zeros(0)
        reps = 20_000
        if self.timed:
            gp, hb, yb = np.zeros((2, n + 1)), np.zeros((n + 1, 7)), np.empty((2, n + 1))
            rhs_loop, jac_loop = _loops_today(C)
            r_args = (reps, q, prm, m.fixed, m.jt, tp, toff, m.gain, vmax, px, py, tj, np.zeros(0), gp, out)
            j_args = (reps, q, prm, m.fixed, m.jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb,
                      hmat)
        else:
            rhs_loop, jac_loop = _loops_lengths(C)
            r_args = (reps, q, prm, m.lengths, tp, toff, m.gain, vmax, px, py, tj, np.zeros(0), out)
            j_args = (reps, q, prm, m.lengths, tp, toff, px, py, tj, dtj, jx, jy, rj, w, cdt, hx, hmat)
        rhs_loop(*r_args)
        jac_loop(*j_args)
        kern, run_mode, calls = self._kernel_calls(sc)
        nfev = sum(int(o[7]) for _, o in calls)

        def per_eval(loop, args):
            t = time.perf_counter()
            loop(*args)
            return (time.perf_counter() - t) / reps * 1e9

        def run():
            t = time.perf_counter()
            self.pkg.simulate(sc)
            return (time.perf_counter() - t) * 1e3

        def kernel():
            t = time.perf_counter()
            for a, _ in calls:
                run_mode(*a)
            return (time.perf_counter() - t) * 1e3

        def python():
            answers = iter([o for _, o in calls])
            kern.run_mode = lambda *args: next(answers)
            try:
                return run()
            finally:
                kern.run_mode = run_mode
        return {"simulate (ms)": run, "kernel (ms)": kernel, "Python (ms)": python,
                "kernel (ns/RHS eval)": lambda: kernel() * 1e6 / nfev,
                "RHS (ns/eval)": lambda: per_eval(rhs_loop, r_args),
                "state + Jacobian (ns/eval)": lambda: per_eval(jac_loop, j_args)}

    def _kernel_calls(self, sc):
        kern = self.model_mod.Model.from_scenario(sc).kernel
        calls, run_mode = [], kern.run_mode

        def record(*args):
            out = run_mode(*args)
            calls.append((args, out))
            return out
        kern.run_mode = record
        try:
            self.pkg.simulate(sc)
        finally:
            kern.run_mode = run_mode
        return kern, run_mode, calls


def _loops_today(C):
    rhs, state, jac = C.rhs, C.state, C.jacobian_state

    @njit(error_model="numpy", _nrt=False)   # the package's own flags (NRT on made an inlined `state` 2x slower)
    def rhs_loop(reps, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, out):
        acc = 0.0
        for _ in range(reps):
            q[0] += 1e-15   # keep the loop from being hoisted
            acc += rhs(0.0, q, prm, fixed, jt, tp, toff, gain, vmax, px, py, tj, nodtj, gp, out)[1]
        return acc

    @njit(error_model="numpy", _nrt=False)   # the package's own flags (NRT on made an inlined `state` 2x slower)
    def jac_loop(reps, q, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb, hmat):
        acc = 0.0
        for _ in range(reps):
            q[0] += 1e-15
            big_r = state(0.0, q, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp)[0]   # (R, margin[, B])
            acc += jac(0.0, q, big_r, prm, fixed, jt, tp, toff, px, py, tj, dtj, gp, jx, jy, rj, w, cdt, hx, hb, yb,
                       hmat, True)
        return acc
    return rhs_loop, jac_loop


def _loops_lengths(C):
    """3b63127's API: the chain is its link lengths, no time."""
    rhs, state, jfs, full = C.rhs, C.state, C.jac_from_state, C.full_hessian

    @njit(error_model="numpy", _nrt=False)   # the package's own flags (NRT on made an inlined `state` 2x slower)
    def rhs_loop(reps, q, prm, lengths, tp, toff, gain, vmax, px, py, tj, nodtj, out):
        acc = 0.0
        for _ in range(reps):
            q[0] += 1e-15
            acc += rhs(q, prm, lengths, tp, toff, gain, vmax, px, py, tj, nodtj, out)[1]
        return acc

    @njit(error_model="numpy", _nrt=False)   # the package's own flags (NRT on made an inlined `state` 2x slower)
    def jac_loop(reps, q, prm, lengths, tp, toff, px, py, tj, dtj, jx, jy, rj, w, cdt, hx, hmat):
        acc = 0.0
        for _ in range(reps):
            q[0] += 1e-15
            big_r = state(q, prm, lengths, tp, toff, px, py, tj, dtj)[0]
            c = jfs(q, big_r, prm, px, py, dtj, jx, jy, rj, w, cdt, hx)
            full(q, c, px, py, tp, toff, jx, jy, rj, tj, w, cdt, hx, hmat)
            acc += c
        return acc
    return rhs_loop, jac_loop


def compare(other: str, rounds: int = 150):
    """Best of ``rounds`` of every figure: (this, other, load average before, after), each a dict
    "scenario figure" -> value."""
    import armnav
    root = other_package(other)
    sys.path.insert(0, str(root))
    try:
        theirs_pkg = importlib.import_module("armnav_other")
        mine_t, theirs_t = Tree(armnav), Tree(theirs_pkg)
        mine, theirs = {}, {}
        for which in ("paper", "prismatic"):
            try:
                sc_theirs = theirs_t.scenario(which)
            except Exception:   # an older tree without prismatic joints: paper only
                continue
            for k, f in mine_t.figures(mine_t.scenario(which)).items():
                mine[f"{which} {k}"] = f
            for k, f in theirs_t.figures(sc_theirs).items():
                theirs[f"{which} {k}"] = f
        load0 = os.getloadavg()[0]
        best_mine = {k: np.inf for k in mine}
        best_theirs = dict(best_mine)
        for r in range(rounds):
            for k in mine:   # who goes first alternates: the second of a pair finds warmer caches
                pair = ((best_theirs, theirs), (best_mine, mine)) if r % 2 else ((best_mine, mine), (best_theirs, theirs))
                for best, figs in pair:
                    best[k] = min(best[k], figs[k]())
        return best_mine, best_theirs, load0, os.getloadavg()[0]
    finally:
        sys.path.remove(str(root))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", help="a commit of this repository (e.g. 3b63127) or another checkout's src folder")
    ap.add_argument("--rounds", type=int, default=150)
    args = ap.parse_args()
    mine, theirs, load0, load1 = compare(args.other, args.rounds)
    print(f"{'figure':<38} {'this':>9} {'other':>9}  other/this")
    for k in mine:
        print(f"{k:<38} {mine[k]:>9.3f} {theirs[k]:>9.3f}  {theirs[k] / mine[k]:.3f}")
    if "prismatic RHS (ns/eval)" in mine:
        for what in ("RHS (ns/eval)", "kernel (ns/RHS eval)"):
            print(f"this tree: prismatic / revolute, {what:<24} {mine[f'prismatic {what}'] / mine[f'paper {what}']:.3f}")
    print(f"load average (1 min) before / after: {load0:.2f} / {load1:.2f}; best of {args.rounds} rounds")


if __name__ == "__main__":
    main()
