"""The compiled modules for a set of terms: the composition of L_p (:mod:`armnav.terms.compose`)
and the Rodas4 kernel that steps with it (``_rodas_kernel``). The model asks here
(``Model.math``, ``Model.kernel``); the terms layer below knows nothing of the integrator.
"""

from __future__ import annotations

from ..joints import BUILTIN
from ..terms import TERMS

_BUILT: dict = {}


def build(terms, joints=BUILTIN):
    """(compose module, kernel module) for a tuple of terms and of joint types
    (:mod:`armnav.joints`): the package's own (disk-cached) for :data:`TERMS` and the built-in
    joint types, else the compiled chain, the composition and the kernel compiled afresh for
    them (not cached on disk: a first call compiles the kernel, ~20 s)."""
    terms, joints = tuple(terms), tuple(joints)
    if (terms is TERMS or terms == TERMS) and joints == BUILTIN:
        if TERMS not in _BUILT:
            from . import _rodas_kernel
            from ..terms import compose
            _BUILT[TERMS] = (compose, _rodas_kernel)
        return _BUILT[TERMS]
    key = terms if joints == BUILTIN else (terms, joints)
    if key not in _BUILT:
        import importlib.util
        from pathlib import Path
        k = sum(1 for key in _BUILT if key is not TERMS)
        here = Path(__file__).parent.parent / "terms"

        def load(name, path, inject):
            spec = importlib.util.spec_from_file_location(name, path)
            mod = importlib.util.module_from_spec(spec)
            mod.__dict__.update(inject)
            spec.loader.exec_module(mod)
            return mod
        inject = {"_TERMS": terms, "_CACHE": False}
        if joints != BUILTIN:
            inject["_CHAIN"] = load(f"armnav.terms._chain_{k}", here / "chain.py", {"_JOINTS": joints, "_CACHE": False})
        comp = load(f"armnav.terms._compose_{k}", here / "compose.py", inject)
        kern = load(f"armnav.integrators._rodas_kernel_{k}", here.parent / "integrators" / "_rodas_kernel.py",
                    {"_COMPOSE": comp, "_CACHE": False})
        _BUILT[key] = (comp, kern)
    return _BUILT[key]
