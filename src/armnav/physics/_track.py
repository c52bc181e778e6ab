"""Per-physics-step bookkeeping of the closed loop, compiled: a handful of NumPy calls on
n-vectors each step cost more than MuJoCo's step itself."""

from __future__ import annotations

from numba import njit

# acc layout: running maxima over the run, and over the current record interval
DEMAND, TAU, ERR, SATURATED, INTERVAL_TAU, INTERVAL_ERR, COMMAND = range(7)
NACC = 7


@njit(cache=True)
def demand(v, qvel, kv, limit, acc):
    """Before a step: the servos' unclipped torque kv (v - qvel), as a fraction of the limits."""
    worst = 0.0
    for i in range(v.shape[0]):
        worst = max(worst, abs(kv[i] * (v[i] - qvel[i])) / limit[i])
        acc[COMMAND] = max(acc[COMMAND], abs(v[i]))
    acc[DEMAND] = max(acc[DEMAND], worst)
    if worst > 1.0:
        acc[SATURATED] += 1.0


@njit(cache=True)
def track(v, qvel, force, kv, limit, acc, tau_abs, more):
    """After a step: the torques it applied and the commanded-vs-actual joint speed difference;
    with ``more`` (another step with the same targets follows) also that step's demand."""
    tau = 0.0
    err = 0.0
    for i in range(v.shape[0]):
        f = abs(force[i])
        tau_abs[i] = max(tau_abs[i], f)
        tau = max(tau, f / limit[i])
        err = max(err, abs(v[i] - qvel[i]))
    acc[TAU] = max(acc[TAU], tau)
    acc[ERR] = max(acc[ERR], err)
    acc[INTERVAL_TAU] = max(acc[INTERVAL_TAU], tau)
    acc[INTERVAL_ERR] = max(acc[INTERVAL_ERR], err)
    if more:
        demand(v, qvel, kv, limit, acc)
