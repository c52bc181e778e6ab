"""Progress bars for long work, shown on a terminal only.

``progress_bar`` is a context manager that yields a bar with ``update(n)`` and
``advance_to(value)``. It draws a tqdm bar on standard error when that is a terminal, the
``CI`` environment variable is unset and tqdm is importable; otherwise every call is a
no-op, so callers never need to ask. A bar appears only once the work has taken
``delay`` seconds (one by default), so quick runs print nothing.

    with progress_bar(len(cases), "sweep", unit="run") as bar:
        for case in cases:
            ...
            bar.update()
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager

DELAY = 1.0   # seconds before a bar appears


def enabled(stream=None) -> bool:
    """True when a bar would be shown: ``stream`` (stderr) is a terminal and not in CI."""
    stream = sys.stderr if stream is None else stream
    if os.environ.get("CI"):
        return False
    try:
        if not stream.isatty():
            return False
    except (AttributeError, ValueError):   # no isatty, or a closed stream
        return False
    from importlib.util import find_spec
    return find_spec("tqdm") is not None


class _NullBar:
    """What ``progress_bar`` yields off a terminal: accepts every call, shows nothing."""

    n = 0.0
    total = None

    def update(self, n=1):
        self.n += n

    def advance_to(self, value):
        self.n = max(self.n, value)

    def set_postfix_str(self, s="", refresh=True):
        pass

    def set_description(self, desc=None, refresh=True):
        pass


class _Bar:
    """A tqdm bar with ``advance_to`` for a quantity that grows (e.g. simulated time)."""

    def __init__(self, bar):
        self._bar = bar

    @property
    def n(self):
        return self._bar.n

    @property
    def total(self):
        return self._bar.total

    def update(self, n=1):
        self._bar.update(n)

    def advance_to(self, value):
        if self._bar.total is not None:
            value = min(value, self._bar.total)
        if value > self._bar.n:
            self._bar.update(value - self._bar.n)

    def set_postfix_str(self, s="", refresh=True):
        self._bar.set_postfix_str(s, refresh=refresh)

    def set_description(self, desc=None, refresh=True):
        self._bar.set_description(desc, refresh=refresh)


@contextmanager
def progress_bar(total=None, desc: str = "", unit: str = "it", *, enable: bool | None = None,
                 delay: float = DELAY, bar_format: str | None = None, file=None):
    """A progress bar on ``file`` (stderr) when :func:`enabled`; a no-op bar otherwise.

    ``enable=False`` forces it off, ``enable=True`` forces it on (tests, or a caller that
    knows better); ``None`` decides by :func:`enabled`.
    """
    file = sys.stderr if file is None else file
    show = enabled(file) if enable is None else bool(enable)
    if show:
        try:
            from tqdm import tqdm
        except ImportError:
            show = False
    if not show:
        yield _NullBar()
        return
    bar = tqdm(total=total, desc=desc, unit=unit, file=file, delay=delay, leave=False,
               dynamic_ncols=True, bar_format=bar_format)
    try:
        yield _Bar(bar)
    finally:
        bar.close()


_TIME_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<{remaining}]"


class TimeProgress:
    """Report simulated time to a bar, throttled: at most one update per ``every`` of time
    or ``interval`` seconds of wall clock, whichever comes later. Callable as ``report(t)``.
    """

    def __init__(self, bar, t_total: float, *, steps: int = 500, interval: float = 0.05):
        self.bar = bar
        self.every = t_total / steps
        self.interval = interval
        self._last_t = -float("inf")
        self._last_wall = 0.0

    def __call__(self, t: float) -> None:
        if t - self._last_t < self.every:
            return
        now = time.monotonic()
        if now - self._last_wall < self.interval:
            return
        self._last_t, self._last_wall = t, now
        self.bar.advance_to(t)


@contextmanager
def time_progress(t_total: float, desc: str = "simulating", *, enable: bool | None = None, file=None):
    """A bar over simulated time 0..t_total; yields a ``report(t)`` callable (throttled)."""
    with progress_bar(t_total, desc, unit="t", enable=enable, bar_format=_TIME_FORMAT, file=file) as bar:
        report = TimeProgress(bar, t_total)
        yield report
        bar.advance_to(t_total)
