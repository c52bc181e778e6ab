"""``lbcs`` and ``lbcs-plan``: armnav itself, through its public API.

``lbcs`` is :func:`armnav.simulate` on the scenario as given (with the pose put in, and only
the options that apply to every method: ``t_final``, the speed limit, and ``timing = "limit"``
unless the scenario sets a timing, MATH.md section 8); its row is
the Result's own outcome (``status == "reached"`` with the proof checks kept), time to target,
clearance and margin. ``lbcs-plan`` is :func:`armnav.plan` (escape landmarks where a run stalls)
with the run's budget as its search budget, then the planned run; its row is the plan's
``reached`` and the planned run's facts.
"""

from __future__ import annotations

from . import judge


def _scenario(ctx, phi0):
    from ..scenario.sampling import pose_values, with_values
    return with_values(ctx.lbcs_scenario, pose_values(phi0, ctx.lbcs_scenario))


def _warm(ctx):
    """Compile the kernel once (a short run), so that the runs' compute times exclude it."""
    from ..run.driver import simulate
    simulate(ctx.lbcs_scenario, t_final=min(1.0, ctx.t_final))


class Lbcs:
    NAME = "lbcs"
    REQUIRES = ()
    SETTINGS = {"scenario": "as given (its [control] parameters), at the common speed limit",
                "timing": "the scenario's [control] timing, else \"limit\" (the same path, the fastest joint at the "
                          "limit)", "integrator": "[simulation] method"}

    setup = staticmethod(_warm)

    @staticmethod
    def run(ctx, phi0, deadline):
        from ..run.driver import simulate
        return simulate(_scenario(ctx, phi0), max_wall_s=ctx.budget_s)

    @staticmethod
    def judge(ctx, result):
        return judge.from_result(result)


class LbcsPlan:
    NAME = "lbcs-plan"
    REQUIRES = ()
    SETTINGS = {"planner": "armnav.plan, its defaults", "budget_s": "the run's budget"}

    setup = staticmethod(_warm)

    @staticmethod
    def run(ctx, phi0, deadline):
        from ..studies.plan import plan
        return plan(_scenario(ctx, phi0), budget_s=ctx.budget_s, seed=ctx.seed)

    @staticmethod
    def judge(ctx, planned):
        facts = judge.from_result(planned.result)
        users = len(planned.scenario.user_landmarks)    # the landmarks the plan added do not count
        final = planned.attempts[-1] if planned.attempts else None
        facts["landmarks_visited"] = users if planned.reached else min(getattr(final, "user_passed", 0), users)
        if not planned.reached:
            facts.update(reached=False, time_to_target=None, failure=f"no plan: {planned.reason}")
        return facts
