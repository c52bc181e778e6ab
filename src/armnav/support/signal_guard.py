"""Signals held off while compiled code runs: why Ctrl-C used to crash a compiled run.

CPython runs a Python-level signal handler (the default SIGINT one raises KeyboardInterrupt)
at the next Python bytecode after the signal. During a call of a numba function that returns
arrays there is Python code in one place: numba boxes each returned array with a type object
it gets by calling ``numba.core.serialize._numba_unpickle``. A handler that raises there makes
that call return NULL, which the boxing code does not check: the process crashed (SIGSEGV,
exit 139) or raised ``SystemError: CPUDispatcher(...) returned a result with an exception set``.

:func:`held_signals` swaps every Python-level handler for one that only records the signal,
for the length of the block; afterwards it puts the handlers back and hands each recorded
signal to its own handler, now at a safe point (or earlier, at a :func:`checkpoint`). Since
the term seam, NumPy-facing math (``lyapunov.*``) runs compiled code too, so simulate() holds
signals for the whole run and the integrators call :func:`checkpoint` between compiled calls. Callers keep each compiled call short (the
compiled integrator returns every ~50 ms, see ``compiled.CHUNK_SECONDS``), so Ctrl-C still
acts at once. Handlers run only in the main thread, so elsewhere there is nothing to hold.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGALRM", "SIGHUP", "SIGUSR1", "SIGUSR2")
                if hasattr(signal, name))


_held = {"depth": 0, "came": [], "old": {}}


@contextmanager
def held_signals():
    """Inside the block no Python signal handler runs (SIGINT, SIGTERM, SIGALRM, ...); the
    signals that came are handed to their handlers, in order, when the outermost block ends,
    or earlier at a :func:`checkpoint`. Blocks nest (simulate() holds them for a whole run;
    the integrators hand them on between their compiled calls)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _held["depth"]:
        _held["depth"] += 1
        try:
            yield
        finally:
            _held["depth"] -= 1
        return
    came: list[int] = []

    def record(signum, frame):
        came.append(signum)

    old: dict = {}
    _held.update(depth=1, came=came, old=old)
    try:
        for sig in SIGNALS:
            handler = signal.getsignal(sig)
            if callable(handler):
                old[sig] = handler
                signal.signal(sig, record)
        yield
    finally:
        _held["depth"] = 0
        error = None
        for sig, handler in old.items():
            try:
                signal.signal(sig, handler)
            except BaseException as exc:  # noqa: BLE001 - a signal that came after its own restore
                error = error or exc
                signal.signal(sig, handler)
        while came:
            sig = came.pop(0)
            try:
                old[sig](sig, None)
            except BaseException as exc:  # noqa: BLE001 - the first one is raised, after all are handed on
                error = error or exc
        if error is not None:
            raise error


def checkpoint() -> None:
    """A safe point inside held_signals (no compiled call running): hand the signals that came
    so far to their handlers now (the default SIGINT one raises KeyboardInterrupt here)."""
    came = _held["came"]
    while came and _held["depth"] and threading.current_thread() is threading.main_thread():
        sig = came.pop(0)
        _held["old"][sig](sig, None)


def guarded(fn):
    """``fn`` (a numba function) called inside :func:`held_signals`: wrap every compiled function
    that returns arrays and that Python calls (in the main thread) with this, or call it in the
    block; keep each call short."""
    import functools

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if _held["depth"]:   # already held (inside simulate): the handlers are the recorders
            return fn(*args, **kwargs)
        with held_signals():
            return fn(*args, **kwargs)
    return call
