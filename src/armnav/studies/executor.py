"""Where work is spread over processes: the one owner of process pools, chunking, signals in
workers, cancellation and each run's wall-clock budget.

Two ways to run tasks, both over chunks of items:

- :func:`map_chunks`, for a list whose results are wanted in order at once
  (:func:`armnav.simulate_many`, hence the planner): ``workers - 1`` forked processes take
  chunks from the front of a shared queue while this process takes them from the back, each
  worker's results coming back as one pickle file per chunk (no feeder threads that would need
  this busy process's attention); without fork (Windows), a process pool.
- :func:`open_executor`, for a stream of items, possibly endless, whose results are handled as
  they come (``armnav sweep``, ``armnav tune``): this process, a spawned process pool, or Dask;
  at most :attr:`Executor.window` chunks in flight, Ctrl-C acted on between chunks.

- :class:`Child`, one long-lived ``python -m <module>`` child process over two pipes that can
  be killed mid-job (the viewer's simulation worker, :mod:`armnav.viewer.worker`): it dies
  with its parent, and is killed when a job runs past its budget or nobody waits for it.

Budgets: ``max_wall_s`` is a run's one wall-clock budget. :func:`armnav.simulate` honours it
itself (every integrator looks at the clock between compiled calls and ends the run as
``failed``, "out of wall-clock time"); :func:`wall_budget` is the backstop for code that does
not look (a hang outside the integrator): it interrupts the run a grace period later
(:func:`backstop_seconds`) with :class:`RunTimeout`. The viewer's child process
(:mod:`armnav.viewer.worker`) is killed instead, since a request must be answered on time.
This module knows nothing of what a task computes.
"""

from __future__ import annotations

import itertools
import math
import os
import pickle
import queue
import tempfile
import uuid
from contextlib import contextmanager

from ..support import checks, interrupts
from ..support.errors import ScenarioError

MAX_WALL_S = 1e7   # seconds (115 days): setitimer's range, and more than any run needs
MAX_CHUNK = 10_000  # items per task of a stream: a chunk's items are drawn and held at once


# -- cores and chunks ----------------------------------------------------------------------

def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_chunk_size(items: int, workers: int) -> int:
    """About four chunks per worker, at most 50 items a chunk (Ctrl-C and progress granularity)."""
    return max(1, min(50, math.ceil(items / (4 * max(1, workers)))))


def chunks(items, size: int):
    """(range of item numbers, list of items), ``size`` at a time, pulled lazily."""
    it = iter(items)
    start = 0
    while True:
        chunk = list(itertools.islice(it, size))
        if not chunk:
            return
        yield range(start, start + len(chunk)), chunk
        start += len(chunk)


