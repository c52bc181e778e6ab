"""Integrators behind :func:`armnav.simulate`. Each one integrates a single mode.

Contract: a module with ``integrate(problem, t0, y0, t_end, events, options) -> Segment``
and ``supports(scenario) -> str | None`` (None, or why it cannot run that scenario).
``problem`` is a :class:`~armnav.integrators.base.Problem` (one arm's
:class:`~armnav.core.closed_loop.ModeDynamics` or the composite's ``ArmsDynamics``: ``fun``, ``jac``,
``domain_margin``, ``outside``, ``jumped``, ``kernel_inputs``); ``events`` is a list of the typed events of :mod:`.base`
(:class:`DiskGap`, :class:`Stall`, :class:`Domain`); ``options`` holds ``rtol``, ``atol``
and ``dt``. The integrator stops at the first terminal event (located by root-finding) or at
``t_end``, and returns its steps and a dense output.

To add one: write its module and add one row to :data:`INTEGRATORS`; ``METHODS``, the CLI's
choices, the scenario's ``method`` check and ``auto`` all follow from the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import import_module

from ..support.errors import ScenarioError
from .base import DiskGap, Domain, Event, Problem, Segment, Stall


@dataclass(frozen=True)
class Integrator:
    """One row of the table: ``name`` (the ``method`` value), the module that implements the
    contract, whether ``auto`` may pick it (in table order, the first that supports the
    scenario), whether it needs a fixed step ``dt``, and one line for ``--help``."""

    name: str
    module: str
    auto: bool
    needs_dt: bool
    summary: str

    def load(self):
        return import_module(f"{__package__}.{self.module}")


INTEGRATORS: tuple[Integrator, ...] = (
    Integrator("compiled", "compiled", auto=True, needs_dt=False,
               summary="numba Rodas4 with the exact Jacobian and event location (fast)"),
    Integrator("scipy", "scipy_ivp", auto=True, needs_dt=False,
               summary="SciPy solve_ivp (LSODA, Radau if it fails), the reference"),
    Integrator("rk4", "rk4", auto=False, needs_dt=True,
               summary="the paper's fixed-step RK4 (needs dt)"),
)
BY_NAME = {i.name: i for i in INTEGRATORS}
METHODS = ("auto",) + tuple(BY_NAME)

__all__ = ["DiskGap", "Domain", "Event", "INTEGRATORS", "Integrator", "METHODS", "Problem", "Segment", "Stall",
           "get_integrator", "resolve_method"]


def resolve_method(scenario, method: str) -> str:
    """The integrator a run uses: ``auto`` is the first integrator of the table marked for it
    that supports the scenario; a named one must support it (else ScenarioError)."""
    if method == "auto":
        for row in INTEGRATORS:
            if row.auto and row.load().supports(scenario) is None:
                return row.name
        raise ScenarioError("no integrator supports this scenario")
    if method not in BY_NAME:
        raise ScenarioError(f"`method` must be one of {', '.join(METHODS)}, got {method!r}")
    why = BY_NAME[method].load().supports(scenario)
    if why is not None:
        raise ScenarioError(f"`method` = \"{method}\" cannot run this scenario: {why}; use \"auto\" or \"scipy\"")
    return method


def get_integrator(method: str):
    """The ``integrate`` function of a method (``auto``: resolve it first)."""
    if method not in BY_NAME:
        raise ValueError(f"unknown method {method!r}")
    return BY_NAME[method].load().integrate
