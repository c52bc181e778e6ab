"""Sweeps: many seeded variations of one scenario, on this machine or a Dask cluster.

:func:`run_sweep` draws the variations (:mod:`armnav.sampling`) as it hands them out, runs
them in chunks on an executor (a bounded number in flight), and writes ``sweep.csv`` (one row per run, in run order),
``summary.json`` (success rate with a 95% Wilson interval, time-to-target quantiles) and two
figures. Rows are appended as soon as they and every row before them are done, so a sweep
stopped by Ctrl-C or SIGTERM keeps its finished prefix in ``sweep.csv``. Nothing written depends
on the executor or on wall-clock time: the same seed gives the same files.

Executors (:func:`open_executor`): ``None`` runs on this machine's cores in worker
processes (in this process when ``workers == 1``); ``"local"`` starts a Dask
``LocalCluster``; any other string is the address of a Dask scheduler. Each task is a chunk
of runs, simulated by :func:`simulate_chunk`, which uses ``armnav.simulate_many`` (the
batch path) when the package has it.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import queue
import signal
import uuid
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from . import interrupts, sampling
from .errors import ScenarioError
from .files import atomic_path, write_json
from .outputs import OutputFolder, check_folder
from .result import STATUSES
from .scenario import Scenario

Z95 = 1.959963984540054   # the 97.5% quantile of the standard normal
QUANTILES = {"q05": 0.05, "q25": 0.25, "median": 0.5, "q75": 0.75, "q95": 0.95}
OUTCOME_COLUMNS = ["status", "time_to_target", "min_margin", "landmarks_visited", "n_evaluations", "error"]


# -- one run's outcome, and running chunks of runs ----------------------------------------

@dataclass(frozen=True)
class Outcome:
    """What a sweep keeps of a run (a Result without its arrays: cheap to send back).

    ``error`` is set (and ``status`` is "failed") when the simulation raised instead of
    returning: one broken run must not end a sweep of thousands.
    """

    status: str
    time_to_target: float | None
    min_margin: float | None
    landmarks_visited: int
    n_evaluations: int
    error: str | None = None

    @classmethod
    def from_result(cls, r) -> "Outcome":
        return cls(r.status, None if r.time_to_target is None else float(r.time_to_target),
                   float(r.min_margin), min(len(r.switch_times), len(r.scenario.landmarks)), int(r.nfev),
                   getattr(r, "error", None))

    @classmethod
    def from_error(cls, exc: BaseException) -> "Outcome":
        return cls("failed", None, None, 0, 0, f"{type(exc).__name__}: {exc}".replace("\n", " "))

    @property
    def reached(self) -> bool:
        return self.status == "reached"


RUN_TIMEOUT = 120.0   # seconds of wall clock per run before it is recorded as failed
MAX_RUN_TIMEOUT = 1e7  # seconds (115 days): setitimer's range, and more than any run needs
MAX_CHUNK = 10_000     # runs per task: a chunk's scenarios are drawn and held at once


class RunTimeout(Exception):
    """A run took longer than its wall-clock budget (see :func:`simulate_chunk`)."""


@contextmanager
def _budget(seconds: float | None):
    """Raise RunTimeout in this thread after ``seconds`` (Unix, main thread only; else no limit)."""
    import signal
    import threading
    if not seconds or not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise RunTimeout(f"the run took longer than {seconds:g} s of wall clock")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _simulate_one(scenario, timeout: float | None = RUN_TIMEOUT) -> Outcome:
    from .simulate import simulate
    try:
        with _budget(timeout):
            return Outcome.from_result(simulate(scenario, max_wall_s=timeout or None))
    except Exception as exc:  # noqa: BLE001 - recorded in the row, the sweep goes on
        return Outcome.from_error(exc)


def simulate_chunk(scenarios: list[Scenario], timeout: float | None = RUN_TIMEOUT) -> list[Outcome]:
    """Simulate a chunk of runs in this process, in order (a worker's task), through the batch
    path ``armnav.simulate_many`` (falling back run by run if it raises).

    A run still going after ``timeout`` seconds of wall clock is recorded as "failed" with a
    RunTimeout error (a guard against pathological runs; the only thing here that depends on
    the machine's speed, so keep it generous). Without the batch path, each run has its own
    budget; with it, the chunk has ``timeout`` times its length.
    """
    from .batch import simulate_many
    try:
        with _budget(None if timeout is None else timeout * len(scenarios)):
            return [Outcome.from_result(r)
                    for r in simulate_many(list(scenarios), workers=1, max_wall_s=timeout or None)]
    except Exception:  # noqa: BLE001 - find which run it was, one at a time
        pass
    return [_simulate_one(sc, timeout) for sc in scenarios]


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def default_chunk_size(runs: int, workers: int) -> int:
    """About four chunks per worker, at most 50 runs a chunk (Ctrl-C and progress granularity)."""
    return max(1, min(50, math.ceil(runs / (4 * max(1, workers)))))


def _chunks(scenarios, size: int):
    """(range of run numbers, list of scenarios), ``size`` at a time, pulled lazily."""
    it = iter(scenarios)
    start = 0
    while True:
        chunk = list(itertools.islice(it, size))
        if not chunk:
            return
        yield range(start, start + len(chunk)), chunk
        start += len(chunk)


def _ignore_sigint():  # worker processes: Ctrl-C is the parent's to handle
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Executor:
    """Runs chunks of scenarios; :meth:`run` yields ``(run, outcome)`` as chunks finish.

    ``scenarios`` may be any iterable (e.g. a generator of 10^9 variations): chunks are
    pulled from it only as workers become free, at most :attr:`window` chunks in flight.
    """

    workers = 1
    timeout: float | None = RUN_TIMEOUT

    @property
    def window(self) -> int:
        return 2 * max(1, self.workers)

    def run(self, scenarios, chunk_size: int | None = None, total: int | None = None):
        if total is None:
            scenarios = list(scenarios)
            total = len(scenarios)
        size = chunk_size or default_chunk_size(total, self.workers)
        for runs, outcomes in self._map(_chunks(scenarios, size)):
            yield from zip(runs, outcomes)

    def run_all(self, scenarios: list[Scenario], chunk_size: int | None = None) -> list[Outcome]:
        """Every outcome, in the order of ``scenarios``."""
        scenarios = list(scenarios)
        out: list = [None] * len(scenarios)
        for run, outcome in self.run(scenarios, chunk_size):
            out[run] = outcome
        return out

    def close(self):
        pass


class _InProcess(_Executor):
    def _map(self, chunks):
        for runs, c in chunks:   # run by run: a signal is acted on as soon as the run in hand ends
            for run, sc in zip(runs, c):
                out = simulate_chunk([sc], self.timeout)
                interrupts.check()
                yield range(run, run + 1), out


def _wait(results: "queue.Queue"):
    """The next finished chunk, waking often so that a signal is handled promptly."""
    while True:
        try:
            return results.get(timeout=0.1)
        except queue.Empty:
            interrupts.check()


class _Processes(_Executor):
    def __init__(self, workers: int):
        import multiprocessing
        self.workers = workers
        self.pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_ignore_sigint)

    def _map(self, chunks):
        results: queue.Queue = queue.Queue()
        inflight = 0

        def take():
            runs, out = _wait(results)
            if isinstance(out, BaseException):
                raise out
            return runs, out

        for runs, c in chunks:
            self.pool.apply_async(simulate_chunk, (c, self.timeout),
                                  callback=lambda out, runs=runs: results.put((runs, out)),
                                  error_callback=lambda exc, runs=runs: results.put((runs, exc)))
            inflight += 1
            while inflight >= self.window:
                inflight -= 1
                yield take()
        while inflight:
            inflight -= 1
            yield take()

    def close(self):
        self.pool.terminate()   # nothing is lost: finished chunks are already back
        self.pool.join()


class _Dask(_Executor):
    def __init__(self, scheduler: str, workers: int | None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            from .extras import install_hint
            raise ScenarioError(f"`--scheduler` needs Dask distributed (the `distributed` extra): "
                                f"{install_hint('distributed')}") from None
        self.cluster = None
        if scheduler == "local":
            self.workers = workers or default_workers()
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, ValueError, TypeError) as exc:
                raise ScenarioError(f"`--scheduler` {scheduler!r}: cannot connect to a Dask scheduler "
                                    f"there ({exc})") from None
            self.workers = max(1, sum(self.client.nthreads().values()))

    def _map(self, chunks):
        import time
        token = uuid.uuid4().hex[:8]
        index = {}
        live = []

        def take():
            while True:   # poll, so that a signal is acted on promptly
                for f in live:
                    if f.done():
                        live.remove(f)
                        return index.pop(f.key), f.result()
                interrupts.check()
                time.sleep(0.02)

        try:
            for i, (runs, c) in enumerate(chunks):
                f = self.client.submit(simulate_chunk, c, self.timeout, key=f"armnav-chunk-{token}-{i}", pure=False)
                index[f.key] = runs
                live.append(f)
                while len(live) >= self.window:
                    yield take()
            while live:
                yield take()
        finally:
            self.client.cancel(live)

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@contextmanager
def open_executor(scheduler: str | None = None, workers: int | None = None, timeout: float | None = RUN_TIMEOUT):
    """An executor for chunks of runs: this machine (``None``), a Dask ``LocalCluster``
    (``"local"``) or the Dask scheduler at an address (``"tcp://host:8786"``). ``timeout``:
    each run's wall-clock budget in seconds (None: no limit)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ScenarioError(f"`workers` must be an integer >= 1, got {workers!r}")
    most = max(64, 4 * default_workers())
    if scheduler in (None, "local") and workers is not None and workers > most:
        raise ScenarioError(f"`workers` = {workers} is more worker processes than this machine can run "
                            f"({default_workers()} cores; at most {most})")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float))
                                or not 0 < timeout <= MAX_RUN_TIMEOUT):
        raise ScenarioError(f"`timeout` must be None or in (0, {MAX_RUN_TIMEOUT:g}] seconds, got {timeout!r}")
    if scheduler is None:
        workers = workers or default_workers()
        ex = _InProcess() if workers == 1 else _Processes(workers)
    else:
        ex = _Dask(scheduler, workers)
    ex.timeout = timeout
    try:
        yield ex
    finally:
        ex.close()


