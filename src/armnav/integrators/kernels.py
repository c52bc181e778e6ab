"""The compiled modules for a set of terms: the composition of L_p (:mod:`armnav.terms.compose`)
and the Rodas4 kernel that steps with it (``_rodas_kernel``). The model asks here
(``Model.math``, ``Model.kernel``); the terms layer below knows nothing of the integrator.
"""

from __future__ import annotations

from ..terms import TERMS

_BUILT: dict = {}


def build(terms):
    """(compose module, kernel module) for a tuple of terms: the package's own (disk-cached)
    for :data:`TERMS`, else both modules compiled afresh for these terms (not cached on
    disk: a first call compiles the kernel, ~20 s)."""
    terms = tuple(terms)
    if terms is TERMS or terms == TERMS:
        if TERMS not in _BUILT:
            from . import _rodas_kernel
            from ..terms import compose
            _BUILT[TERMS] = (compose, _rodas_kernel)
        return _BUILT[TERMS]
    if terms not in _BUILT:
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
        comp = load(f"armnav.terms._compose_{k}", here / "compose.py", {"_TERMS": terms, "_CACHE": False})
        kern = load(f"armnav.integrators._rodas_kernel_{k}", here.parent / "integrators" / "_rodas_kernel.py",
                    {"_COMPOSE": comp, "_CACHE": False})
        _BUILT[terms] = (comp, kern)
    return _BUILT[terms]
