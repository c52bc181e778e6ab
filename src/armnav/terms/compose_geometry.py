"""The composition of L_p (:mod:`armnav.terms.compose`) for :data:`armnav.terms.GEOMETRY_TERMS`:
TERMS and the geometric terms of MATH.md section 12 (polygons, walls, the workspace box, the
arm's own links), used only by a scenario that has one of them.

compose.py's source is executed here with that term set: its functions are named by this
file, so numba caches them on disk beside it, apart from the paper's (whose kernel stays as it
is); ``terms._drop_stale_kernel_cache`` drops both when a source changes.
"""

from pathlib import Path

from . import GEOMETRY_TERMS as _TERMS  # noqa: F401  (read by compose's source)

_SOURCE = Path(__file__).with_name("compose.py")
exec(compile(_SOURCE.read_text(), __file__, "exec"), globals())