def progress_bar(total: int, desc: str):
    """armnav.progress's bar (shown only on a terminal), as an object with ``update``/``close``."""
    from contextlib import ExitStack
    from .progress import progress_bar as _bar
    return _OpenBar(total, desc, ExitStack(), _bar)


class _OpenBar:
    def __init__(self, total, desc, stack, make):
        self._stack = stack
        self._bar = stack.enter_context(make(total, desc, unit="run"))

    def update(self, n=1):
        self._bar.update(n)

    def close(self):
        self._stack.close()


# -- statistics ---------------------------------------------------------------------------

def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion (95% by default); (0, 1) if n == 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def quantiles(values) -> dict | None:
    """min, q05, q25, median, q75, q95, max and mean of some numbers; None if there are none."""
    v = np.asarray(list(values), float)
    if v.size == 0:
        return None
    out = {"count": int(v.size), "min": float(v.min())}
    out.update({k: float(np.quantile(v, q)) for k, q in QUANTILES.items()})
    out.update({"max": float(v.max()), "mean": float(v.mean())})
    return out


def summarize(outcomes: list[Outcome]) -> dict:
    """Success rate (95% Wilson interval), status counts, time-to-target and margin quantiles."""
    n = len(outcomes)
    reached = sum(o.reached for o in outcomes)
    lo, hi = wilson_interval(reached, n)
    visited: dict[str, int] = {}
    for o in outcomes:
        visited[str(o.landmarks_visited)] = visited.get(str(o.landmarks_visited), 0) + 1
    return {
        "runs": n,
        "status_counts": {s: sum(o.status == s for o in outcomes) for s in STATUSES},
        "success_rate": reached / n if n else None,
        "success_ci95": [lo, hi],
        "ci_method": "Wilson score interval, 95%",
        "time_to_target": quantiles(o.time_to_target for o in outcomes if o.reached),
        "min_margin": quantiles(o.min_margin for o in outcomes if o.min_margin is not None),
        "errors": sum(o.error is not None for o in outcomes),
        "landmarks_visited": dict(sorted(visited.items(), key=lambda kv: int(kv[0]))),
    }