def split(items: list, workers: int) -> list[list]:
    """A list in at most 16 chunks per worker, in order (fewer, larger ones for few workers)."""
    n_chunks = min(len(items), 16 * workers)
    size = max(1, -(-len(items) // max(1, n_chunks)))
    return [items[i:i + size] for i in range(0, len(items), size)]


# -- budgets and signals -------------------------------------------------------------------

class RunTimeout(Exception):
    """A run went on past its wall-clock budget without stopping by itself (see :func:`wall_budget`)."""


def check_max_wall_s(value, name: str = "max_wall_s"):
    """None (no limit) or a number of seconds in (0, MAX_WALL_S]."""
    return checks.seconds_or_none(name, value, MAX_WALL_S)


def backstop_seconds(max_wall_s: float) -> float:
    """When the backstop interrupts a run whose budget is ``max_wall_s``: a grace period later,
    so that a run that honours its budget ends by itself (as a ``failed`` Result with its
    samples) and only one that cannot is interrupted."""
    return max_wall_s + min(1.0, 0.25 * max_wall_s)


@contextmanager
def wall_budget(max_wall_s: float | None, what: str = "the run"):
    """Raise :class:`RunTimeout` in this thread :func:`backstop_seconds` after the start of the
    block (Unix, main thread only; else, or with None, no backstop)."""
    import signal
    import threading
    if not max_wall_s or not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise RunTimeout(f"{what} took longer than {max_wall_s:g} s of wall clock (`max_wall_s`) and did not stop")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, backstop_seconds(max_wall_s))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def ignore_sigint() -> None:
    """In a worker process: Ctrl-C is the parent's to handle."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# -- a list, in order, at once (simulate_many) ---------------------------------------------

class WorkerDied:
    """In the place of a chunk whose worker process died before it sent the chunk back."""

    def __init__(self, exit_codes):
        self.exit_codes = exit_codes


def _context():
    import multiprocessing as mp
    # fork shares the already imported (and compiled) modules, and the items; elsewhere, spawn
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def forks() -> bool:
    """Whether :func:`map_chunks` forks its workers (else it spawns a pool, which pickles)."""
    return _context().get_start_method() == "fork"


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

    def drain(self) -> None:
        with self.lock:  # the parent failed: the workers finish their chunk and stop
            self.ends[0] = self.ends[1]


def _worker(task, queue_, chunks_, folder):
    """A forked worker: run chunks from the front, each result pickled into its own file."""
    while (i := queue_.take(front=True)) is not None:
        try:
            out = (True, task(chunks_[i]))
        except BaseException as exc:  # noqa: BLE001 - re-raised by the parent
            out = (False, exc)
        try:
            data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 - an exception that does not pickle
            out = (False, RuntimeError(f"a worker process failed: {out[1]!r} ({exc})"))
            data = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
        path = os.path.join(folder, f"{i}.pkl")
        with open(path + ".part", "wb") as f:
            f.write(data)
        os.replace(path + ".part", path)
        if not out[0]:
            return


def map_chunks(task, chunks_: list, workers: int) -> list:
    """``[task(c) for c in chunks_]`` on ``workers`` processes, this one included.

    An exception of a task is raised here (after the workers finish the chunk in hand); a
    chunk whose worker died is a :class:`WorkerDied` in its place. ``task`` must be a
    module-level function when the platform cannot fork.
    """
    workers = min(workers, max(1, len(chunks_)))
    if workers == 1:
        return [task(c) for c in chunks_]
    ctx = _context()
    if ctx.get_start_method() != "fork":  # no fork (Windows): a plain pool, chunks pickled out
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            return list(pool.map(task, chunks_))
    queue_ = _Queue(ctx, len(chunks_))
    with tempfile.TemporaryDirectory(prefix="armnav-batch-") as folder:
        procs = [ctx.Process(target=_worker, args=(task, queue_, chunks_, folder), daemon=True)
                 for _ in range(workers - 1)]
        for p in procs:
            p.start()
        here = {}
        try:
            while (i := queue_.take(front=False)) is not None:
                here[i] = task(chunks_[i])
        except BaseException:
            queue_.drain()
            raise
        finally:
            for p in procs:
                p.join()
        out = []
        for i in range(len(chunks_)):
            if i in here:
                out.append(here[i])
                continue
            path = os.path.join(folder, f"{i}.pkl")
            if not os.path.exists(path):
                out.append(WorkerDied([p.exitcode for p in procs]))
                continue
            with open(path, "rb") as f:
                ok, value = pickle.load(f)
            if not ok:
                raise value
            out.append(value)
    return out


# -- a stream, as it comes (sweep, tune) ---------------------------------------------------

class Executor:
    """Runs ``task(chunk, max_wall_s)`` over chunks of a stream; :meth:`run` yields
    ``(item number, result)`` as chunks finish (not necessarily in order).

    ``items`` may be any iterable (e.g. a generator of 10^9 variations): chunks are pulled from
    it only as workers become free, at most :attr:`window` chunks in flight. ``task`` is a
    module-level function (it is sent to other processes by name) returning one result per item.
    """

    workers = 1

    def __init__(self, task, max_wall_s: float | None):
        self.task = task
        self.max_wall_s = max_wall_s

    @property
    def window(self) -> int:
        return 2 * max(1, self.workers)

    def run(self, items, chunk_size: int | None = None, total: int | None = None):
        if total is None:
            items = list(items)
            total = len(items)
        size = chunk_size or default_chunk_size(total, self.workers)
        for numbers, results in self._map(chunks(items, size)):
            yield from zip(numbers, results)

    def run_all(self, items, chunk_size: int | None = None) -> list:
        """Every result, in the order of ``items``."""
        items = list(items)
        out: list = [None] * len(items)
        for i, result in self.run(items, chunk_size):
            out[i] = result
        return out

    def close(self):
        pass


class InProcess(Executor):
    def _map(self, chunks_):
        for numbers, c in chunks_:   # item by item: a signal is acted on as soon as the one in hand ends
            for i, item in zip(numbers, c):
                out = self.task([item], self.max_wall_s)
                interrupts.check()
                yield range(i, i + 1), out


def _wait(results: "queue.Queue"):
    """The next finished chunk, waking often so that a signal is handled promptly."""
    while True:
        try:
            return results.get(timeout=0.1)
        except queue.Empty:
            interrupts.check()


class Processes(Executor):
    def __init__(self, task, max_wall_s, workers: int):
        import multiprocessing
        super().__init__(task, max_wall_s)
        self.workers = workers
        self.pool = multiprocessing.get_context("spawn").Pool(workers, initializer=ignore_sigint)

    def _map(self, chunks_):
        results: queue.Queue = queue.Queue()
        inflight = 0

        def take():
            numbers, out = _wait(results)
            if isinstance(out, BaseException):
                raise out
            return numbers, out

        for numbers, c in chunks_:
            self.pool.apply_async(self.task, (c, self.max_wall_s),
                                  callback=lambda out, numbers=numbers: results.put((numbers, out)),
                                  error_callback=lambda exc, numbers=numbers: results.put((numbers, exc)))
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


class Dask(Executor):
    def __init__(self, task, max_wall_s, scheduler: str, workers: int | None):
        super().__init__(task, max_wall_s)
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            from ..support.extras import install_hint
            raise ScenarioError(f"`--scheduler` needs Dask distributed (the `distributed` extra): "
                                f"{install_hint('distributed')}") from None
        self.cluster = None
        if scheduler == "local":
            self.workers = workers or cores()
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

    def _map(self, chunks_):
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
            for i, (numbers, c) in enumerate(chunks_):
                f = self.client.submit(self.task, c, self.max_wall_s, key=f"armnav-chunk-{token}-{i}", pure=False)
                index[f.key] = numbers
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


def check_workers(workers, scheduler: str | None = None):
    """None (every core) or an integer >= 1, and on this machine not absurdly many."""
    if workers is not None:
        checks.integer("workers", workers, 1)
    most = max(64, 4 * cores())
    if scheduler in (None, "local") and workers is not None and workers > most:
        raise ScenarioError(f"`workers` = {workers} is more worker processes than this machine can run "
                            f"({cores()} cores; at most {most})")
    return workers


@contextmanager
def open_executor(task, scheduler: str | None = None, workers: int | None = None,
                  max_wall_s: float | None = None, *, budget_name: str = "max_wall_s"):
    """An :class:`Executor` running ``task(chunk, max_wall_s)``: on this machine (``None``: in
    this process with one worker, else a process pool), a Dask ``LocalCluster`` (``"local"``)
    or the Dask scheduler at an address (``"tcp://host:8786"``). ``max_wall_s``: each run's
    wall-clock budget in seconds (None: no limit), named ``budget_name`` in errors."""
    check_workers(workers, scheduler)
    check_max_wall_s(max_wall_s, budget_name)
    if scheduler is None:
        workers = workers or cores()
        ex = InProcess(task, max_wall_s) if workers == 1 else Processes(task, max_wall_s, workers)
    else:
        ex = Dask(task, max_wall_s, scheduler, workers)
    try:
        yield ex
    finally:
        ex.close()


# -- one child process that can be killed mid-job (the viewer's worker) --------------------

def die_with_parent() -> None:
    """In a child process (Linux): be killed when the parent dies, even mid-job (else an
    orphan could compute for hours)."""
    import signal
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def child_pipes(argv):
    """In a child started by :class:`Child`: (the connection it reads jobs from, the one it answers on)."""
    from multiprocessing.connection import Connection
    return Connection(int(argv[1]), writable=False), Connection(int(argv[2]), readable=False)


class Child:
    """A fresh ``python -m module`` (not multiprocessing's spawn, which would re-run the
    caller's main script) that talks over two pipes: ``send`` to it, ``conn`` from it. The
    child calls :func:`child_pipes` on its ``sys.argv``."""

    def __init__(self, module: str):
        import subprocess
        import sys
        from multiprocessing.connection import Connection
        from pathlib import Path
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        env = dict(os.environ)
        # the child imports this very armnav, wherever it came from
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        self.proc = subprocess.Popen([sys.executable, "-m", module, str(to_child_r), str(from_child_w)],
                                     pass_fds=(to_child_r, from_child_w), env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL)
        os.close(to_child_r)
        os.close(from_child_w)
        self.send = Connection(to_child_w, readable=False)
        self.conn = Connection(from_child_r, writable=False)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(5)
        self.send.close()
        self.conn.close()
