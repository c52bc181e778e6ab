"""What a command compiles on first use, and the one line that says so before it starts.

numba compiles the kernel and the NumPy-facing math on their first call and keeps the machine
code in its on-disk cache (beside the sources, or under ``NUMBA_CACHE_DIR``); a later process
loads it in a fraction of a second. :data:`NEEDS` lists, per command, the compiled functions
it calls from Python (their callees compile with them) and how long compiling them all takes
on a 2-core machine (``benchmarks/startup.py`` measures it); :func:`notice` prints the line
when numba's cache lacks any of them::

    from armnav.support.compile_note import notice
    notice("compare")     # before the work starts; silent when everything is cached

A command that is not listed (a new one) passes its own functions and estimate:
``notice("compare", functions=[...], seconds=40)``.
"""

from __future__ import annotations

import os
import sys
from importlib import import_module

# the functions each command calls from Python, as "module:function" under armnav (listed by
# benchmarks/startup.py --commands: what a cold start compiles), and the seconds compiling them
# takes on a quiet 2-core machine (the same script measured 36 s of CPU for `run`, 80 s of wall
# time at load average 6: a loaded machine takes up to twice as long)
_MARGINS = ("terms.joint_limits:margins",)   # the reachability check before every run
_KERNEL = ("integrators._rodas_kernel:run_mode",)
_MANY = ("terms.compose:values_many", "terms.compose:gradients_many")   # sweeps' per-sample facts
_NUMPY = ("terms.compose:value_at", "terms.compose:gradient_at", "terms.compose:hessian_at") + _MANY
_TRACK = ("physics._track:demand", "physics._track:track")
NEEDS: dict[str, tuple[tuple[str, ...], float]] = {
    "run": (_MARGINS + _KERNEL, 40.0),
    "view": (_MARGINS + _KERNEL, 40.0),
    "plan": (_MARGINS + _KERNEL, 40.0),
    "tune": (_MARGINS + _KERNEL, 40.0),
    "compare": (_MARGINS + _KERNEL + _NUMPY, 65.0),
    "sweep": (_MARGINS + _KERNEL + _MANY, 55.0),
    "physics": (_MARGINS + _KERNEL + _TRACK, 45.0),
}
WITHOUT_KERNEL = (_MARGINS + _NUMPY, 25.0)   # --method scipy or rk4: the NumPy-facing math only
# several arms (MATH.md section 11): the composite's own math, and its Rodas4 kernel
ARMS = (_MARGINS + ("terms.composite:arm_values_many",), 60.0)
ARMS_KERNEL = (ARMS[0] + ("integrators._rodas_composite:run_mode",), 80.0)
# walls, polygons, a workspace box or self-collision (MATH.md section 12): the geometric term
# set's own composition and kernel (terms.compose_geometry, integrators._rodas_geometry)
GEOMETRY = (_MARGINS + tuple(f.replace("terms.compose:", "terms.compose_geometry:") for f in _NUMPY), 60.0)
GEOMETRY_KERNEL = (_MARGINS + ("integrators._rodas_geometry:run_mode",), 90.0)
# several arms in such a world: the composite over the geometric composition, and its kernel
ARMS_GEOMETRY = (_MARGINS + ("terms.composite_geometry:arm_values_many",), 70.0)
ARMS_GEOMETRY_KERNEL = (ARMS_GEOMETRY[0] + ("integrators._rodas_composite_geometry:run_mode",), 95.0)


def _dispatcher(ref: str):
    module, name = ref.split(":")
    return getattr(import_module(f"armnav.{module}"), name)


def cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds machine code for ``dispatcher`` (any signature)
    that matches its current source, i.e. whether its first call loads instead of compiling.
    True when it cannot tell (no numba, JIT disabled, a function not cached on disk)."""
    cache = getattr(dispatcher, "_cache", None)
    index = getattr(cache, "_cache_file", None)
    if index is None:   # NullCache (cache=False) or not a dispatcher
        return True
    try:
        return bool(index._load_index())   # empty when missing or stale (the source changed)
    except Exception:  # noqa: BLE001 - an unreadable cache: numba recompiles, but we cannot tell
        return True


def pending(functions) -> list:
    """The ones of ``functions`` (dispatchers or "module:function" names) that must compile."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return []
    out = []
    for f in functions:
        d = _dispatcher(f) if isinstance(f, str) else f
        if not cached(d):
            out.append(d)
    return out


def notice(command: str, *, kernel: bool = True, functions=None, seconds: float | None = None,
           stream=None) -> bool:
    """Print one line to stderr (or ``stream``) if ``command`` must first compile code that
    numba's cache does not hold, with an estimate of how long; returns whether it did.
    ``kernel=False``: the command runs the SciPy or RK4 integrator (no Rodas4 kernel)."""
    listed, estimate = NEEDS.get(command, NEEDS["run"]) if kernel else WITHOUT_KERNEL
    functions = listed if functions is None else functions
    seconds = estimate if seconds is None else seconds
    if not pending(functions):
        return False
    print(f"armnav: compiling the simulation code, once for this installation "
          f"(about {_round(seconds)} on 2 cores; later runs start at once)...",
          file=stream or sys.stderr, flush=True)
    return True


def _round(seconds: float) -> str:
    if seconds < 90:
        return f"{max(5, 5 * round(seconds / 5)):.0f} s"
    return f"{round(seconds / 60):.0f} min"
