"""The outcome of a run: :class:`Status` and the sentences that explain it.

The values are the strings written to ``summary.json`` and ``sweep.csv`` (a ``StrEnum``
compares equal to them). Every message a Result (or a run of the rigid-body arm) can carry is
one of the templates below, filled with the run's numbers, so what a status means is read in
one place.
"""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """How a run ended: ``Result.status`` and the ``status`` of ``summary.json``.

    A ``str`` enum: each member compares equal to its value, the string written to
    ``summary.json`` and ``sweep.csv``.

    Attributes
    ----------
    REACHED : str
        ``"reached"``: every landmark visited in order, inside the target disk at ``t_final``.
    STALLED : str
        ``"stalled"``: the end effector stopped short of what its mode needs.
    TIMEOUT : str
        ``"timeout"``: still moving at ``t_final``.
    FAILED : str
        ``"failed"``: the integrator broke down (a valid scenario should not).

    Examples
    --------
    >>> import armnav
    >>> res = armnav.simulate(armnav.paper_example(t_final=5.0))
    >>> res.status is armnav.Status.TIMEOUT, res.status == "timeout"
    (True, True)
    """

    REACHED = "reached"    # every landmark visited in order, inside the target disk at t_final
    STALLED = "stalled"    # the end effector stopped short of what its mode needs
    TIMEOUT = "timeout"    # still moving at t_final
    FAILED = "failed"      # could not go on: the integrator broke down, float64 overflowed, or the
                           # wall-clock budget ran out (the message says which)


STATUSES = tuple(s.value for s in Status)

