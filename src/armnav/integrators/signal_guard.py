"""Signals held off while compiled code runs: why Ctrl-C used to crash a compiled run.

CPython runs a Python-level signal handler (the default SIGINT one raises KeyboardInterrupt)
at the next Python bytecode after the signal. During a call of a numba function that returns
arrays there is Python code in one place: numba boxes each returned array with a type object
it gets by calling ``numba.core.serialize._numba_unpickle``. A handler that raises there makes
that call return NULL, which the boxing code does not check: the process crashed (SIGSEGV,
exit 139) or raised ``SystemError: CPUDispatcher(...) returned a result with an exception set``.

:func:`held_signals` swaps every Python-level handler for one that only records the signal,
for the length of the call; afterwards it puts the handlers back and hands each recorded
signal to its own handler, now at a safe point. Callers keep each compiled call short (the
compiled integrator returns every ~50 ms, see ``compiled.CHUNK_SECONDS``), so Ctrl-C still
acts at once. Handlers run only in the main thread, so elsewhere there is nothing to hold.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGALRM", "SIGHUP", "SIGUSR1", "SIGUSR2")
                if hasattr(signal, name))


@contextmanager
def held_signals():
    """Inside the block no Python signal handler runs (SIGINT, SIGTERM, SIGALRM, ...); the
    signals that came are handed to their handlers, in order, when it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def record(signum, frame):
        came.append(signum)

    old = {}
    try:
        for sig in SIGNALS:
            handler = signal.getsignal(sig)
            if callable(handler):
                old[sig] = handler
                signal.signal(sig, record)
        yield
    finally:
        error = None
        for sig, handler in old.items():
            try:
                signal.signal(sig, handler)
            except BaseException as exc:  # noqa: BLE001 - a signal that came after its own restore
                error = error or exc
                signal.signal(sig, handler)
        for sig in came:
            try:
                old[sig](sig, None)
            except BaseException as exc:  # noqa: BLE001 - the first one is raised, after all are handed on
                error = error or exc
        if error is not None:
            raise error


def guarded(fn):
    """``fn`` (a numba function) called inside :func:`held_signals`: wrap every compiled function
    that returns arrays and that Python calls (in the main thread) with this, or call it in the
    block; keep each call short."""
    import functools

    @functools.wraps(fn)
    def call(*args, **kwargs):
        with held_signals():
            return fn(*args, **kwargs)
    return call
