"""The viewer's simulations run in a child process, so that the server can give up on one.

A run past its wall-clock budget, or one nobody waits for any more, cannot be stopped from
inside (the compiled kernel does not look up from its loop), but its process can be killed:
the server then starts a fresh one and stays up. Validation happens in the child too, so a
hostile scenario (a million links, say) costs the worker, never the server.

A job is a dict: ``{"kind": "simulate", "scenario": {...}, "frames": int | None}``,
``{"kind": "toml", "scenario": {...}}`` or ``{"kind": "load", "toml": "..."}``. The answer is
(HTTP status, JSON text); see :func:`handle`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from multiprocessing.connection import Connection
from pathlib import Path

from ..errors import DomainError, ScenarioError

READY_TIMEOUT = 300.0   # seconds a new worker may take to start (a first compile takes ~40 s on 2 cores)
POLL = 0.05             # seconds between checks on a run: budget, client gone
ABANDON_AFTER = 0.5     # a run nobody waits for is killed once it has taken this long (the
                        # spare takes over); a shorter one finishes and its answer is dropped


def _error(message: str) -> str:
    from .payload import to_json
    return to_json({"error": message})


def handle(job: dict) -> tuple[int, str]:
    """Do one job in this process: (200, the answer) or (422, ``{"error": ...}``) for input the
    CLI would refuse, with the CLI's one-line message."""
    from ..scenario import from_dict, loads_tables
    from .payload import run_payload, to_json
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            kind = job["kind"]
            if kind == "load":
                sc = from_dict(loads_tables(job["toml"]))   # the file loader's checks (depth, huge integers)
                return 200, to_json({"scenario": sc.to_dict(), "warnings": _messages(caught)})
            sc = from_dict(job["scenario"])
            if kind == "toml":
                return 200, to_json({"toml": sc.to_toml(), "warnings": _messages(caught)})
            from ..simulate import simulate
            result = simulate(sc)
            return 200, to_json(run_payload(result, frames=job.get("frames"), warnings=_messages(caught)))
        except (ScenarioError, DomainError) as exc:
            return 422, _error(str(exc))


def _messages(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


def _warm_up() -> None:
    """Load (or, the first time, compile) the kernel before the first request needs it."""
    from ..scenario import paper_example
    from ..simulate import simulate
    simulate(paper_example(t_final=1.0))


def _die_with_parent() -> None:
    """Linux: be killed when the server dies, even mid-run (else an orphan could compute for hours)."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _main(conn, out) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the server's to handle
    if sys.platform.startswith("linux"):
        _die_with_parent()
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - the jobs will say what is wrong
        pass
    out.send("ready")
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        try:
            answer = handle(job)
        except Exception as exc:  # noqa: BLE001 - a bug; say so and keep serving
            answer = 500, _error(f"internal error: {type(exc).__name__}: {exc}")
        try:
            out.send(answer)
        except (BrokenPipeError, OSError):   # the server has gone
            return


if __name__ == "__main__":
    _main(Connection(int(sys.argv[1]), writable=False), Connection(int(sys.argv[2]), readable=False))


def _kill(proc, send, conn) -> None:
    proc.kill()
    proc.wait(5)
    send.close()
    conn.close()


class Worker:
    """One child process doing one job at a time. ``run`` (a coroutine) serialises jobs,
    enforces the budget and gives up on jobs whose client has gone."""

    def __init__(self, budget: float):
        self.budget = float(budget)
        self._ready = False
        self._lock = None
        self._spare = None    # after a restart, a second process waits, so the next one is instant
        self._closing = threading.Event()
        self.restarts = 0
        self._proc, self._send, self._conn = self._spawn()

    @staticmethod
    def _spawn():
        """A fresh ``python -m armnav.viewer.worker`` (not multiprocessing's spawn, which would
        re-run the caller's main script) that talks over two pipes: (process, to it, from it)."""
        to_child_r, to_child_w = os.pipe()
        from_child_r, from_child_w = os.pipe()
        env = dict(os.environ)
        # the child imports this very armnav, wherever it came from
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        proc = subprocess.Popen([sys.executable, "-m", "armnav.viewer.worker", str(to_child_r), str(from_child_w)],
                                pass_fds=(to_child_r, from_child_w), env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL)
        os.close(to_child_r)
        os.close(from_child_w)
        return proc, Connection(to_child_w, readable=False), Connection(from_child_r, writable=False)

    def _wait_ready(self) -> None:
        if self._ready:
            return
        deadline = time.monotonic() + READY_TIMEOUT
        while not self._conn.poll(POLL):
            if self._closing.is_set():
                raise RuntimeError("the viewer is stopping")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the simulation worker did not start within {READY_TIMEOUT:g} s")
        if self._conn.recv() != "ready":
            raise RuntimeError("the simulation worker sent something unexpected")
        self._ready = True

    def restart(self) -> None:
        """Kill the worker (mid-run, maybe) and carry on with the spare, or a fresh one."""
        _kill(self._proc, self._send, self._conn)
        self.restarts += 1
        spare, self._spare = self._spare, None
        self._proc, self._send, self._conn = spare if spare is not None else self._spawn()
        self._ready = False
        self._spare = self._spawn()

    def closing(self) -> None:
        """The server is stopping: runs in flight end now (503), none start."""
        self._closing.set()

    def stop(self) -> None:
        """Kill the worker and the spare."""
        for part in (self._spare, (self._proc, self._send, self._conn)):
            if part is not None and part[0] is not None:
                _kill(*part)
        self._spare, self._proc = None, None

    def _exchange(self, job):
        """Send ``job`` (unless None), then the answer if it comes within POLL seconds, else None."""
        if job is not None:
            self._send.send(job)
        return self._conn.recv() if self._conn.poll(POLL) else None

    async def run(self, job: dict, gone=None) -> tuple[int, str]:
        """(HTTP status, JSON text) for ``job``. ``gone`` is an async callable saying whether the
        client has gone (then 499, and the worker is restarted if the run is long)."""
        import anyio
        from anyio import to_thread
        if self._lock is None:
            self._lock = anyio.Lock()
        async with self._lock:
            if gone is not None and await gone():
                return 499, _error("the client went away before the run started")
            if self._closing.is_set():
                return 503, _error("the viewer is stopping")
            try:
                if not self._ready:
                    await to_thread.run_sync(self._wait_ready)
            except (RuntimeError, EOFError, OSError) as exc:
                if self._closing.is_set():
                    return 503, _error(str(exc))
                self.restart()
                return 500, _error(str(exc))
            start = time.monotonic()
            try:
                pending = job
                while True:
                    # one trip to a thread per slice: send (the first time), wait, receive
                    answer = await to_thread.run_sync(self._exchange, pending)
                    pending = None
                    if answer is not None:
                        return answer
                    elapsed = time.monotonic() - start
                    if self._closing.is_set():
                        return 503, _error("the viewer is stopping; the run was stopped")
                    if elapsed > self.budget:
                        self.restart()
                        return 504, _error(f"the run took longer than the viewer's budget of {self.budget:g} s "
                                           f"of wall clock and was stopped (`armnav view --budget` sets it)")
                    if gone is not None and elapsed > ABANDON_AFTER and await gone():
                        self.restart()
                        return 499, _error("the client went away; the run was stopped")
            except (EOFError, OSError, BrokenPipeError):
                code = self._proc.poll() if self._proc is not None else None
                self.restart()
                return 500, _error(f"the simulation process died (exit code {code}); it was restarted")
