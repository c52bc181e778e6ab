"""Many runs at once: :func:`simulate_many` spreads scenarios over processes, in order."""

from __future__ import annotations

import os
import pickle
import tempfile

from .errors import ScenarioError
from .simulate import check, simulate
from .status import message as status_message


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _run_chunk(args):
    scenarios, kwargs = args
    return [_run_one(sc, kwargs) for sc in scenarios]


def _run_one(sc, kwargs):
    """simulate(sc), or a ``failed`` Result with the error's message if the run raised."""
    try:
        return simulate(sc, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the batch goes on; the message says what happened
        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return _failed(sc, kwargs, status_message("failed_raised", error=error), error)


def _failed(sc, kwargs, message, error=None):
    from .outcome import failed_result
    return failed_result(sc, kwargs.get("method") or sc.simulation.method, message, error or message)


def validate(scenarios, simulate_kwargs) -> None:
    """What simulate() checks before any work, for every item first: the error names the index."""
    import inspect
    unknown = sorted(set(simulate_kwargs) - set(inspect.signature(check).parameters) - {"scenario"})
    if unknown:
        raise TypeError(f"simulate_many: simulate() has no option {', '.join(map(repr, unknown))}")
    for i, sc in enumerate(scenarios):
        try:
            check(sc, **simulate_kwargs)
        except ScenarioError as exc:
            raise ScenarioError(f"scenarios[{i}]: {exc}") from None
        except TypeError as exc:
            raise TypeError(f"scenarios[{i}]: {exc}") from None


def _context():
    import multiprocessing as mp
    # fork shares the already imported (and compiled) modules, and the scenarios; elsewhere, spawn
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


class _Queue:
    """Chunk indices lo..hi-1 shared between processes: workers take from the front, the
    parent from the back, so the split follows the actual speeds."""

    def __init__(self, ctx, n):
        self.lock = ctx.Lock()
        self.ends = ctx.RawArray("q", [0, n])

    def take(self, front: bool):
        with self.lock:
            lo, hi = self.ends
            if lo >= hi:
                return None
            if front:
                self.ends[0] = lo + 1
                return lo
            self.ends[1] = hi - 1
            return hi - 1


def _worker(queue, chunks, folder):
    """A forked worker: simulate chunks from the front, each pickled into its own file."""
    while (i := queue.take(front=True)) is not None:
        try:
            out = (True, _run_chunk(chunks[i]))
        except BaseException as exc:  # noqa: BLE001 - re-raised by the parent
            out = (False, exc)
        try:
            data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - an exception that does not pickle
            out = (False, RuntimeError(f"a simulate_many worker failed: {out[1]!r} ({exc})"))
            data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        path = os.path.join(folder, f"{i}.pkl")
        with open(path + ".part", "wb") as f:
            f.write(data)
        os.replace(path + ".part", path)
        if not out[0]:
            return


def simulate_many(scenarios, workers: int | None = None, **simulate_kwargs) -> list:
    """``[simulate(sc, **simulate_kwargs) for sc in scenarios]``, on ``workers`` processes.

    Each worker runs whole simulations (the compiled path, under ``method="auto"``), so there
    is no Python loop per step. This process is one of the workers: ``workers - 1`` are
    forked, they share the scenarios and take chunks from the front while this process takes
    them from the back; their results come back as one pickle file per chunk (no feeder
    threads that would need this busy process's attention). Without fork (Windows), a process
    pool of ``workers``.

    Every item is checked first, as ``simulate`` checks its input: an invalid one raises
    ScenarioError (or TypeError) naming its index, before any run. A run that fails later
    (it raised, or its worker process died) is a ``failed`` Result in its place, with the
    message; the other results are kept. KeyboardInterrupt still ends the batch.

    Parameters
    ----------
    scenarios : iterable of Scenario
        The scenarios to run.
    workers : int, optional
        Processes to use, this one included; by default every core this process may run on.
        ``1`` runs everything here. Constraint: >= 1.
    **simulate_kwargs
        Passed to every [`simulate`][armnav.simulate.simulate] call (``t_final=``,
        ``method=``, ``t_eval=``, ...).

    Returns
    -------
    list of Result
        One result per scenario, in the order of ``scenarios``.

    Raises
    ------
    ValueError
        ``workers`` is not a positive integer.
    ScenarioError
        An invalid item (naming its index), before any run.
    TypeError
        An item that is not a Scenario.

    Examples
    --------
    >>> import armnav
    >>> runs = armnav.simulate_many([armnav.paper_example(), armnav.long_arm(8)], workers=1,
    ...                             t_final=5.0)
    >>> [r.n_links for r in runs]
    [6, 8]
    """
    from .integrators.signal_guard import held_signals
    scenarios = list(scenarios)
    with held_signals():   # the checks run compiled code too (see signal_guard); simulate() holds its own
        validate(scenarios, simulate_kwargs)
    if workers is None:
        workers = _cores()
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"`workers` must be a positive integer or None, got {workers!r}")
    workers = min(workers, max(1, len(scenarios)))
    if workers == 1:
        return _run_chunk((scenarios, simulate_kwargs))
    ctx = _context()
    if scenarios:
        # compile (or load from the cache) once here, before the workers are forked
        from .integrators.compiled import supports
        if supports(scenarios[0]) is None:
            with held_signals():   # numba's loader swallows a signal in llvmlite's callbacks
                from .integrators import _rodas_kernel  # noqa: F401
    n_chunks = min(len(scenarios), 16 * workers)
    size = -(-len(scenarios) // n_chunks)
    chunks = [(scenarios[i:i + size], simulate_kwargs) for i in range(0, len(scenarios), size)]
    if ctx.get_start_method() != "fork":  # no fork (Windows): a plain pool, chunks pickled out
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            return [r for part in pool.map(_run_chunk, chunks) for r in part]
    queue = _Queue(ctx, len(chunks))
    with tempfile.TemporaryDirectory(prefix="armnav-batch-") as folder:
        procs = [ctx.Process(target=_worker, args=(queue, chunks, folder), daemon=True)
                 for _ in range(workers - 1)]
        for p in procs:
            p.start()
        here = {}
        try:
            while (i := queue.take(front=False)) is not None:
                here[i] = _run_chunk(chunks[i])
        except BaseException:
            with queue.lock:  # this process failed: the workers finish their chunk and stop
                queue.ends[0] = queue.ends[1]
            raise
        finally:
            for p in procs:
                p.join()
        out = []
        for i in range(len(chunks)):
            if i in here:
                out.extend(here[i])
                continue
            path = os.path.join(folder, f"{i}.pkl")
            if not os.path.exists(path):
                codes = [p.exitcode for p in procs]
                out.extend(_failed(sc, simulate_kwargs, status_message("failed_worker", codes=codes))
                           for sc in chunks[i][0])
                continue
            with open(path, "rb") as f:
                ok, value = pickle.load(f)
            if not ok:
                raise value
            out.extend(value)
    return out
