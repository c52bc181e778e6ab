"""The composite of several arms (:mod:`armnav.terms.composite`, MATH.md section 11) for
:data:`armnav.terms.GEOMETRY_TERMS`: each arm's own composition is
:mod:`armnav.terms.compose_geometry`'s, so every arm's joints meet the shared polygons, walls
and workspace box and its own links' self pairs through the same term functions as one arm's
(MATH.md section 12); used only by arms in a world that has one of them.

composite.py's source is executed here with that composition: its functions are named by this
file, so numba caches them on disk beside it, apart from the disk-only composite (whose
kernel stays as it is); ``terms._drop_stale_kernel_cache`` drops both when a source changes.
"""

from pathlib import Path

from . import compose_geometry as _COMPOSE  # noqa: F401  (read by composite's source)

_SOURCE = Path(__file__).with_name("composite.py")
exec(compile(_SOURCE.read_text(), __file__, "exec"), globals())
