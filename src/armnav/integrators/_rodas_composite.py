"""The Rodas4 kernel of ``_rodas_kernel.py``, compiled for the composite of several arms.

The kernel's source is executed here with the composite's math (:mod:`armnav.terms.composite`)
in place of one chain's (:mod:`armnav.terms.compose`): one stepper, two compositions. Its
functions are named by this file, so numba caches them on disk beside it, apart from the
one-arm kernel's (``terms._drop_stale_kernel_cache`` drops both when a source changes).
"""

from pathlib import Path

from ..terms import composite as _COMPOSE  # noqa: F401  (read by the kernel's source)

_SOURCE = Path(__file__).with_name("_rodas_kernel.py")
exec(compile(_SOURCE.read_text(), __file__, "exec"), globals())
