"""The arm as a rigid body: the ``[physics]`` table, the MJCF model and the MuJoCo closed loop.

``mujoco`` is an optional dependency (``pip install "armnav[physics]"``); only the closed
loop imports it, and says how to install it when it is missing.
"""

from ..scenario.physics_table import PhysicsSpec


def run_physics(scenario, spec=None, **kw):
    """The closed loop (see :func:`armnav.physics.loop.run_physics`)."""
    from .loop import run_physics as run
    return run(scenario, spec, **kw)


__all__ = ["PhysicsSpec", "run_physics"]
