"""Several arms in one workspace (MATH.md section 11): the ``[[arms]]`` scenario, the composite
model, its run and its result.

Each arm is a one-arm :class:`~armnav.scenario.Scenario` of its own (chain, landmarks, target,
gains, mode); the composite L = sum_a L_a couples them through the arm-to-arm barriers of
:mod:`armnav.terms.arms`, and one driver (:mod:`armnav.arms.run`) integrates them together,
each arm switching alone.
"""
