"""armnav: navigate a planar n-link revolute arm through ordered landmarks to a target
with the switched Lyapunov-based velocity controllers of the LbCS.
"""

from . import _cli_interrupt  # noqa: F401 - first: Ctrl-C during the imports below (see there)
from .batch import simulate_many
from .controller import Controller
from .errors import DomainError, OrderingWarning, ScenarioError
from .model import Model
from .result import Result
from .loading import from_dict, load_scenario
from .scenario import Arm, Control, Landmark, Obstacle, Scenario, Simulation, paper_example
from .families import long_arm
from .simulate import simulate
from .planner import Plan, PlanOptions, plan
from .status import Status
from . import terms

__all__ = [
    "Arm", "Control", "Controller", "DomainError", "Landmark", "Model", "Obstacle", "OrderingWarning", "Plan",
    "PlanOptions", "Result", "Scenario", "ScenarioError", "Simulation", "Status", "from_dict", "load_scenario",
    "compare", "long_arm", "paper_example", "plan", "simulate", "simulate_many", "terms",
]
__version__ = "0.1.0"


def __getattr__(name):   # lazy: `armnav.compare` imports the comparison package only when used
    if name == "compare":
        from .comparison import compare
        return compare
    raise AttributeError(f"module 'armnav' has no attribute {name!r}")
