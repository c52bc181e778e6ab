"""Forward kinematics of the planar n-link arm (paper Sec. II, eqs. 1-2), revolute form.

The joint angles ``phi`` are relative: link i's heading is ``Phi_i = phi_1 + ... + phi_i``.
All functions are pure and work on NumPy arrays; shapes are given in the docstrings. The
forward kinematics itself is :meth:`armnav.core.chain.Chain.positions` (any mix of revolute and
prismatic joints); these are its all-revolute shorthands.
"""

from __future__ import annotations

import numpy as np


def headings(phi: np.ndarray) -> np.ndarray:
    """Absolute link headings ``Phi_i = sum_{k<=i} phi_k``. (n,) -> (n,)."""
    return np.cumsum(phi, axis=-1)


def joint_positions(base: np.ndarray, lengths: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Joint positions ``P_0 = base, ..., P_n = X`` (eq. 1, offset by the base).

    base (2,), lengths (n,), phi (..., n) -> (..., n+1, 2). The last row is the end effector.
    """
    from .chain import Chain
    return Chain.revolute(base, lengths).positions(phi)


def end_effector(base: np.ndarray, lengths: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """End-effector position ``X = (x, y)`` (eq. 1). phi (..., n) -> (..., 2)."""
    return joint_positions(base, lengths, phi)[..., -1, :]


def levers(points: np.ndarray) -> np.ndarray:
    """Columns of the end-effector Jacobian, ``J_i = dX/dphi_i`` (eq. 2).

    Turning joint i rotates everything beyond ``P_{i-1}`` about it, so
    ``J_i = (-(y - P_{i-1,y}), x - P_{i-1,x})``. points (n+1, 2) -> (n, 2).
    """
    rel = points[-1] - points[:-1]
    return np.stack([-rel[:, 1], rel[:, 0]], axis=-1)


def end_effector_velocity(points: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(xdot, ydot) = sum_i v_i J_i`` (eq. 2). points (n+1, 2), v (n,) -> (2,)."""
    return v @ levers(points)


def reach(lengths: np.ndarray) -> tuple[float, float]:
    """Inner and outer radius of the annulus the end effector can reach about the base.

    Without joint limits the arm reaches ``[max(0, 2 max l - sum l), sum l]``.
    """
    total = float(np.sum(lengths))
    inner = max(0.0, 2.0 * float(np.max(lengths)) - total)
    return inner, total
