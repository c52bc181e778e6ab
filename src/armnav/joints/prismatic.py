"""The prismatic joint (MATH.md section 10, the paper's future work): a telescoping link. Its
state is the link's length l_i, within l_min_i < l_i < l_max_i (``[arm] length_limits``); its
relative angle phi_i is fixed (the joint's fixed parameter, its ``initial_angles`` entry).

Kinematics: ``link(q, f) = (f, q)``: the angle's rate is 0 and the length's 1, so the end
effector moves along the link's unit vector u_i. Limits: S = l_i - l_min_i and
S = l_max_i - l_i.
"""

from __future__ import annotations

NAME = "prismatic"
SYMBOL = "l"
KIND = "length"                # q0 is its `lengths` entry, the fixed parameter its `initial_angles` one
UNIT = "length"
SPEED_UNIT = "length/s"
URDF = "prismatic"             # along the link (x of its frame)
MJCF = "slide"
ANGLE_RATE = 0.0
LENGTH_RATE = 1.0


def link(q, f):
    """(the link's relative angle, its length) at the state q, fixed parameter f."""
    return f, q


def limits(lim):
    """[l_i - l_min_i, l_max_i - l_i]: one row ("box", l_min, l_max), and their formulas."""
    j = lim.joint
    lo, hi = lim.length
    return [("box", lo, hi)], [f"l_{j} - l_min_{j}", f"l_max_{j} - l_{j}"]


def box(lim):
    """[l_min_i, l_max_i]."""
    return lim.length
