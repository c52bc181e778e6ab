"""Joint speed limits (MATH.md section 8), beyond the paper.

The controller's joint velocities v = -g f_p (eq. 12) are scaled by one factor

    s(phi) = min(1, min_i vmax_i / |v_i|)  in (0, 1],

so that |s v_i| <= vmax_i for every joint. One common factor keeps the direction of v:
the path in joint space (hence the end-effector path) is the same, only the timing changes,
and dL_p/dt = -s sum g_i f_ip^2 <= 0 still holds, so the proof survives.

s is a minimum, so the scaled right-hand side is Lipschitz but not smooth where the active
joint changes; away from there the Jacobian below is exact.

Timing ``"limit"`` (``[control] timing``, MATH.md section 8) runs the same path at the limit:
s(phi) = min(S, min_i vmax_i / |v_i|) with the cap S = :data:`LIMIT_CAP`. That is the factor
above applied to the gains S g (min(1, vmax / |S v|) S v = min(S, vmax / |v|) v), so every
integrator, its Jacobian and the Controller take it as they take a speed limit today: the
model's gains are S g (:func:`timing_factor`), and the stall speed scales with them.
"""

from __future__ import annotations

import numpy as np

TIMINGS = ("gradient", "limit")   # [control] timing: eq. (12) as it is, or at the speed limit
# the cap S of the "limit" factor: near a critical point of L (a stall, the target's centre)
# v -> 0 and vmax / |v| -> inf; below |v_i| = vmax_i / S the run is the gradient flow sped up
# S times. Measured on the paper's pose (reach rule, 1 rad per unit time): time to target
# 9.11 (S = 10), 3.21 (100), 2.740 (1e3), 2.737 (1e4 and 1e6): 1e3 is within 0.1% of no cap.
LIMIT_CAP = 1e3


def timing_factor(control) -> float:
    """The constant the gains and the stall speed are multiplied by: S under timing
    ``"limit"``, 1 under ``"gradient"`` (or none given)."""
    return LIMIT_CAP if getattr(control, "timing", None) == "limit" else 1.0


def stall_speed(scenario, length: float, timed: bool = True) -> float:
    """The stall test's end-effector speed: ``[simulation] stall_speed``, else 1e-6 x
    ``length`` (the arm's) per unit time; ``timed``: times :func:`timing_factor`. Under timing
    "limit" the speeds are S times eq. (12)'s wherever the cap holds, which it does near every
    critical point of L (v -> 0): there the test is the gradient run's, at the same point of
    the same path (MATH.md section 8)."""
    v = scenario.simulation.stall_speed
    v = 1e-6 * float(length) if v is None else float(v)
    return v * timing_factor(scenario.control) if timed else v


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
