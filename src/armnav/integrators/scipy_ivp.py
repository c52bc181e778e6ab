"""The SciPy adapter: ``solve_ivp`` with a stiff method, an analytic Jacobian and events.

The system is stiff (MATH.md section 6): explicit RK45 needs ~10^6 evaluations on the
paper's example, LSODA and Radau a few thousand.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .base import Segment


def supports(scenario) -> str | None:
    """Everything a valid scenario can hold."""
    return None


def integrate(problem, t0, y0, t_end, events, options) -> Segment:
    evs = []
    for ev in events:
        def g(t, y, _ev=ev):
            return _ev.value(problem, y)
        g.terminal = ev.terminal
        g.direction = -1
        evs.append(g)
    for solver in ("LSODA", "Radau"):  # LSODA is fastest here; Radau is the sturdier fallback
        sol = solve_ivp(problem.fun, (t0, t_end), np.asarray(y0, float), method=solver,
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
