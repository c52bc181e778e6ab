"""The compiled modules for a set of terms: the composition of L_p (:mod:`armnav.terms.compose`)
and the Rodas4 kernel that steps with it (``_rodas_kernel``). The model asks here
(``Model.math``, ``Model.kernel``); the terms layer below knows nothing of the integrator.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from ..joints import BUILTIN
from ..terms import TERMS

_BUILT: dict = {}
_CHAINS: dict = {}
_HERE = Path(__file__).parent.parent / "terms"


def _load(name, path, inject):
    """A module of the package executed afresh from its file, with ``inject`` in its namespace."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    mod.__dict__.update(inject)
    spec.loader.exec_module(mod)
    return mod


def _chain_for(joints):
    """The compiled chain (:mod:`armnav.terms.chain_rule`) for a tuple of joint types."""
    joints = tuple(joints)
    if joints not in _CHAINS:
        k = len(_CHAINS)
        _CHAINS[joints] = _load(f"armnav.terms._chain_{k}", _HERE / "chain_rule.py", {"_JOINTS": joints, "_CACHE": False})
    return _CHAINS[joints]


def clearances(joints=BUILTIN):
    """``clearances_many`` of :mod:`armnav.terms.obstacles` for these joint types: the package's,
    else one compiled for their chain."""
    from ..terms import obstacles
    joints = tuple(joints)
    if joints == BUILTIN:
        return obstacles.clearances_many
    key = ("clearances", joints)
    if key not in _BUILT:
        _BUILT[key] = _load(f"armnav.terms._obstacles_{len(_BUILT)}", _HERE / "obstacles.py",
                            {"_CHAIN": _chain_for(joints), "_CACHE": False}).clearances_many
    return _BUILT[key]


def compiled_key(terms) -> tuple:
    """What the compiled code of a term set depends on: each term's name (the composite finds
    the obstacle slot by it), functions and space. Terms that differ in their parameters only
    (``Term.with_params`` of other geometry, other ranges) share one compile."""
    return tuple((t.name, t.value_grad, t.hess_dense, t.space) for t in terms)


def build(terms, joints=BUILTIN):
    """(compose module, kernel module) for a tuple of terms and of joint types
    (:mod:`armnav.joints`): the package's own (disk-cached) for :data:`TERMS` (and for
    :data:`~armnav.terms.GEOMETRY_TERMS`) and the built-in joint types, else the compiled chain, the composition and the kernel compiled afresh for
    them (not cached on disk: a first call compiles the kernel, ~20 s)."""
    terms, joints = tuple(terms), tuple(joints)
    if (terms is TERMS or terms == TERMS) and joints == BUILTIN:
        if TERMS not in _BUILT:
            from . import _rodas_kernel
            from ..terms import compose
            _BUILT[TERMS] = (compose, _rodas_kernel)
        return _BUILT[TERMS]
    from ..terms import GEOMETRY_TERMS
    if terms == GEOMETRY_TERMS and joints == BUILTIN:   # a scenario with walls, polygons, ...: disk-cached too
        if GEOMETRY_TERMS not in _BUILT:
            from . import _rodas_geometry
            from ..terms import compose_geometry
            _BUILT[GEOMETRY_TERMS] = (compose_geometry, _rodas_geometry)
        return _BUILT[GEOMETRY_TERMS]
    key = compiled_key(terms) if joints == BUILTIN else (compiled_key(terms), joints)
    if key not in _BUILT:
        k = sum(1 for key in _BUILT if key is not TERMS)
        inject = {"_TERMS": terms, "_CACHE": False}
        if joints != BUILTIN:
            inject["_CHAIN"] = _chain_for(joints)
        comp = _load(f"armnav.terms._compose_{k}", _HERE / "compose.py", inject)
        kern = _load(f"armnav.integrators._rodas_kernel_{k}", _HERE.parent / "integrators" / "_rodas_kernel.py",
                     {"_COMPOSE": comp, "_CACHE": False})
        _BUILT[key] = (comp, kern)
    return _BUILT[key]


def build_composite(terms, joints=BUILTIN):
    """(composite module, kernel module) of several arms (:mod:`armnav.terms.composite`) for a
    tuple of terms and of joint types: the package's own (disk-cached; for TERMS, and for
    :data:`~armnav.terms.GEOMETRY_TERMS` ``terms.composite_geometry``), else the composite
    executed afresh over :func:`build`'s composition for them, and the Rodas4 kernel over it
    (not cached on disk: a first call compiles the kernel)."""
    terms, joints = tuple(terms), tuple(joints)
    if (terms is TERMS or terms == TERMS) and joints == BUILTIN:
        from . import _rodas_composite
        from ..terms import composite
        return composite, _rodas_composite
    from ..terms import GEOMETRY_TERMS
    if terms == GEOMETRY_TERMS and joints == BUILTIN:   # arms among walls, polygons, ...: disk-cached too
        from . import _rodas_composite_geometry
        from ..terms import composite_geometry
        return composite_geometry, _rodas_composite_geometry
    key = ("composite", compiled_key(terms), joints)
    if key not in _BUILT:
        k = sum(1 for key in _BUILT if key is not TERMS)
        comp = _load(f"armnav.terms._composite_{k}", _HERE / "composite.py",
                     {"_COMPOSE": build(terms, joints)[0], "_CACHE": False})
        kern = _load(f"armnav.integrators._rodas_composite_{k}", _HERE.parent / "integrators" / "_rodas_kernel.py",
                     {"_COMPOSE": comp, "_CACHE": False})
        _BUILT[key] = (comp, kern)
    return _BUILT[key]
