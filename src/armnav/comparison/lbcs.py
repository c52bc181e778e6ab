"""``lbcs`` and ``lbcs-plan``: armnav itself, through its public API.

``lbcs`` is :func:`armnav.simulate` on the scenario as given (with the pose put in, and only
the options that apply to every method: ``t_final``, the speed limit, and ``timing = "limit"``
unless the scenario sets a timing, MATH.md section 8); its row is
the Result's own outcome (``status == "reached"`` with the proof checks kept), time to target,
clearance and margin. ``lbcs-plan`` is :func:`armnav.plan` (escape landmarks where a run stalls)
with the run's budget as its search budget, then the planned run; its row is the plan's
``reached`` and the planned run's facts (of several arms, each arm's escape landmarks searched
on the composite, as `armnav plan` does).
"""

from __future__ import annotations

from . import judge
from .method import Method


def pose_values(scenario, q) -> dict:
    """A compound pose (every arm's joint states in order) as the variation values that put it
    into ``scenario`` (:func:`armnav.scenario.sampling.with_values`): ``phi_i`` / ``l_i`` of one
    arm, ``arm<a>_phi_i`` of several."""
    from ..scenario.sampling import arm_prefix, pose_values as one
    arms = scenario.arms
    if scenario.n_arms == 1:        # the harness runs a one-arm [[arms]] file as its arm's scenario
        return one(q, scenario)
    values, at = {}, 0
    for a, sc in enumerate(arms):
        values.update({arm_prefix(a) + k: v for k, v in one(q[at:at + sc.arm.n], sc).items()})
        at += sc.arm.n
    return values


def _scenario(ctx, phi0):
    from ..scenario.sampling import with_values
    return with_values(ctx.lbcs_scenario, pose_values(ctx.lbcs_scenario, phi0))


def _warm(ctx):
    """Compile the kernel once (a short run), so that the runs' compute times exclude it."""
    from ..run.driver import simulate
    simulate(ctx.lbcs_scenario, t_final=min(1.0, ctx.t_final))


def _run_lbcs(ctx, phi0, deadline):
    from ..run.driver import simulate
    return simulate(_scenario(ctx, phi0), max_wall_s=ctx.budget_s)


def _run_plan(ctx, phi0, deadline):
    from ..studies.plan import plan
    return plan(_scenario(ctx, phi0), budget_s=ctx.budget_s, seed=ctx.seed)


def _judge_plan(ctx, planned):
    from ..studies.plan import arm_progress
    facts = judge.from_result(planned.result)
    # each arm's own landmarks passed in order on the planned run; the ones the plan added do not
    # count (arm_progress counts the target too, once entered)
    facts["landmarks_visited"] = sum(min(arm_progress(s, r)[0], len(s.user_landmarks))
                                     for s, r in zip(planned.scenario.arms, planned.result.arms))
    if not planned.reached:
        facts.update(reached=False, time_to_target=None, failure=f"no plan: {planned.reason}")
    return facts


LBCS = Method("lbcs", _warm, _run_lbcs, judge=lambda ctx, result: judge.from_result(result),
              settings={"scenario": "as given (its [control] parameters), at the common speed limit",
                        "timing": "the scenario's [control] timing, else \"limit\" (the same path, the fastest "
                                  "joint at the limit)", "integrator": "[simulation] method",
                        "arms": "several arms: the composite L = sum_a L_a (MATH.md section 11)"})
LBCS_PLAN = Method("lbcs-plan", _warm, _run_plan, judge=_judge_plan,
                   settings={"planner": "armnav.plan, its defaults", "budget_s": "the run's budget",
                             "arms": "several arms: escape landmarks per arm, searched on the composite"})
