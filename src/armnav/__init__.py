"""armnav: navigate planar arms (revolute and prismatic joints, one arm or several in one
workspace) through ordered landmarks to a target, among obstacles that stand or move, with
the switched Lyapunov-based velocity controllers of the LbCS.

The public names load on first use (PEP 562): ``import armnav`` stays cheap, so that
``armnav --help`` or ``armnav example`` do not import numba, and ``armnav.simulate`` pulls in
only what a simulation needs.
"""

from importlib import import_module

from .support import startup_interrupt as _cli_interrupt  # noqa: F401 - first: Ctrl-C during the imports below (see there)

# public name -> the module that defines it
_WHERE = {
    "simulate_many": "studies.batch",
    "Controller": "run.controller",
    "DomainError": "support.errors", "OrderingWarning": "support.errors", "ScenarioError": "support.errors",
    "Model": "run.model",
    "Result": "run.result",
    "Arm": "scenario.schema", "Control": "scenario.schema", "Landmark": "scenario.schema", "Obstacle": "scenario.schema",
    "Polygon": "scenario.schema", "Wall": "scenario.schema", "Workspace": "scenario.schema",
    "Scenario": "scenario.schema", "Simulation": "scenario.schema", "paper_example": "scenario.examples",
    "from_dict": "scenario.loading", "load_scenario": "scenario.loading",
    "compare": "comparison",
    "long_arm": "scenario.families",
    "simulate": "run.driver",
    "Plan": "studies.plan", "PlanOptions": "studies.plan", "plan": "studies.plan",
    "Status": "support.status",
}

__all__ = sorted([*_WHERE, "terms"])
__version__ = "0.1.0"


def __getattr__(name: str):
    if name not in _WHERE:   # a submodule (armnav.terms, armnav.studies.sweep, ...), as after an eager import
        from importlib.util import find_spec
        if name.startswith("_") or find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'armnav' has no attribute {name!r}")
        return import_module(f".{name}", __name__)
    value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value   # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))

