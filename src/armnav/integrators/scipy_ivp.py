"""The SciPy adapter: ``solve_ivp`` with a stiff method, an analytic Jacobian and events.

The system is stiff (MATH.md section 6): explicit RK45 needs ~10^6 evaluations on the
paper's example, LSODA and Radau a few thousand.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from ..support.status import message as status_message
from .base import Segment
from ..support.signal_guard import checkpoint


def supports(scenario) -> str | None:
    """Everything a valid scenario can hold."""
    return None


class _Stop(Exception):
    """Raised from the right-hand side to end solve_ivp: out of wall-clock time, or not finite."""


def _guarded(fun, deadline):
    """fun, checked at every call: a non-finite value or a passed deadline ends the run."""
    def checked(t, y):
        f = fun(t, y)
        checkpoint()   # fun ran compiled code; here, between calls, a Ctrl-C acts
        if not np.all(np.isfinite(f)):
            raise _Stop(status_message("why_nonfinite", t=t))
        if deadline is not None and time.perf_counter() >= deadline:
            raise _Stop(status_message("why_out_of_time", t=t))
        return f
    return checked


def _constant(y0):
    y0 = np.asarray(y0, float)
    return lambda t: y0.copy() if np.ndim(t) == 0 else np.repeat(y0[:, None], np.size(t), axis=1)


def integrate(problem, t0, y0, t_end, events, options) -> Segment:
    try:
        return _integrate(problem, t0, y0, t_end, events, options)
    except _Stop as stop:  # the run so far in this mode is lost: the segment ends where it began
        return Segment(t=np.array([float(t0)]), y=np.asarray(y0, float)[None, :], dense=_constant(y0),
                       event_times=[[] for _ in events], nfev=problem.nfev, success=False, message=str(stop))


def _integrate(problem, t0, y0, t_end, events, options) -> Segment:
    fun = _guarded(problem.fun, options.get("deadline"))
    evs = []
    for ev in events:
        def g(t, y, _ev=ev):
            return _ev.value(problem, y, t)
        g.terminal = ev.terminal
        g.direction = -1
        evs.append(g)
    for solver in ("LSODA", "Radau"):  # LSODA is fastest here; Radau is the sturdier fallback
        sol = solve_ivp(fun, (t0, t_end), np.asarray(y0, float), method=solver,
                        jac=problem.jac, events=evs or None, dense_output=True,
                        rtol=options["rtol"], atol=options["atol"])
        if sol.status >= 0:
            break
    stopped = None
    if sol.status == 1:
        for i, ev in enumerate(events):
            if ev.terminal and len(sol.t_events[i]):
                stopped = i
                break
    return Segment(t=sol.t, y=sol.y.T, dense=sol.sol,
                   event_times=[list(map(float, te)) for te in (sol.t_events or [])],
                   stopped_by=stopped, nfev=sol.nfev, njev=sol.njev,
                   success=sol.status >= 0, message=sol.message)
