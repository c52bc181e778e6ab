"""The interface every scenario and every record of a run answers, for K >= 1 arms (issue 25):
``n_arms``, ``arms`` and ``in_arms_tables``. A one-arm scenario or record is its own and only arm
(``arms == (self,)``), as ``ArmsScenario.arms[a]`` and ``ArmsResult.arms[a]`` are one-arm ones; so
code written over ``.arms`` serves every K, and ``in_arms_tables`` says only whether the file is
written as ``[[arms]]`` tables (which decides how it is written and drawn, not how it runs).
"""

from __future__ import annotations


class OneArm:
    """Mixed into the one-arm scenario and records (``Scenario``, ``Result``, ``PhysicsRun``)."""

    in_arms_tables = False   # written as an [arm] file

    @property
    def n_arms(self) -> int:
        """1 (a scenario or run of several arms has K)."""
        return 1

    @property
    def arms(self) -> tuple:
        """``(self,)``: the one arm is this scenario or record itself."""
        return (self,)
