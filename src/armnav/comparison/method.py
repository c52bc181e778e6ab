"""The one shape of every comparison method: a :class:`Method` record the harness calls.

A method is data, not a module convention: its ``name`` (the table's), the packages it
``requires`` (checked before any work), its ``settings`` (written to compare.json), whether it
runs several arms (``arms``: ``"any"`` or ``"one"``), and three functions

- ``setup(ctx)``: imports, compiling, a first solve (timed apart as ``setup_s``);
- ``run(ctx, q0, deadline) -> outcome``: one start pose q0 (the compound state of every arm)
  within the wall-clock ``deadline`` (``time.perf_counter()``);
- ``judge(ctx, outcome) -> dict``: the row's facts (:class:`armnav.comparison.judge.Row`'s
  fields but method, pose, q and compute_s). The default replays a :class:`Run` through the
  one success definition (:func:`armnav.comparison.judge.replay`); LbCS judges its own Result.

``ctx`` is the harness's :class:`armnav.comparison.harness.Context`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np


@dataclass(frozen=True)
class Run:
    """A sampled joint trajectory: times t (k,), compound states q (k, n) and the method's own
    failure (one sentence) or None."""

    t: np.ndarray
    q: np.ndarray
    failure: str | None = None

    @classmethod
    def failed(cls, q0, why: str) -> "Run":
        """A run that never started: the start pose alone, and why."""
        return cls(np.zeros(1), np.array([q0], float), why)


def _replay(ctx, run: Run) -> dict:
    from .judge import replay
    return replay(ctx, run)


@dataclass(frozen=True)
class Method:
    name: str
    setup: Callable[[Any], Any]
    run: Callable[[Any, np.ndarray, float], Any]
    judge: Callable[[Any, Any], dict] = _replay
    requires: tuple = ()
    settings: dict = field(default_factory=dict)
    arms: str = "any"       # "one": the method takes one arm only (a one-line error for K >= 2)

