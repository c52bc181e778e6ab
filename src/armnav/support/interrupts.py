"""SIGINT, SIGTERM (and SIGHUP) as one orderly stop: the work ends, what finished is kept, then exit.

:func:`catching` installs handlers for both signals (main thread only; elsewhere it does
nothing). The first signal raises :class:`Interrupted` (a ``KeyboardInterrupt``) in the main
thread, unless the code is inside :func:`deferred` (a few statements that must not be cut
in half, e.g. "write a row, count it"), where it is raised at the end of that block. Every
later signal only counts (:func:`repeats`): the clean-up that keeps the finished work runs
to its end, and may skip optional parts (figures) when asked twice. Before, a second Ctrl-C
landed inside that clean-up and lost the summary.

``immediate=False`` never raises from the handler: the work polls :func:`check` at safe
points (used around Optuna, which must not see an exception in the middle of its own
bookkeeping).
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

# SIGHUP too: a closed terminal or SSH session is a stop like the others
SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
EXIT_CODES = {s: 128 + int(s) for s in SIGNALS}   # as shells report them: 130, 143, 129


class Interrupted(KeyboardInterrupt):
    """The run was stopped by SIGINT (Ctrl-C) or SIGTERM; ``signum`` says which, ``exit_code``
    is 130 or 143. Carries ``kept`` (what was kept, e.g. rows) when the code that stopped set it."""

    def __init__(self, signum: int = signal.SIGINT, kept=None):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
        self.kept = kept

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.signum, 130)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class _State:
    def __init__(self):
        self.active = 0
        self.immediate = True
        self.depth = 0           # inside deferred()
        self.signum = None       # the first signal received
        self.raised = False
        self.count = 0           # signals received so far


_state = _State()


def _handler(signum, frame):
    s = _state
    s.count += 1
    if s.signum is not None:
        return                   # a repeat: counted, the clean-up goes on
    s.signum = signum
    if s.immediate and s.depth == 0:
        s.raised = True
        raise Interrupted(signum)


@contextmanager
def catching(immediate: bool = True, linger: bool = False):
    """Handle SIGINT and SIGTERM as described in the module docstring, inside the block.

    ``linger``: once a signal came, leave the signals ignored after the block instead of
    restoring the old handlers (for a process about to exit: a second Ctrl-C during
    interpreter shutdown would otherwise end it by SIGINT instead of our exit code)."""
    if threading.current_thread() is not threading.main_thread():
        yield _state
        return
    old = {sig: signal.getsignal(sig) for sig in SIGNALS}
    outer = (_state.active, _state.immediate, _state.depth, _state.signum, _state.raised, _state.count)
    _state.active += 1
    _state.immediate = immediate
    _state.depth, _state.signum, _state.raised, _state.count = 0, None, False, 0
    for sig in SIGNALS:
        signal.signal(sig, _handler)
    try:
        yield _state
    finally:
        got = (_state.signum, _state.raised, _state.count)
        _state.active, _state.immediate, _state.depth, _state.signum, _state.raised, _state.count = outer
        if got[0] is not None and _state.active:   # the outer block knows of it: no second raise
            _state.signum, _state.raised, _state.count = got[0], True, _state.count + got[2]
        for sig, h in old.items():
            if linger and got[0] is not None:
                signal.signal(sig, signal.SIG_IGN)
            else:
                signal.signal(sig, h if h is not None else signal.SIG_DFL)


def check() -> None:
    """Raise :class:`Interrupted` if a signal came and has not been raised yet."""
    s = _state
    if s.signum is not None and not s.raised:
        s.raised = True
        raise Interrupted(s.signum)


def pending() -> bool:
    """A signal has come (raised or not)."""
    return _state.signum is not None


def repeats() -> int:
    """How many signals came after the first one."""
    return max(0, _state.count - 1)


@contextmanager
def deferred():
    """A block no signal may cut in half: one that arrives inside is raised at its end."""
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
    if _state.depth == 0 and _state.immediate:
        check()
