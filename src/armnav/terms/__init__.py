"""The terms of the Lyapunov functions: one module each, listed once in :data:`TERMS`.

L_p (eq. 8) is an attractor factor times a bracket (:mod:`armnav.terms.compose`, the one
place where they are put together):

    L_p = F_p (xi + eta_p A_p + sum over TERMS of their values),

F_p = |X - a_p|^2 / 2 with a_p the target (eq. 7, ``attractor = "target"``) or, for
p <= h, landmark p (``attractor = "landmark"``), and A_p = |X - c_p|^2 / 2 (eq. 6). The
task-space part (F_p, A_p) lives in ``compose``; every joint-space term of the bracket
(the joint-limit barriers of eq. 8, the obstacle barriers of MATH.md section 8, ...) is a
:class:`Term`.

How to add a term
-----------------
Write one module with two numba functions over flat arrays (``@njit``; ``cache=True`` and
``_nrt=False`` when they allocate nothing) and a ``pack``:

- ``value_grad(phi, px, py, tp, o, grad, diag) -> (value, margin)``: the term's value at
  the joint angles phi (n,), with the joint positions px, py (n+1,) of eq. (1) already
  computed, its own parameters at ``tp[o:]``; adds its exact gradient to ``grad`` (n,) and,
  if it is separable (each part depends on one joint) and ``diag`` is not empty, its
  Hessian's diagonal (then all of it) to ``diag`` (n,). ``margin`` is the smallest of the
  quantities that must stay > 0 (its domain; ``inf`` if none).
- ``hess_dense(phi, px, py, tp, o, scale, hess)``: adds ``scale`` times its Hessian (n, n)
  if it is not separable, else does nothing.
- ``pack(model) -> np.ndarray``: its parameters, flat floats; an empty array makes the term
  inactive for that model (skipped, value 0).

then add one line to :data:`TERMS` (or, without touching the package, pass
``simulate(..., terms=armnav.terms.TERMS + (my_term,))``: see ``tests/test_term_seam.py``).
The NumPy path (``armnav.lyapunov``, the SciPy and RK4 integrators) and the compiled Rodas4
kernel both call these same functions; the kernel uses the O(n) structured solve for long
arms only while every active term is separable. Tests: gradient and Hessian against
central differences, as ``tests/test_terms.py`` does for the built-in ones.

Examples
--------
>>> import armnav
>>> [(t.name, t.separable) for t in armnav.terms.TERMS]
[('joint_limits', True), ('obstacles', False)]
>>> res = armnav.simulate(armnav.paper_example(t_final=5.0), terms=armnav.terms.TERMS)
>>> str(res.status)
'timeout'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import joint_limits, obstacles


@dataclass(frozen=True)
class Term:
    """One joint-space term of the bracket of L_p (see the module docstring)."""

    name: str
    value_grad: Callable
    hess_dense: Callable
    pack: Callable
    separable: bool
    active: Callable = lambda model: True   # False: its value is 0 for this model (skippable)

    @classmethod
    def from_module(cls, mod, name: str, separable: bool, active=None) -> "Term":
        return cls(name, mod.value_grad, mod.hess_dense, mod.pack, separable,
                   active or (lambda model: True))


# the bracket's joint-space terms, in the order they are summed
TERMS: tuple[Term, ...] = (
    Term.from_module(joint_limits, "joint_limits", separable=True),
    Term.from_module(obstacles, "obstacles", separable=False, active=lambda model: model.m > 0),
)


MAX_TERMS = 8   # slots in terms.compose (raise it there too)


def pack(terms, model) -> tuple[np.ndarray, np.ndarray]:
    """All terms' parameters as one flat array, and the offset where each term's start
    (MAX_TERMS + 1 entries; unused slots point past the end). An inactive term gets no
    parameters: the compiled functions skip it."""
    parts = [np.asarray(t.pack(model), dtype=float).ravel() if t.active(model) else np.zeros(0) for t in terms]
    off = [0]
    for p in parts:
        off.append(off[-1] + p.size)
    off += [off[-1]] * (MAX_TERMS + 1 - len(off))
    return (np.concatenate(parts) if parts else np.zeros(0)), np.array(off, np.int64)


def _drop_stale_kernel_cache() -> None:
    """numba's disk cache checks only the source file of the function it caches, not the
    functions it calls: the kernel and the composition would load stale machine code after
    an edit of a term module. Keep a fingerprint of every source they compile from beside
    their cache and drop their cache index when it changes."""
    import hashlib
    from pathlib import Path
    here = Path(__file__).parent
    kernel = here.parent / "integrators" / "_rodas_kernel.py"
    sources = sorted(here.glob("*.py")) + [kernel]
    try:
        digest = hashlib.sha1(b"".join(p.read_bytes() for p in sources)).hexdigest()
        for folder, stem in ((here / "__pycache__", "compose"), (kernel.parent / "__pycache__", "_rodas_kernel")):
            stamp = folder / f"{stem}.terms-stamp"
            if stamp.is_file() and stamp.read_text() == digest:
                continue
            if folder.is_dir():
                for index in folder.glob(f"{stem}.*.nbi"):
                    index.unlink()
                folder.mkdir(exist_ok=True)
                stamp.write_text(digest)
            elif folder.parent.is_dir():
                folder.mkdir()
                stamp.write_text(digest)
    except OSError:  # a read-only installation: numba does not cache there either
        pass


_drop_stale_kernel_cache()