# -- the sweep ----------------------------------------------------------------------------

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


class _RowWriter:
    """Appends rows in run order to ``path`` (a staged file), flushed as they come; ``count``
    is always the number of rows in the file (rows are added inside ``interrupts.deferred``)."""

    def __init__(self, path: Path, header: list[str]):
        self._file = open(path, "w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._file, lineterminator="\n")
        self._csv.writerow(header)
        self._pending: dict[int, list] = {}
        self.count = 0

    def add(self, run: int, row: list) -> list[int]:
        """Add run ``run``'s row; returns the runs written now (this one and any it unblocked)."""
        self._pending[run] = row
        wrote = []
        while self.count in self._pending:
            self._csv.writerow([_cell(v) for v in self._pending.pop(self.count)])
            wrote.append(self.count)
            self.count += 1
        if wrote:
            self._file.flush()
        return wrote

    def close(self):
        self._file.close()


@dataclass
class SweepRun:
    """What :func:`run_sweep` returns: the columns, the values and outcomes of the finished
    prefix of runs (in run order) and the summary written."""

    columns: list[str]
    values: list[dict]
    outcomes: list[Outcome]
    summary: dict


def run_sweep(scenario: Scenario, spec: sampling.SweepSpec, out, *, scheduler: str | None = None,
              workers: int | None = None, chunk_size: int | None = None, plots: bool = True,
              on_result=None, timeout: float | None = RUN_TIMEOUT, on_start=None) -> SweepRun:
    """Run ``spec.samples`` variations of ``scenario``; write sweep.csv, summary.json and figures
    to ``out``. ``on_result(run, outcome)`` is called as each run comes back (any order);
    ``on_start()`` once the input is checked, before the first run (the CLI's compile notice).

    Invalid input raises ScenarioError, and an unusable ``out`` OutputError, before anything is
    written. The variations are drawn as the runs are handed out (the same seed gives the same
    rows). On SIGINT, SIGTERM or KeyboardInterrupt the finished prefix of runs is written (CSV,
    summary with ``"complete": false``, figures unless a second signal came) and
    :class:`~armnav.interrupts.Interrupted` is raised, whose ``kept`` is (rows kept, runs
    planned, out).
    """
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int)
                                   or not 1 <= chunk_size <= MAX_CHUNK):
        raise ScenarioError(f"`chunk_size` must be an integer from 1 to {MAX_CHUNK} (a chunk's scenarios are "
                            f"drawn and held at once), got {chunk_size!r}")
    check_folder(out, names=("sweep.csv", "summary.json") + FIGURES)   # before workers start for nothing
    cols = sampling.columns(scenario, spec.vary)
    draws = sampling.iter_draws(scenario, spec)
    first = [next(draws)]              # the first variation is valid: found before any work
    values: dict[int, dict] = {}       # runs handed out and not yet written
    if on_start is not None:
        on_start()

    def scenarios():
        for run, (v, sc) in enumerate(itertools.chain(first, draws)):
            values[run] = v
            yield sc

    out = Path(out)
    kept_values: list[dict] = []
    kept: list[Outcome] = []
    stopped: BaseException | None = None
    # signals are acted on between runs, never inside one: a run would record an exception raised
    # in it as its own failure (the compiled calls also hold signals, see integrators.signal_guard)
    with interrupts.catching(immediate=False), open_executor(scheduler, workers, timeout) as ex, \
            OutputFolder(out, "sweep") as folder:
        writer = _RowWriter(folder.path("sweep.csv"), ["run"] + cols + OUTCOME_COLUMNS)
        bar = progress_bar(spec.samples, "sweep")
        outcomes: dict[int, Outcome] = {}
        try:
            for run, outcome in ex.run(scenarios(), chunk_size, total=spec.samples):
                with interrupts.deferred():   # the row, its count and what the summary keeps agree
                    outcomes[run] = outcome
                    for k in writer.add(run, [run] + [values[run][c] for c in cols] + list(asdict(outcome).values())):
                        kept_values.append(values.pop(k))
                        kept.append(outcomes.pop(k))
                bar.update(1)
                if on_result is not None:
                    on_result(run, outcome)
                interrupts.check()
        except (KeyboardInterrupt, ScenarioError) as exc:   # a signal, or a run with no valid variation
            stopped = exc
        finally:
            bar.close()
            writer.close()
        complete = writer.count == spec.samples
        signum = getattr(stopped, "signum", None)
        summary = {"runs_planned": spec.samples, "complete": complete,
                   "stopped_by": None if complete else (signal_name(signum) if stopped is not None else "error"),
                   "seed": spec.seed, "vary": list(spec.vary), "columns": cols, **summarize(kept)}
        if "attractor" in cols:
            summary["by_attractor"] = by_category(kept_values, kept, "attractor")
        write_json(folder.path("summary.json"), summary)
        if plots and kept and interrupts.repeats() == 0:
            from .plotting import save_sweep_figures
            save_sweep_figures(folder.stage_dir(FIGURES), cols, kept_values, kept, base_values(scenario, cols))
        folder.commit()
    if isinstance(stopped, ScenarioError):
        raise ScenarioError(f"{stopped} (the {writer.count} finished runs are kept in {out / 'sweep.csv'})")
    if stopped is not None:
        raise interrupts.Interrupted(signum or signal.SIGINT, kept=(writer.count, spec.samples, out)) from None
    return SweepRun(cols, kept_values, kept, summary)


