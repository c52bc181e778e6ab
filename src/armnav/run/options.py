"""The run options every driver checks before any work (one arm, :mod:`armnav.simulate`;
several, :mod:`armnav.run.arms_driver`): the method, tolerances, ``dt``, ``max_wall_s`` and ``t_eval``."""

from __future__ import annotations

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from ..integrators import BY_NAME, METHODS
from ..scenario.schema import check_tolerances


RK4_MAX_STEPS = 10_000_000   # more fixed steps than this cannot finish in reasonable time (~1e3 s)


def _options(sc, method, rtol, atol, dt, max_wall_s=None):
    sim = sc.simulation
    method = sim.method if method is None else method
    if method not in METHODS:
        raise ScenarioError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    dt = sim.dt if dt is None else dt
    fixed_step = method in BY_NAME and BY_NAME[method].needs_dt
    if fixed_step and dt is None:
        raise ScenarioError(f"`dt` is required with method = \"{method}\", got none")
    if dt is not None:
        dt = checks.positive("dt", dt)
        if fixed_step and sim.t_final / dt > RK4_MAX_STEPS:
            raise ScenarioError(f"`dt` = {dt!r} needs {sim.t_final / dt:.3g} RK4 steps to reach t_final = "
                                f"{sim.t_final:g}, more than {RK4_MAX_STEPS:.0e} can finish; use a larger `dt` "
                                f"or method = \"auto\"")
    rtol, atol = check_tolerances(sim.rtol if rtol is None else rtol, sim.atol if atol is None else atol)
    opts = {"rtol": rtol, "atol": atol, "dt": dt}
    if max_wall_s is not None:
        opts["max_wall_s"] = checks.positive("max_wall_s", max_wall_s)
    return method, opts


def _check_t_eval(t_eval, t_final):
    if t_eval is None:
        return None
    try:
        t_eval = np.asarray(t_eval, float)
    except (TypeError, ValueError):
        raise ScenarioError(f"`t_eval` must be a list of numbers, got {_short(t_eval)}") from None
    if t_eval.ndim != 1 or t_eval.size == 0:
        raise ScenarioError(f"`t_eval` must be a non-empty 1-D list of times, got {_short(t_eval.tolist())}")
    if not np.all(np.isfinite(t_eval)):
        bad = int(np.flatnonzero(~np.isfinite(t_eval))[0])
        raise ScenarioError(f"`t_eval` must be finite, got {float(t_eval[bad])!r} at index {bad}")
    if t_eval[0] < 0 or t_eval[-1] > t_final or np.any(np.diff(t_eval) <= 0):
        raise ScenarioError(f"`t_eval` must increase strictly within [0, t_final = {t_final:g}], got "
                            f"[{t_eval[0]:g} .. {t_eval[-1]:g}] ({t_eval.size} values)")
    return t_eval


def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."
