"""The terms of the Lyapunov functions: one module each, listed once in :data:`TERMS`.

L_p (eq. 8) is an attractor factor times a bracket (:mod:`armnav.terms.compose`, the one
place where they are put together):

    L_p = F_p (xi + eta_p A_p + sum over TERMS of their values) + eps B,

B the sum of the task-space terms (the obstacle barriers: they keep a floor eps where F_p
vanishes, MATH.md section 8, eq. 8'),

F_p = |X - a_p|^2 / 2 with a_p the target (eq. 7, ``attractor = "target"``) or, for
p <= h, landmark p (``attractor = "landmark"``), and A_p = |X - c_p|^2 / 2 (eq. 6). The
task-space part (F_p, A_p) lives in ``compose``; every joint-space term of the bracket
(the joint-limit barriers of eq. 8, the obstacle barriers of MATH.md section 8, ...) is a
:class:`Term`.

How to add a term
-----------------
Write one module with two numba functions over flat arrays (``@njit``; ``cache=True`` and
``_nrt=False`` when they allocate nothing) and a ``pack``, then add one line to
:data:`TERMS`. A term lives in one of two spaces:

- ``"joint"``: a function of the joint states q (n,) (angles phi_i or lengths l_i, MATH.md
  section 10), like the joint-limit barriers. ``value_grad`` adds dR/dq to ``grad`` and, if
  the term is separable (each part depends on one joint) and ``diag`` is not empty, its
  Hessian's diagonal (then all of it) to ``diag``; ``hess_dense`` adds ``scale`` times its
  Hessian (n, n) to ``hess`` if it is not separable.
- ``"task"``: a function of the joint positions P_0..P_n (eq. 1), like the obstacle
  barriers. ``value_grad`` adds dR/dP_k to ``gp`` (2, n+1); ``hess_dense`` adds ``scale``
  times its Hessian over the points to ``hb`` (n+1, 7): per point k the block
  d2R/dP_k^2 as (xx, xy, yy), then d2R/dP_k dP_{k-1} as (xx, xy, yx, yy). It is written
  once, for every chain: :mod:`armnav.terms.chain_rule` applies the chain rule (revolute and
  prismatic joints alike). A task-space term is a barrier of eq. (8'): weighted by F_p + eps.

The signatures are ``value_grad(t, q, px, py, tp, o, grad, diag, gp) -> (value, margin)`` and
``hess_dense(t, q, px, py, tp, o, scale, hess, hb)``: t the time, px, py (n+1,) the joint
positions already computed (t matters to a time-dependent term: a moving obstacle, whose
``time_dependence(model)`` returns the times where its t-derivative jumps, None when it is
time-invariant for that model), the term's own parameters at ``tp[o:]``; ``margin`` is the
smallest of the quantities that must stay > 0 (its domain; ``inf`` if none). ``pack(model)
-> np.ndarray``: its parameters, flat floats; an empty array makes the term inactive for
that model (skipped, value 0).

Without touching the package, pass ``simulate(..., terms=armnav.terms.TERMS + (my_term,))``:
see ``tests/test_term_seam.py``. The NumPy path (``armnav.core.lyapunov``, the SciPy and RK4
integrators) and the compiled Rodas4 kernel both call these same functions; the kernel uses
the O(n) structured solve for long all-revolute arms only while every active term is
separable. Tests: gradient and Hessian against central differences, as
``tests/test_terms.py`` does for the built-in ones.

Examples
--------
>>> import armnav
>>> [(t.name, t.separable) for t in armnav.terms.TERMS]
[('joint_limits', True), ('obstacles', False), ('moving_obstacles', False)]
>>> res = armnav.simulate(armnav.paper_example(t_final=5.0), terms=armnav.terms.TERMS)
>>> str(res.status)
'timeout'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import joint_limits, obstacles, polygons, self_collision, walls, workspace


@dataclass(frozen=True)
class Term:
    """One joint-space term of the bracket of L_p (see the module docstring)."""

    name: str
    value_grad: Callable
    hess_dense: Callable
    pack: Callable
    separable: bool
    active: Callable = lambda model: True   # False: its value is 0 for this model (skippable)
    space: str = "joint"                    # "joint" (of q) or "task" (of the joint positions)
    # None: time-invariant for this model; else the times where its t-derivative jumps (may be empty)
    time_dependence: Callable = lambda model: None

    def __post_init__(self):
        if self.space not in ("joint", "task"):
            raise ValueError(f"Term.space must be 'joint' or 'task', got {self.space!r}")
        if self.space == "task" and self.separable:
            raise ValueError("a task-space term is not separable in the joint states")

    @classmethod
    def from_module(cls, mod, name: str, separable: bool, active=None, space: str = "joint") -> "Term":
        return cls(name, mod.value_grad, mod.hess_dense, mod.pack, separable,
                   active or (lambda model: True), space)

    @classmethod
    def with_params(cls, name: str, mod, params, space: str = "task") -> "Term":
        """A term of module ``mod`` with its parameters already packed, the same for every model
        (the geometric terms of MATH.md section 12, composed through ``simulate(..., terms=...)``
        until the scenario carries them): ``Term.with_params("walls", walls, walls.pack(...))``."""
        params = np.asarray(params, float)
        return cls(name, mod.value_grad, mod.hess_dense, lambda model: params, separable=False,
                   active=lambda model: params.size > 0, space=space)


# the bracket's joint-space terms, in the order they are summed
TERMS: tuple[Term, ...] = (
    Term.from_module(joint_limits, "joint_limits", separable=True),
    Term.from_module(obstacles, "obstacles", separable=False, active=lambda model: model.m > 0, space="task"),
    # moving obstacles (MATH.md section 11): the same barrier at o(t); inactive without them
    Term("moving_obstacles", obstacles.value_grad_moving, obstacles.hess_dense_moving, obstacles.pack_moving,
         separable=False, active=lambda model: getattr(model, "obstacle_motion", None) is not None,
         space="task", time_dependence=obstacles.time_dependence),
)


MAX_TERMS = 8   # slots in terms.compose (raise it there too)


# -- the geometric terms of MATH.md section 12, from a Model's ``geometry`` record -------------------

def _geometry(model):
    return getattr(model, "geometry", None)


def _pack_polygons(model):
    g = _geometry(model)
    return polygons.records([polygons.convex_ccw(v) for v in g.polygons], g.polygon_safety, g.polygon_beta,
                            g.range) if g is not None and len(g.polygons) else np.zeros(0)


def _pack_walls(model):
    g = _geometry(model)
    return walls.pack(g.walls, g.wall_safety, g.wall_beta, g.range) if g is not None and len(g.walls) else np.zeros(0)


def _pack_workspace(model):
    g = _geometry(model)
    return workspace.pack(g.bounds, 0.0, g.bounds_beta, g.range) if g is not None and g.bounds is not None \
        else np.zeros(0)


def _pack_self(model):
    g = _geometry(model)
    if g is None or not g.self_collision:
        return np.zeros(0)
    rates = None
    if not model.all_revolute:   # each joint's (d angle/dq, d length/dq), MATH.md section 10
        from ..joints import registered
        reg = registered()
        rates = np.array([(reg[int(c)].angle_rate, reg[int(c)].length_rate) for c in model.types], float)
    return self_collision.pack(model.n, g.link_radius, g.self_beta, g.self_range, rates)


def _task_term(name, mod, pack_fn):
    return Term(name, mod.value_grad, mod.hess_dense, pack_fn, separable=False,
                active=lambda model, name=name: _has(model, name),
                space="task")


def _has(model, name) -> bool:
    g = _geometry(model)
    if g is None:
        return False
    if name == "workspace":
        return g.bounds is not None
    if name == "self_collision":
        return bool(g.self_collision) and model.n >= 3   # no two links apart by two below 3
    return len(getattr(g, name)) > 0


# TERMS and the geometric terms (walls, polygons, the workspace box, the arm's own links): the
# term set of a scenario that has any of them (run.model.Model.from_scenario), compiled apart
# from TERMS (terms.compose_geometry) so that the paper's kernel is unchanged
GEOMETRY_TERMS: tuple[Term, ...] = TERMS + (
    _task_term("polygons", polygons, _pack_polygons),
    _task_term("walls", walls, _pack_walls),
    _task_term("workspace", workspace, _pack_workspace),
    _task_term("self_collision", self_collision, _pack_self),
)
GEOMETRY_NAMES = tuple(t.name for t in GEOMETRY_TERMS[len(TERMS):])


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


# the kernel's compiled variants (integrators/, each the kernel's source for another composition)
_KERNEL_VARIANTS = ("_rodas_composite", "_rodas_geometry", "_rodas_composite_geometry")


def _drop_stale_kernel_cache() -> None:
    """numba's disk cache checks only the source file of the function it caches, not the
    functions it calls: the kernel, the composition and the terms (which call the compiled
    chain) would load stale machine code after an edit of another module. Keep a fingerprint
    of every source they compile from beside their cache and drop their cache index when it
    changes (every module of this folder, the joint types, the kernel and its records)."""
    import hashlib
    from pathlib import Path
    here = Path(__file__).parent
    kernel = here.parent / "integrators" / "_rodas_kernel.py"
    sources = (sorted(here.glob("*.py")) + sorted((here.parent / "joints").glob("*.py"))
               + [kernel, kernel.with_name("base.py")]   # base: the kernel's records (KernelRun)
               + [kernel.with_name(f"{stem}.py") for stem in _KERNEL_VARIANTS])
    try:
        digest = hashlib.sha1(b"".join(p.read_bytes() for p in sources)).hexdigest()
        for folder, stem in ((here / "__pycache__", "*"), (kernel.parent / "__pycache__", "_rodas_kernel"),
                             *((kernel.parent / "__pycache__", stem) for stem in _KERNEL_VARIANTS)):
            stamp = folder / f"{stem.replace('*', 'all')}.terms-stamp"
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