def signal_name(signum) -> str:
    return signal.Signals(signum).name if signum else "SIGINT"


FIGURES = ("success_rate.png", "basin.png")


def by_category(values: list[dict], outcomes: list[Outcome], column: str) -> dict:
    """Runs, successes and the success rate (Wilson 95%) for each value of a categorical column."""
    out = {}
    for name in sorted({v[column] for v in values}):
        sel = [o for v, o in zip(values, outcomes) if v[column] == name]
        k = sum(o.reached for o in sel)
        out[name] = {"runs": len(sel), "reached": k, "success_rate": k / len(sel),
                     "success_ci95": list(wilson_interval(k, len(sel)))}
    return out


def base_values(scenario: Scenario, cols: list[str]) -> dict:
    """The unvaried scenario's value of each column (to mark it on the figures), where it has one."""
    out = {}
    for i, a in enumerate(scenario.arm.initial_angles):
        out[f"phi_{i + 1}"] = a
    for p, lm in enumerate(scenario.landmarks):
        out[f"lm{p + 1}_x"], out[f"lm{p + 1}_y"] = lm.center
        out[f"eta_{p + 1}"] = lm.eta
    out["target_x"], out["target_y"] = scenario.target.center
    out["eta_target"] = scenario.target.eta
    for k in ("xi", "gain", "tau"):
        v = getattr(scenario.control, k)
        if not isinstance(v, tuple):
            out[k] = v
    return {c: float(out[c]) for c in cols if c in out}
