"""Ctrl-C while the ``armnav`` command starts up: one line and exit 130, not a traceback.

``armnav/__init__.py`` imports this first, before numpy, scipy and numba load (most of a
second): a KeyboardInterrupt during those imports, or while the arguments are parsed, reaches
the top level before ``cli.main`` catches anything. Only in the process of the ``armnav``
command (``armnav ...`` or ``python -m armnav ...``) is the hook installed; a library user's
KeyboardInterrupt is left alone. Once a SIGINT has come, whatever exception reaches the top is
the interruption's: a C extension whose import the KeyboardInterrupt cut short raises its own
error in its place (numpy's: an ImportError), which would otherwise be a traceback and exit 1.

:func:`late` covers the other end: once ``cli.main`` has its exit code, a Ctrl-C while Python
shuts down would kill the process by SIGINT without a word; there it also prints the line
and exits 130, up to the last exit handler; after that (no Python code runs any more) SIGINT
is ignored and the exit code stays the run's.
"""

from __future__ import annotations

import os
import signal
import sys

# a SIGINT has come to the command's process: from then on an exception that reaches the top is
# the interruption's, whatever its type (a C extension's import, numpy's, turns the
# KeyboardInterrupt raised inside it into an ImportError "could not import module datetime")
_received = False


def _is_cli() -> bool:
    argv = list(getattr(sys, "orig_argv", sys.argv))
    if "-m" in argv[1:]:
        i = argv.index("-m", 1)
        return argv[i + 1:i + 2] == ["armnav"]
    return os.path.basename(sys.argv[0] if sys.argv else "") == "armnav"


def _hook(kind, value, tb, _previous=sys.excepthook):
    if not (issubclass(kind, KeyboardInterrupt) or _received):
        return _previous(kind, value, tb)
    _interrupted(getattr(value, "exit_code", 130))


def _startup_sigint(signum, frame):
    """SIGINT's default action (KeyboardInterrupt), noting that it came."""
    global _received
    _received = True
    raise KeyboardInterrupt


def received() -> bool:
    """Whether a SIGINT has come to the command's process before ``cli.main`` took the signals."""
    return _received


def _interrupted(code: int = 130):
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed pipe: nothing more to say there
            pass
    try:
        sys.stderr.write("armnav: interrupted\n")
        sys.stderr.flush()
    finally:
        os._exit(code)


def late() -> None:
    """In the armnav command's process, from now on SIGINT prints the line and exits 130."""
    import threading
    if _is_cli() and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda signum, frame: _interrupted())


def _ignore_from_here():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


if _is_cli():
    import atexit
    sys.excepthook = _hook
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:   # not when started ignoring it
        signal.signal(signal.SIGINT, _startup_sigint)
    # registered first, so it runs last: past it Python restores SIGINT's default action while it
    # tears down, and a Ctrl-C would end the process by SIGINT without a word; the work is done
    # and its exit code decided by then, so keep the code
    atexit.register(_ignore_from_here)
