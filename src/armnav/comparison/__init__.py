"""``armnav compare``: LbCS beside the methods a robotics user would otherwise pick.

The same seeded start poses (:func:`armnav.scenario.sampling.random_poses`) through ``lbcs`` (the
scenario as given), ``lbcs-plan`` (:func:`armnav.plan`, then the planned run), ``rrt-connect``
(OMPL, then Ruckig), ``cbf-qp`` (a barrier QP on joint velocities, qpsolvers + Clarabel) and
``potential-field`` (Khatib), judged by one success definition (:mod:`.judge`). One module per
method; :mod:`.harness` runs them, :mod:`.report` writes the files. The optional packages
(``pip install "armnav[compare]"``) are imported only by the method that needs them.
"""

from .harness import METHODS, Comparison, compare

__all__ = ["METHODS", "Comparison", "compare"]
