"""The Rodas4 kernel of ``_rodas_kernel.py``, compiled for the geometric term set
(:mod:`armnav.terms.compose_geometry`: walls, polygons, the workspace box, self-collision,
MATH.md section 12) in place of the paper's (:mod:`armnav.terms.compose`). Its functions are
named by this file, so numba caches them on disk beside it, apart from the paper's kernel.
"""

from pathlib import Path

from ..terms import compose_geometry as _COMPOSE  # noqa: F401  (read by the kernel's source)

_SOURCE = Path(__file__).with_name("_rodas_kernel.py")
exec(compile(_SOURCE.read_text(), __file__, "exec"), globals())
