"""Many runs at once: :func:`simulate_many` spreads scenarios over processes, in order."""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

from .simulate import simulate


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _run_chunk(args):
    scenarios, kwargs = args
    return [simulate(sc, **kwargs) for sc in scenarios]


def _context():
    import multiprocessing as mp
    # fork shares the already imported (and compiled) modules; elsewhere, spawn
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def simulate_many(scenarios, workers: int | None = None, **simulate_kwargs) -> list:
    """``[simulate(sc, **simulate_kwargs) for sc in scenarios]``, on ``workers`` processes.

    Results come back in the order of ``scenarios``. ``workers=None`` uses every core this
    process may run on; ``workers=1`` runs in this process. Each worker runs whole
    simulations (the compiled path, under ``method="auto"``), so there is no Python loop
    per step; scenarios go out in chunks, a few per worker, to keep the traffic small.
    Invalid input raises as :func:`simulate` does.
    """
    scenarios = list(scenarios)
    if workers is None:
        workers = _cores()
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"`workers` must be a positive integer or None, got {workers!r}")
    workers = min(workers, max(1, len(scenarios)))
    if workers == 1:
        return _run_chunk((scenarios, simulate_kwargs))
    if scenarios:
        # compile (or load from the cache) once here, before the workers are forked
        from .integrators.compiled import supports
        if supports(scenarios[0]) is None:
            from .integrators import _rodas_kernel  # noqa: F401
    n_chunks = min(len(scenarios), 4 * workers)
    size = -(-len(scenarios) // n_chunks)
    chunks = [(scenarios[i:i + size], simulate_kwargs) for i in range(0, len(scenarios), size)]
    with ProcessPoolExecutor(max_workers=workers, mp_context=_context()) as pool:
        out = []
        for part in pool.map(_run_chunk, chunks):
            out.extend(part)
    return out
