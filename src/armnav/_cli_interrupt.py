"""Ctrl-C while the ``armnav`` command starts up: one line and exit 130, not a traceback.

``armnav/__init__.py`` imports this first, before numpy, scipy and numba load (most of a
second): a KeyboardInterrupt during those imports, or while the arguments are parsed, reaches
the top level before ``cli.main`` catches anything. Only in the process of the ``armnav``
command (``armnav ...`` or ``python -m armnav ...``) is the hook installed; a library user's
KeyboardInterrupt is left alone.
"""

from __future__ import annotations

import os
import sys


def _is_cli() -> bool:
    argv = list(getattr(sys, "orig_argv", sys.argv))
    if "-m" in argv[1:]:
        i = argv.index("-m", 1)
        return argv[i + 1:i + 2] == ["armnav"]
    return os.path.basename(sys.argv[0] if sys.argv else "") == "armnav"


def _hook(kind, value, tb, _previous=sys.excepthook):
    if not issubclass(kind, KeyboardInterrupt):
        return _previous(kind, value, tb)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed pipe: nothing more to say there
            pass
    try:
        sys.stderr.write("armnav: interrupted\n")
        sys.stderr.flush()
    finally:
        os._exit(getattr(value, "exit_code", 130))


if _is_cli():
    sys.excepthook = _hook
