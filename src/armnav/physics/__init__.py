"""The arm as a rigid body: the ``[physics]`` table, the MJCF model and the MuJoCo closed loop.

``mujoco`` is an optional dependency (``pip install "armnav[physics]"``); only the closed
loop imports it, and says how to install it when it is missing.
"""

from .spec import PhysicsSpec

__all__ = ["PhysicsSpec"]
