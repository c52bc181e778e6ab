"""Joint speed limits (MATH.md section 8), beyond the paper.

The controller's joint velocities v = -g f_p (eq. 12) are scaled by one factor

    s(phi) = min(1, min_i vmax_i / |v_i|)  in (0, 1],

so that |s v_i| <= vmax_i for every joint. One common factor keeps the direction of v:
the path in joint space (hence the end-effector path) is the same, only the timing changes,
and dL_p/dt = -s sum g_i f_ip^2 <= 0 still holds, so the proof survives.

s is a minimum, so the scaled right-hand side is Lipschitz but not smooth where the active
joint changes; away from there the Jacobian below is exact.
"""

from __future__ import annotations

import numpy as np


def speed_scales(v: np.ndarray, vmax: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The factor s = min(1, min_i vmax_i / |v_i|) and the joint that sets it (-1 when s = 1),
    for every row: v (..., n), vmax (n,) -> s (...,), index (...,). The one definition of the
    factor (the compiled kernel's is its numba twin in :mod:`armnav.terms.compose`)."""
    v = np.asarray(v, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = vmax / np.abs(v)
    i = np.argmin(ratio, axis=-1)
    if ratio.ndim == 1:   # one velocity (the NumPy right-hand side, per evaluation): no array work
        return (ratio[i], i) if ratio[i] < 1.0 else (1.0, -1)
    r = np.take_along_axis(ratio, i[..., None], axis=-1)[..., 0]
    held = r < 1.0
    return np.where(held, r, 1.0), np.where(held, i, -1)


def speed_scale(v: np.ndarray, vmax: np.ndarray) -> tuple[float, int]:
    """:func:`speed_scales` of one velocity: (s, the joint that sets it or -1). (n,), (n,)."""
    s, i = speed_scales(v, vmax)
    return float(s), int(i)


def limited_velocity(v: np.ndarray, vmax: np.ndarray | None) -> np.ndarray:
    """s v, the velocity within the limits; v itself when there are none. (n,) -> (n,)."""
    if vmax is None:
        return v
    s, _ = speed_scale(v, vmax)
    return v if s == 1.0 else s * v


def limited_velocity_many(v: np.ndarray, vmax: np.ndarray | None) -> np.ndarray:
    """:func:`limited_velocity` row by row. (k, n) -> (k, n)."""
    if vmax is None:
        return v
    return v * speed_scales(v, vmax)[0][:, None]


def limited_jacobian(v: np.ndarray, dv: np.ndarray, vmax: np.ndarray | None) -> np.ndarray:
    """d(s v)/dphi from v (n,) and dv/dphi (n, n).

    Where s < 1 with active joint a, s = vmax_a / |v_a|, ds/dphi = -(s / v_a) dv_a/dphi, so
    d(s v)/dphi = s (dv/dphi - (v / v_a) dv_a/dphi); row a is zero, as |s v_a| = vmax_a.
    """
    if vmax is None:
        return dv
    s, a = speed_scale(v, vmax)
    if a < 0:
        return dv
    return s * (dv - np.outer(v / v[a], dv[a]))
