"""The Rodas4 kernel of ``_rodas_kernel.py``, compiled for the composite of several arms in a
world of polygons, walls, a workspace box or self-collision (:mod:`armnav.terms.composite_geometry`,
MATH.md sections 11 and 12) in place of one chain's. Its functions are named by this file, so
numba caches them on disk beside it, apart from the disk-only composite's kernel.
"""

from pathlib import Path

from ..terms import composite_geometry as _COMPOSE  # noqa: F401  (read by the kernel's source)

_SOURCE = Path(__file__).with_name("_rodas_kernel.py")
exec(compile(_SOURCE.read_text(), __file__, "exec"), globals())
