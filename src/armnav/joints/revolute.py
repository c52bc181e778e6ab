"""The revolute joint (the paper's, Sec. II): its state is the relative angle phi_i, its link's
length l_i is fixed (the joint's fixed parameter).

Kinematics (eq. 1): the link turns by phi_i and keeps its length, so
``link(q, f) = (q, f)``: the angle's rate is 1 and the length's 0 (MATH.md section 10).
Limits (eq. 8, MATH.md sections 3 and 9): joint 1 has S = phi_1 - theta and
S = pi - theta - |phi_1|, every other joint S = phimax_i - |phi_i| (|.| smoothed); with
``[arm] angle_limits`` every joint has S = phi_i - min_i and S = max_i - phi_i (section 12).
"""

from __future__ import annotations

import math

NAME = "revolute"
SYMBOL = "phi"                 # its state's name in columns and summaries: phi_3
KIND = "angle"                 # q0 is its `initial_angles` entry, the fixed parameter its `lengths` one
UNIT = "rad"
SPEED_UNIT = "rad/s"           # of its state's rate (per unit time)
URDF = "revolute"              # what URDF calls it (about z)
MJCF = "hinge"                 # and MJCF
ANGLE_RATE = 1.0               # d(link angle)/dq: constant (a joint type is affine in its state)
LENGTH_RATE = 0.0              # d(link length)/dq


def link(q, f):
    """(the link's relative angle, its length) at the state q, fixed parameter f (numba and NumPy)."""
    return q, f


def limits(lim):
    """The joint's margins as rows (form, a, b) of :mod:`armnav.terms.joint_limits`, and their
    formulas: joint 1 ("low_abs": phi_1 - theta, pi - theta - |phi_1|), joint i >= 2 ("abs":
    phimax_i - |phi_i|). ``lim``: :class:`armnav.joints.Limits`."""
    j = lim.joint
    if lim.angle is not None:   # `[arm] angle_limits`: both sides of a range (MATH.md section 12)
        return [("box", *lim.angle)], [f"phi_{j} - min_{j}", f"max_{j} - phi_{j}"]
    if j == 1:
        return [("low_abs", *box(lim))], ["phi_1 - theta", "pi - theta - |phi_1|"]
    return [("abs", 0.0, lim.phimax)], [f"phimax_{j} - |phi_{j}|"]


def box(lim):
    """The closed range of its state around the domain D: [theta, pi - theta] for joint 1, else
    [-phimax_i, phimax_i]; its ``angle_limits`` range when the arm gives them."""
    if lim.angle is not None:
        return lim.angle
    if lim.joint == 1:
        return lim.theta, math.pi - lim.theta
    return -lim.phimax, lim.phimax
