"""Many runs at once: :func:`simulate_many` spreads scenarios over processes, in order (the
processes, the chunks and the queue between them are :mod:`armnav.studies.executor`'s)."""

from __future__ import annotations

from . import executor
from ..support.errors import ScenarioError
from ..run.driver import check, simulate
from ..support.status import message as status_message


def _run_chunk(args, budget=None):
    scenarios, kwargs = args
    return [_run_one(sc, kwargs, budget) for sc in scenarios]


def _run_one(sc, kwargs, budget=None):
    """simulate(sc), or a ``failed`` Result with the error's message if the run raised.

    With ``max_wall_s``, the run that does not stop by itself at its budget is interrupted by
    the backstop ``budget`` (:func:`armnav.studies.executor.wall_budget` by default): RunTimeout."""
    try:
        with (budget or executor.wall_budget)(kwargs.get("max_wall_s")):
            return simulate(sc, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the batch goes on; the message says what happened
        error = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return _failed(sc, kwargs, status_message("failed_raised", error=error), error)


def _failed(sc, kwargs, message, error=None):
    from ..run.outcome import failed_result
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
        Passed to every [`simulate`][armnav.run.driver.simulate] call (``t_final=``,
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
    from ..support.signal_guard import held_signals
    scenarios = list(scenarios)
    with held_signals():   # the checks run compiled code too (see signal_guard); simulate() holds its own
        validate(scenarios, simulate_kwargs)
    if workers is None:
        workers = executor.cores()
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"`workers` must be a positive integer or None, got {workers!r}")
    workers = min(workers, max(1, len(scenarios)))
    if workers == 1:
        return _run_chunk((scenarios, simulate_kwargs))
    return _spread(scenarios, workers, simulate_kwargs)


def run_here(scenarios, *, budget=None, **simulate_kwargs) -> list:
    """``simulate_many(scenarios, workers=1, **simulate_kwargs)`` with ``budget`` as the
    backstop of each run's ``max_wall_s`` (a sweep's chunk, in its worker)."""
    from ..support.signal_guard import held_signals
    scenarios = list(scenarios)
    with held_signals():
        validate(scenarios, simulate_kwargs)
    return _run_chunk((scenarios, simulate_kwargs), budget)


def _spread(scenarios, workers, simulate_kwargs) -> list:
    from ..support.signal_guard import held_signals
    if scenarios and executor.forks():
        # compile (or load from the cache) once here, before the workers are forked
        from ..integrators.compiled import supports
        if scenarios[0].n_arms > 1:   # several arms: the composite's kernel
            with held_signals():   # numba's loader swallows a signal in llvmlite's callbacks
                from ..integrators import _rodas_composite as _rodas_arms  # noqa: F401
        elif supports(scenarios[0].arms[0]) is None:   # K = 1 runs the one-chain kernel
            with held_signals():
                from ..integrators import _rodas_kernel  # noqa: F401
    chunks = [(part, simulate_kwargs) for part in executor.split(scenarios, workers)]
    out = []
    for (part, _), results in zip(chunks, executor.map_chunks(_run_chunk, chunks, workers)):
        if isinstance(results, executor.WorkerDied):
            results = [_failed(sc, simulate_kwargs, status_message("failed_worker", codes=results.exit_codes))
                       for sc in part]
        out.extend(results)
    return out
