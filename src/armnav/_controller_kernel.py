"""The compiled inner part of :class:`armnav.controller.Controller`: one call of the
integrator's own right-hand side (``integrators/_rodas_kernel.rhs_facts``) with few arguments.

numba checks the type of every argument on each call from Python (~1 us for the dozen
arrays ``rhs_facts`` takes), so the model's arrays travel packed in one buffer, laid out by
:func:`pack`, and are sliced back here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .integrators import _rodas_kernel as k
from .integrators.compiled import mode_params

NPRM = 9


def pack(model) -> tuple[np.ndarray, int]:
    """The buffer of ``model`` for :func:`command`, and its number of vmax entries (0 or n)."""
    n = model.n
    prms = np.concatenate([mode_params(model, p) for p in range(1, model.h + 2)])
    vmax = np.zeros(0) if model.vmax is None else np.asarray(model.vmax, float)
    work = np.zeros(4 * n + 2)   # px, py (n+1 each), tj, dtj (n each)
    buf = np.concatenate([prms, model.lengths, model.joint_max, model.tau, model.gain, vmax, work])
    return np.ascontiguousarray(buf), vmax.shape[0]


@njit(cache=True, error_model="numpy")
def command(phi, buf, p, nv, out):
    """out = the mode-p right-hand side at phi (``rhs_facts``). Returns (min S_k, |dX/dt|, x, y)."""
    n = phi.shape[0]
    o = (p - 1) * NPRM
    prm = buf[o:o + NPRM]
    o = buf.shape[0] - (n + (n - 1) + (n + 1) + n + nv + 4 * n + 2)
    lengths = buf[o:o + n]
    o += n
    jm = buf[o:o + n - 1]
    o += n - 1
    tau = buf[o:o + n + 1]
    o += n + 1
    gain = buf[o:o + n]
    o += n
    vmax = buf[o:o + nv]
    o += nv
    px = buf[o:o + n + 1]
    o += n + 1
    py = buf[o:o + n + 1]
    o += n + 1
    tj = buf[o:o + n]
    o += n
    dtj = buf[o:o + n]
    smin, speed, _, _, _, _, _ = k.rhs_facts(phi, prm, lengths, jm, tau, gain, vmax, px, py, tj, dtj, out)
    return smin, speed, px[n], py[n]
