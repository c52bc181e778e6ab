"""Compile, once, what armnav's commands call, so that their first run loads machine code.

numba compiles on first call and keeps the code in its cache beside the sources (keyed by
each source file's content, the Python and numba versions and the CPU). ``pip install .``
runs this at build time (``setup.py``), so the installed package ships its cache and the first
``armnav run`` starts as fast as any later one; from a wheel built elsewhere (another CPU, or
another numba) numba simply compiles on first use, as it would without it. By hand::

    python -m armnav.warmup          # e.g. after installing a wheel built on another machine

Each step runs the command's own code on a small input (the paper's example, a short time),
so the signatures compiled are exactly the ones the commands use; a step whose optional
dependency is missing is skipped.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def _steps(out: Path):
    from .cli.commands import main

    def cli(*argv):
        def step():
            if main(list(argv) + ["--out", str(out / argv[0])]) not in (0, 1):
                raise RuntimeError(f"`armnav {' '.join(argv)}` failed")
        return step

    def track():
        import numpy as np
        from .physics._track import NACC, demand, track
        v = np.zeros(2)
        acc = np.zeros(NACC)
        demand(v, v.copy(), np.ones(2), np.ones(2), acc)
        track(v, v.copy(), v.copy(), np.ones(2), np.ones(2), acc, np.zeros(2), True)

    def moving():
        from .scenario.schema import Obstacle
        from .scenario.examples import paper_example
        from .run.driver import simulate
        simulate(paper_example(t_final=0.05).replace(obstacles=(
            Obstacle(center=(16.0, 2.0), radius=0.6, velocity=(-0.5, 0.2)),)))

    return [
        ("run (the Rodas4 kernel)", cli("run", "--no-plots", "--no-progress")),
        ("run with a moving obstacle (the kernel's time-dependent specialization)", moving),
        ("run --method scipy (the NumPy-facing math)", cli("run", "--no-plots", "--no-progress", "--method", "scipy")),
        ("sweep", cli("sweep", "--samples", "2", "--workers", "1", "--t-final", "0.5", "--no-plots")),
        ("physics (its bookkeeping)", track),
    ]


def warm(verbose: bool = True) -> list[str]:
    """Run every step; returns the names of the steps that failed (their code then compiles
    on first use instead)."""
    import contextlib
    import io
    failed = []
    with tempfile.TemporaryDirectory(prefix="armnav-warmup-") as tmp:
        for name, step in _steps(Path(tmp)):
            start = time.perf_counter()
            sink = io.StringIO()
            try:
                with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
                    step()
            except Exception as exc:  # noqa: BLE001 - a missing optional dependency: skip the step
                failed.append(name)
                if verbose:
                    print(f"armnav warmup: {name}: skipped ({type(exc).__name__}: {exc})"[:300], file=sys.stderr)
                continue
            if verbose:
                print(f"armnav warmup: {name}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return failed


if __name__ == "__main__":
    warm()
