"""Integrators behind :func:`armnav.simulate`. Each one integrates a single mode.

Contract: ``integrate(problem, t0, y0, t_end, events, options) -> Segment``, where
``problem`` gives ``fun(t, y)`` and ``jac(t, y)``, and ``events`` is a list of
:class:`Event`. The integrator stops at the first terminal event (located by root-finding,
not at a step boundary) or at ``t_end``, and returns the steps it took and a dense output.
"""

from .base import Event, Segment

__all__ = ["Event", "Segment", "get_integrator", "resolve_method"]


def resolve_method(scenario, method: str) -> str:
    """The integrator a run uses: ``auto`` is ``compiled`` when it supports the scenario
    (:func:`armnav.integrators.compiled.supports`), else ``scipy``."""
    from ..errors import ScenarioError
    from .compiled import supports
    if method == "auto":
        return "compiled" if supports(scenario) is None else "scipy"
    if method == "compiled":
        why = supports(scenario)
        if why is not None:
            raise ScenarioError(f"`method` = \"compiled\" cannot run this scenario: {why}; use \"auto\" or \"scipy\"")
    return method


def get_integrator(method: str):
    if method == "compiled":
        from .compiled import integrate
    elif method in ("auto", "scipy"):
        from .scipy_ivp import integrate
    elif method == "rk4":
        from .rk4 import integrate
    else:
        raise ValueError(f"unknown method {method!r}")
    return integrate