MESSAGES = {
    "reached": ("reached the target {via}; inside its disk from t = {t_in:.4g}, "
                "{dist:.3g} from its centre at t = {t_end:.4g}"),
    "stalled": ("stalled in mode {p} from t = {t_stall:.4g}: the end effector stopped at "
                "({x:.6g}, {y:.6g}), {gap:.3g} short of {need}; {where} is {dist:.4g} away"),
    "timeout_target": ("timeout: still moving at t = {t_end:.4g} in mode {p}, "
                       "{gap:.3g} outside the target disk"),
    "timeout_landmark": ("timeout: still moving at t = {t_end:.4g} in mode {p}, {gap:.3g} short of "
                         "{need} (landmark {name} at ({cx:g}, {cy:g}))"),
    "failed_integrator": "the integrator failed at t = {t:.6g} in mode {p}: {why}",
    "failed_domain": "the run left the domain D at t = {t:.6g} in mode {p} (a bug: please report it)",
    "failed_obstacle": ("{who} (moving) caught link {link} at t = {t:.6g} in mode {p}: the link's clearance to "
                        "it fell from {before:.4g} at t = 0 to {after:.3g}, lost by {lost:.4g}; the obstacle moves "
                        "faster than the arm can get out of its way"),
    "failed_obstacle_step": ("{who} (moving) closed in on link {link} at t = {t:.6g} in mode {p}: the link's "
                             "clearance to it fell from {before:.4g} at t = 0 to {after:.3g}, lost by {lost:.4g}, "
                             "and rk4's next step (dt = {dt:g}) would cross it; the obstacle moves faster than "
                             "the arm can get out of its way, or `dt` is too large this close to it "
                             "(method = \"auto\" tells which)"),
    "failed_out_of_time": ("out of wall-clock time at t = {t:.6g} in mode {p}: the run took longer than its "
                           "budget (`max_wall_s` = {budget:g} s)"),
    "failed_nonfinite": ("the state is not finite (float64 overflow) from t = {t:.6g}: the scenario's "
                         "lengths, gain, xi, tau or eta are too large"),
    "failed_raised": "the run raised {error}",                       # simulate_many: in the run's place
    "failed_worker": "the worker process running it died (exit codes {codes})",
    # why an integrator stopped (the {why} of failed_integrator)
    "why_max_steps": ("more than {max_steps} steps at t = {t:.6g}; the run is too slow for its `t_final` "
                      "(loosen `rtol`)"),
    "why_step_vanished": ("the step size vanished at t = {t:.6g} (steps could no longer move the time or "
                          "the state beyond rounding); loosen `rtol` / `atol`"),
    "why_nonfinite": ("the right-hand side or L_p is not finite (float64 overflow) after t = {t:.6g}; the "
                      "scenario's lengths, gain, xi, tau or eta are too large"),
    "why_out_of_time": "out of wall-clock time at t = {t:.6g}",
    "why_rk4_obstacle": "rk4 with dt = {dt:g} would {what} at t = {t:.6g} (a moving obstacle)",
    # why a run stalled (appended to "stalled" in parentheses)
    "stall_target": ("it went to the target instead: C, hence every L_p (eq. 8), vanishes there, "
                     "so the target is a minimum of L_p too"),
    "stall_held_back": ("not stuck but held back: the controller asks joint {joint} for {asked:.3g} {unit} "
                        "and {key} allows {limit:.3g}, too slow to move the end effector "
                        "faster than stall_speed; raise {key} or lower stall_speed"),
    "stall_slow": ("slow rather than stuck: the end effector never went faster than {peak:.3g} length "
                   "units per unit time in mode {p}, against stall_speed = {v_stall:.3g}; raise the gains or lower stall_speed "
                   "(it scales with the arm's length; check the scenario's units)"),
    "stall_joint_limit": "joint {joint} is pressed against its limit, {name} = {margin:.2g}",
    # the end effector's speed |dX/dt|, in the scenario's length unit per time unit (not the
    # report's "peak joint speed" in rad/s, or length/s for a prismatic joint)
    "stall_local_minimum": ("L_{p} has a local minimum there, short of the goal (the end effector moved "
                            "at up to {peak:.3g} length units per unit time in this mode, then stopped)"),
    "stall_local_minimum_bare": "L_{p} has a local minimum there, short of the goal",
    # a run of the rigid-body arm (armnav.physics.loop)
    "physics_left_domain": ("the physical arm left the domain D at t = {t:.4g} in mode {p} ({where}): its "
                            "tracking error outgrew the margin the kinematic path keeps (torque limits up to "
                            "{torque:.3g} N m)"),
    "physics_reached": ("reached the target {via} on the rigid-body arm; at t = {t_end:.4g} it is "
                        "{dist:.3g} from the target's centre"),
    "physics_stalled": ("stalled in mode {p}: the end effector stopped at ({x:.6g}, {y:.6g}), "
                        "{gap:.3g} short of {need} ({why})"),
    "physics_timeout": "timeout: still moving at t = {t_end:.4g} in mode {p}, {gap:.3g} short of {need}",
    "physics_diverged": ("the physics simulation diverged at t = {t:.4g}: MuJoCo's joint accelerations or "
                         "angles became non-finite or huge (gravity, gains or masses too large for "
                         "`physics.timestep`)"),
    "physics_obstacle_hit": "; but a link hit an obstacle (min clearance {clearance:.3g})",
    "physics_shape_hit": ("; but link {link} came within link_radius of {shape} at t = {t:.4g} (clearance "
                          "{clearance:.3g})"),
    "physics_shape_contact": "; MuJoCo found {first} in contact from t = {t:.4g} ({steps} physics steps)",
    "physics_left_box": "; but a joint left the workspace box (margin {margin:.3g})",
    "physics_self_hit": "; but two of its links came within 2 x link_radius (clearance {clearance:.3g})",
    "physics_arms_touched": "; but two arms touched (min arm-to-arm clearance {clearance:.3g})",
    "physics_stall_minimum": "the controller's command vanishes there (a minimum of L_p)",
    "physics_stall_motors": "the arm does not move although commanded: the motors cannot move it",
    # several arms (armnav.run.arms_driver): the composite's sentence, and a failure's culprit
    "arms_reached": "every arm reached its target ({k} {arms})",
    "arms_worst": "arm {a}: {message}",
    "arms_reached_one": "reached the target {via}, {dist:.3g} from its centre at t = {t_end:.4g}",
    "arms_stalled_one": ("stalled in mode {p} from t = {t_stall:.4g}: the end effector stopped at "
                         "({x:.6g}, {y:.6g}), {gap:.3g} short of {need}; {where}"),
    "arms_domain_pair": ("arm {a} left the domain D at t = {t:.6g}: its link {link} came within {d:.3g} of "
                         "{point} of arm {b} (a bug: please report it)"),
    "arms_domain": "arm {a} left the domain D at t = {t:.6g} (margin {margin:.3g}; a bug: please report it)",
    "arms_failed": "the integrator failed at t = {t:.6g} (arm {a} nearest its limits): {why}",
    # a squeeze: a state the model can reach, the same sentence from every integrator
    "arms_squeezed_joint": ("arm {a} was squeezed at t = {t:.6g}: {by} pressed its joint {joint} against its "
                            "limit, {name} = {margin:.2g}, with {pair}; the limit's barrier is weighted by the "
                            "arm's attractor factor, which vanishes at its target, so it cannot hold the push "
                            "(move a target or a base)"),
    "arms_squeezed_pair": ("arm {a} was squeezed at t = {t:.6g}: {pair}, pressed by arm {b} against what holds arm "
                           "{a} (its joint limits or an obstacle); no motion of the arms' joints could open the gap "
                           "(move a target or a base)"),
    "arms_budget": ("out of wall-clock time at t = {t:.6g}: the run took longer than its budget "
                    "(`max_wall_s` = {budget:g} s)"),
    # appended to any of the above when a proof check fails (a bug)
    "bug_lyapunov": "; BUG: L_p rose by {rise:.3g} (relative) within a mode",
    "rk4_lyapunov": ("; L_p rose by {rise:.3g} (relative) within a mode: rk4's fixed step does not control its "
                     "error, so this may be the integration's, not the controller's (a smaller `dt` or "
                     "method = \"auto\" tells which)"),
    "bug_domain": "; BUG: the domain D was left (min margin {margin:.3g})",
    "bug_clearance": "; BUG: a link entered an obstacle's safety disk (min clearance {clearance:.3g})",
    "contact_clearance": ("; a link touched an obstacle's safety disk: its clearance came down to {clearance:.3g}, "
                          "at or below the contact tolerance {tol:.3g} (1e-6 of the obstacle's radius + safety)"),
}


def message(kind: str, **values) -> str:
    """The sentence of ``kind`` (a key of MESSAGES) with the run's numbers."""
    return MESSAGES[kind].format(**values)
