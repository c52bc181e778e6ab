"""armnav: navigate a planar n-link revolute arm through ordered landmarks to a target
with the switched Lyapunov-based velocity controllers of the LbCS.

The public names load on first use (PEP 562): ``import armnav`` stays cheap, so that
``armnav --help`` or ``armnav example`` do not import numba, and ``armnav.simulate`` pulls in
only what a simulation needs.
"""

import sys
from importlib import import_module
from types import ModuleType

from . import _cli_interrupt  # noqa: F401 - first: Ctrl-C during the imports below (see there)

# public name -> the module that defines it
_WHERE = {
    "simulate_many": "batch",
    "Controller": "controller",
    "DomainError": "errors", "OrderingWarning": "errors", "ScenarioError": "errors",
    "Model": "model",
    "Result": "result",
    "Arm": "scenario", "Control": "scenario", "Landmark": "scenario", "Obstacle": "scenario",
    "Scenario": "scenario", "Simulation": "scenario", "paper_example": "scenario",
    "from_dict": "loading", "load_scenario": "loading",
    "compare": "comparison",
    "long_arm": "families",
    "simulate": "simulate",
    "Plan": "planner", "PlanOptions": "planner", "plan": "planner",
    "Status": "status",
}

__all__ = sorted([*_WHERE, "terms"])
__version__ = "0.1.0"


def __getattr__(name: str):
    if name not in _WHERE:   # a submodule (armnav.terms, armnav.sweep, ...), as after an eager import
        from importlib.util import find_spec
        if name.startswith("_") or find_spec(f"{__name__}.{name}") is None:
            raise AttributeError(f"module 'armnav' has no attribute {name!r}")
        return import_module(f".{name}", __name__)
    value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value   # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


class _Package(ModuleType):
    """Importing a submodule binds it on its package (``import armnav.simulate`` sets
    ``armnav.simulate``); where a public function has its module's name, keep the function."""

    def __setattr__(self, name, value):
        if isinstance(value, ModuleType) and _WHERE.get(name) == name and value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
