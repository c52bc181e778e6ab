"""Automatic escape landmarks: ``armnav plan`` (issue #10).

When a run stalls short of a landmark or the target (a local minimum of L_p, a jam against the
joint limits, an obstacle trap), the planner inserts landmarks of its own (``auto = true``)
before the goal the arm failed to reach, and tries again, until the run reaches the target
through every user landmark in order or the budget is spent. The outcome is a plain scenario:
its run is an ordinary LbCS run (one Lyapunov function per mode, dL_p/dt <= 0, D and obstacle
clearance kept, checked as on every run), and ``armnav run planned.toml`` reproduces it.

The search (greedy, with widening and backtracking):

1. Run the scenario as given. If it reaches, that is the plan (no landmark added).
2. Otherwise run the user's landmarks alone under each attractor allowed. A run's *progress*
   is (user goals passed in order, the target counting once entered; minus the closest the end
   effector came to the next user goal after passing the previous one); more is better.
3. From the most promising start, each round inserts a chain of automatic landmarks just before
   the goal the best run missed. Candidates: points of poses on straight joint-space paths (the
   joint box is convex, so they are in D) from where the missed goal's mode began, and from the
   stalled pose, to poses that reach the goal far from the joint limits (1-3 points, 4 and 6 for
   a jam); for a jam, the pressed joint turned away from its limit, and "into the jam, then curl
   up near the base"; for an obstacle trap, points around the nearest obstacle; points around
   where the run stopped and where it came closest to the goal (wider each round without
   progress); random reachable points. Rounds alternate wide automatic landmarks (AUTO_RADIUS of
   the arm's length) and the user's size. Every candidate is judged by a full run
   (``stop_on_stall``, the compiled path under ``auto``); a round ends at the first candidate
   that gets through; otherwise the best is kept if it gains MIN_GAIN of the arm's length.
4. After rounds without progress, or at ``max_landmarks``, the last chain is taken out again
   (backtracking); past its share of the budget, the next attractor's start gets its turn.

Each trial is a full simulation from t = 0, so what is kept is exactly what ``armnav run`` does.

K >= 1 arms (an ``[[arms]]`` file, MATH.md section 11): every trial runs the arms together (the
composite); progress is summed over the arms, and each round proposes landmarks for every arm
still short of its goals (the least advanced first, the arms' candidates interleaved), including
points around the nearest other arm where it stopped, for an arm stuck behind one. K = 1 is the
search above, step for step.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..support import checks
from ..support.errors import DomainError, OrderingWarning, ScenarioError
from ..support.files import json_text, write_text
from ..core.clearance import distances
from ..core.kinematics import joint_positions, reach
from ..scenario.schema import Landmark, Scenario, state_scale
from ..support.text import count, short
from .workspace_route import World, clearance, route, waypoints

DEFAULT_BUDGET_S = 5.0
DEFAULT_MAX_LANDMARKS = 8
DEFAULT_CANDIDATES = 12
PATIENCE = 2            # rounds without progress before backtracking
JAMMED = 0.3            # rad: a stall with a joint this close to its limit is a jam
MIN_GAIN = 0.02         # progress that earns an automatic landmark, as a fraction of the arm's length
ROUTE_PADS = (0.03, 0.06)    # a workspace route's clearance, as fractions of the arm's length (OMPL's
                             # constricted, n = 10: its passage is 0.2 of the chain wide)
ROUTE_CELL = 0.02            # the route grid's cell, a fraction of the arm's length
ROUTE_SPACING = 0.1          # a route's waypoints at most this far apart (a fraction of the length), or only
                             # its turning points: both are tried
BLOCKED = 0.1           # another arm this close (a fraction of the stuck arm's length, beyond r_a + r_b)
                        # is in its way: it is offered detours of its own
MIN_WALL_S = 1e-6       # s: the max_wall_s of a run started when the budget is spent (simulate needs > 0)
AUTO_RADIUS = 0.06      # wide automatic landmarks: this fraction of the arm's length (measured on the
                        # paper's arm: 1.5 planned 3 of 5 poses that 0.5 could not; near obstacles 0.5
                        # does better, so both are tried)


def attractors() -> tuple[str, ...]:
    """The attractors this installation's controller has (``[control] attractor``)."""
    from ..scenario.sampling import known_attractors
    return known_attractors()


# -- options --------------------------------------------------------------------------------

def _workers(value) -> int:
    """As ``sweep``: an integer >= 1, and not more processes than this machine can run."""
    import os
    checks.integer("workers", value, 1)
    cores = os.cpu_count() or 1
    if value > max(64, 4 * cores):
        raise ScenarioError(f"`workers` = {value} is more worker processes than this machine can run "
                            f"({cores} cores; at most {max(64, 4 * cores)})")
    return value


@dataclass(frozen=True)
class PlanOptions:
    """How :func:`plan` searches. Checked when built (one-line ScenarioError naming the option).

    :func:`plan` builds one from its keyword options; ``armnav plan``'s options are the same
    (``--budget-s``, ``--max-landmarks``, ``--attractor``, ``--max-trials``, ``--seed``,
    ``--workers``).

    Parameters
    ----------
    budget_s : float, default 5.0
        Wall-clock seconds from the start of the plan, for everything it does: the
        reachability checks, the run of the scenario as given, the trials and the final run of
        the planned scenario (each run gets what is left as its ``max_wall_s``; a compile in
        progress is counted but cannot be cut). When it runs out, the plan stops with the best
        it has (:attr:`Plan.out_of_budget` says where); 0 runs the scenario as given only,
        as ``armnav run`` does (to its t_final, no wall-clock limit), and searches nothing.
        Unit: s. Constraint: >= 0.
    max_landmarks : int, default 8
        Automatic landmarks at most, per arm. Constraint: integer >= 0.
    attractor : str or None, default None
        ``None`` lets the planner choose among :func:`attractors` (``"target"``,
        ``"landmark"``), else one of them fixes ``[control] attractor``.
    max_trials : int or None, default None
        A cap on simulations (besides the budget), e.g. for reproducible plans and tests.
        Constraint: integer >= 0.
    candidates : int, default 12
        Candidate landmarks judged per round. Constraint: integer >= 1.
    seed : int, default 0
        Seed of the random candidates: same options and seed, same plan, unless the budget
        ends the search. Constraint: integer >= 0.
    workers : int, default 1
        Processes for a round (1: this one; more pays off only when a run takes tens of
        milliseconds or more). Constraint: integer >= 1, at most max(64, 4 x cores).

    Raises
    ------
    ScenarioError
        An option out of its range, or an unknown attractor.

    Examples
    --------
    >>> import armnav
    >>> armnav.PlanOptions(budget_s=2.0, max_trials=50).max_landmarks
    8
    >>> armnav.PlanOptions(budget_s=-1)
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `budget_s` must be >= 0, got -1.0
    """

    budget_s: float = DEFAULT_BUDGET_S
    max_landmarks: int = DEFAULT_MAX_LANDMARKS
    attractor: str | None = None
    max_trials: int | None = None
    candidates: int = DEFAULT_CANDIDATES
    seed: int = 0
    workers: int = 1

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "budget_s", checks.nonnegative("budget_s", self.budget_s))   # seconds
        checks.integer("max_landmarks", self.max_landmarks, 0)
        if self.attractor is not None and self.attractor not in attractors():
            raise ScenarioError(f"`attractor` must be one of {', '.join(map(repr, attractors()))}, "
                                f"got {short(self.attractor)}")
        if self.max_trials is not None:
            checks.integer("max_trials", self.max_trials, 0)
        checks.integer("candidates", self.candidates, 1)
        checks.integer("seed", self.seed, 0)
        _workers(self.workers)


# -- what was tried -------------------------------------------------------------------------

@dataclass(frozen=True)
class Attempt:
    """One simulation of the search: which automatic landmarks, what happened, how far it got."""

    index: int
    attractor: str
    auto: tuple[tuple[int, int, float, float], ...]   # (arm, position in its landmark list, x, y)
    status: str
    message: str
    user_passed: int          # user landmarks passed in order (+1 once inside the target)
    to_go: float              # distance from where the run ended to the next user goal's disk
    kept: bool = False        # the search went on from this attempt
    stage: str = ""           # "given", "attractor", "candidate", "final"
    proof_ok: bool = True     # dL_p/dt <= 0, D and obstacle clearance kept (else never kept)

    def as_dict(self) -> dict:
        return {"index": self.index, "stage": self.stage, "attractor": self.attractor,
                "auto_landmarks": [{"arm": a + 1, "position": p, "center": [x, y]} for a, p, x, y in self.auto],
                "status": self.status, "why": self.message, "user_goals_passed": self.user_passed,
                "distance_to_go": self.to_go, "kept": self.kept, "proof_ok": self.proof_ok}


@dataclass(eq=False)
class Plan:
    """What :func:`plan` returns: the planned scenario, its run, and every attempt of the search.

    ``auto_landmarks`` (the landmarks the planner added) and ``attractor`` (the planned
    scenario's ``[control] attractor``) are read-only properties.

    Parameters
    ----------
    scenario : Scenario
        The planned scenario: the user's landmarks with the automatic ones in between (their
        ``auto`` is True). ``armnav run`` on its TOML (``planned.toml``) repeats the run exactly.
    result : Result
        The run of ``scenario``.
    reached : bool
        Whether that run reached the target through every user landmark in order.
    reason : str
        One sentence: why the plan succeeded or, if not, how far it got and why it stopped.
    attempts : list of Attempt
        Every simulation of the search, in order (what ``plan.json`` lists): its automatic
        landmarks, status, why it failed, how far it got.
    time_s : float
        Wall-clock seconds the plan took. Unit: s.
    options : PlanOptions
        The options the search ran with.
    reach : list, default []
        The reachability verdict of every landmark and the target within the joint limits.
    out_of_budget : str or None, default None
        Where the budget ran out (``"during the run of the scenario as given"``, ``"during the
        final run of planned.toml"``, ``"before the final run of planned.toml"``), or None when it
        did not: then ``result`` is the best run the
        search has (a trial's, or the run cut at the budget) and ``reached`` is False.

    Examples
    --------
    >>> import armnav
    >>> p = armnav.plan(armnav.paper_example(), budget_s=300, max_trials=2)   # room for a first compile
    >>> p.reached, p.auto_landmarks, p.result.status == "reached"
    (True, [], True)
    >>> p.reason
    'reaches the target through every user landmark in order as given (1 trial)'
    """

    scenario: Scenario
    result: object
    reached: bool
    reason: str
    attempts: list[Attempt]
    time_s: float
    options: PlanOptions
    reach: list = field(default_factory=list)
    out_of_budget: str | None = None

    @property
    def auto_landmarks(self) -> list[Landmark]:
        """Every arm's automatic landmarks, arm by arm."""
        return [lm for _, _, lm in auto_landmarks(self.scenario)]

    @property
    def attractor(self) -> str:
        return getattr(self.scenario.control, "attractor", "target")

    def summary(self) -> dict:
        """What ``plan.json`` holds.

        Returns
        -------
        dict
            ``reached``, ``reason``, the run's ``status`` and ``message``, ``attractor``,
            ``auto_landmarks`` (position, center, radius, eta), the landmark counts, ``time_s``,
            ``trials``, the options, ``out_of_budget`` (where the budget ran out, or null),
            ``reachability``, ``proof`` (the run's three proof checks)
            and ``attempts``; strict JSON once written (a missing number is null).
        """
        o = self.options
        return {
            "reached": self.reached,
            "reason": self.reason,
            "status": self.result.status,
            "message": self.result.message,
            "attractor": self.attractor,
            "auto_landmarks": [{"arm": a + 1, "position": i, "center": list(lm.center), "radius": lm.radius,
                                "eta": lm.eta} for a, i, lm in auto_landmarks(self.scenario)],
            "n_landmarks": sum(len(s.landmarks) for s in self.scenario.arms),
            "n_user_landmarks": sum(len(s.user_landmarks) for s in self.scenario.arms),
            "time_s": self.time_s,
            "trials": len([a for a in self.attempts if a.stage != "final"]),
            "budget_s": o.budget_s,
            "max_landmarks": o.max_landmarks,
            "max_trials": o.max_trials,
            "seed": o.seed,
            "out_of_budget": self.out_of_budget,
            "reachability": [{"disk": r.label, "verdict": r.verdict} for r in self.reach],
            "proof": {"lyapunov_nonincreasing": bool(self.result.lyapunov_nonincreasing),
                      "domain_kept": bool(self.result.domain_kept),
                      "clearance_kept": all(bool(r.clearance_kept) for r in self.result.arms)},
            "attempts": [a.as_dict() for a in self.attempts],
        }

    def report(self) -> str:
        """The few lines ``armnav plan`` prints: found or not, the reason, the attractor and
        the automatic landmarks.

        Returns
        -------
        str
        """
        head = "plan found" if self.reached else "no plan found"
        several = len(self.scenario.arms) > 1
        auto = ", ".join((f"arm {a + 1} " if several else "") + f"({lm.center[0]:.4g}, {lm.center[1]:.4g})"
                         for a, _, lm in auto_landmarks(self.scenario)) or "none"
        trials = len([a for a in self.attempts if a.stage != "final"])
        return "\n".join([f"plan:          {head} ({count(trials, 'trial')} in {self.time_s:.3g} s)",
                          f"               {self.reason}",
                          f"attractor:     {self.attractor}",
                          f"auto landmarks: {auto}"])

    OUTPUTS = ("planned.toml", "plan.json", "summary.json", "trajectory.csv")
    FIGURES = ("workspace.png", "angles.png", "lyapunov.png")

    def write(self, out, *, figures: bool = False, force: bool = False) -> list[str]:
        """Write planned.toml, plan.json, the run's summary.json and trajectory.csv (and with
        ``figures`` its PNGs) in a folder.

        The folder is owned as ``armnav run`` owns its folder
        (:class:`~armnav.present.output_folders.OutputFolder`: locked, staged, moved in together, armnav's
        stale files removed).

        Parameters
        ----------
        out : str or path
            The output folder (created if missing).
        figures : bool, default False
            Also write the run's workspace.png, angles.png and lyapunov.png.
        force : bool, default False
            Replace files in ``out`` that armnav did not write (else refused, before writing).

        Returns
        -------
        list of str
            The names written.
        """
        from ..present.output_folders import OutputFolder
        names = self.OUTPUTS + (self.FIGURES if figures else ())
        with OutputFolder(out, "plan", names=names, force=force) as folder:
            self.write_staged(folder, figures=figures)
            return folder.commit()

    def write_staged(self, folder, *, figures: bool = False) -> None:
        """Stage the outputs in an entered :class:`~armnav.present.output_folders.OutputFolder` (its commit is
        the caller's).

        Parameters
        ----------
        folder : OutputFolder
            An entered output folder; the files go to its staging area.
        figures : bool, default False
            Also stage the run's figures.
        """
        head = ("# Planned by `armnav plan`: landmarks with `auto = true` were added by the planner.\n"
                f"# {'Plan found' if self.reached else 'NO plan found'}: {self.reason}\n")
        write_text(folder.path("planned.toml"), head + self.scenario.to_toml())
        write_text(folder.path("plan.json"), json_text(self.summary()))   # strict: inf -> null
        self.result.write_summary(folder.path("summary.json"))
        self.result.write_csv(folder.path("trajectory.csv"))
        if figures:
            self.result.save_figures(folder.stage_dir(self.FIGURES))


# -- the search -----------------------------------------------------------------------------

def _quiet(fn, *a, **kw):
    """Build a scenario without the OrderingWarning: added landmarks break Def. 3's ordering,
    which rule `reach` does not need."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        return fn(*a, **kw)


def with_landmarks(base: Scenario, landmarks, attractor: str | None = None) -> Scenario:
    """One arm's ``base`` with this landmark list (and attractor, when given)."""
    changes = {"landmarks": tuple(landmarks)}
    if attractor is not None and attractor != getattr(base.control, "attractor", "target"):
        changes["control"] = replace(base.control, attractor=attractor)
    return _quiet(base.replace, **changes)


def user_only(sc, attractor: str):
    """Every arm with its user landmarks alone, under this attractor (shared by the arms)."""
    out = sc
    for a, s in enumerate(sc.arms):
        out = with_arm(out, a, with_landmarks(s, [lm for lm in s.landmarks if not lm.auto]))
    if attractor != getattr(out.control, "attractor", "target"):
        out = _quiet(out.replace, control=replace(out.control, attractor=attractor))
    return out


def with_arm(sc, a: int, arm_sc: Scenario):
    """``sc`` with arm ``a``'s one-arm scenario replaced (a one-arm scenario: ``arm_sc`` itself)."""
    return sc.replace_arm(a, arm_sc) if sc.in_arms_tables else arm_sc


def goals(sc) -> int:
    """User goals of every arm: its user landmarks and its target."""
    return sum(len(s.user_landmarks) + 1 for s in sc.arms)


def auto_landmarks(sc) -> list[tuple[int, int, Landmark]]:
    """(arm, position in that arm's landmark list, landmark) of every automatic landmark."""
    return [(a, i, lm) for a, s in enumerate(sc.arms) for i, lm in enumerate(s.landmarks) if lm.auto]


def progress(sc, result) -> tuple[int, float]:
    """Of K >= 1 arms: the sums over the arms of :func:`arm_progress` (each arm's own landmarks
    and target, on the composite's run)."""
    per = [arm_progress(s, r) for s, r in zip(sc.arms, result.arms)]
    return sum(p for p, _ in per), sum(d for _, d in per)


def arm_progress(sc: Scenario, result) -> tuple[int, float]:
    """(user goals passed in order, with the target counting once entered; the closest the end
    effector came to the disk of the next user goal since it passed the previous one, 0 when all
    are passed) of one arm's scenario and its run record."""
    lms = sc.landmarks
    passed = min(len(result.switch_times), len(lms))
    user_passed = sum(1 for lm in lms[:passed] if not lm.auto)
    if result.status == "reached":
        return len(sc.user_landmarks) + 1, 0.0
    nxt = next((lm for lm in lms[passed:] if not lm.auto), sc.target)
    # closest approach since the last user goal passed: a run that went by the next goal (and
    # on to the target, under the target attractor) got further than one that never came near
    last = max((i for i in range(passed) if not lms[i].auto), default=None)
    since = result.t >= (result.switch_times[last] if last is not None else 0.0)
    d = np.hypot(*(result.end_effector[since] - np.asarray(nxt.center)).T)
    return user_passed, max(0.0, float(d.min()) - nxt.radius)


def _better(a, b, step: float = 1e-9) -> bool:
    """Progress a beats b: more goals passed, else closer by more than ``step``."""
    return a[0] > b[0] or (a[0] == b[0] and a[1] < b[1] - step)


class _Search:
    """The search on the composite of K >= 1 arms: its trials, their records and the budget;
    each arm's candidate landmarks come from its :class:`_Arm`."""

    def __init__(self, scenario, opts: PlanOptions, clock):
        self.scenario = scenario
        self.opts = opts
        self.clock = clock
        self.rng = np.random.default_rng(opts.seed)
        self.attempts: list[Attempt] = []
        self.parts = [_Arm(s, opts, self.rng) for s in scenario.arms]
        self.total = sum(part.total for part in self.parts)
        # the arms' link radii (their pair terms keep links r_a + r_b apart, MATH.md section 11)
        self.link_radii = tuple(s.arm.link_radius for s in scenario.arms)
        sim = scenario.simulation
        # trials: stop a stalled run early; the compiled path wherever it applies (also for a scenario
        # that asks for the paper's RK4: only the final run uses the scenario's own method)
        self.trial_sim = replace(sim, stop_on_stall=True, method="auto", dt=None)
        self.rounds = 0
        self.cached: dict = {}

    # budget
    def left(self) -> bool:
        o = self.opts
        if o.max_trials is not None and len(self.attempts) >= o.max_trials:
            return False
        return self.clock() < o.budget_s

    def left_s(self) -> float:
        """Seconds of the budget left (<= 0 once it is spent)."""
        return self.opts.budget_s - self.clock()

    def wall_left(self) -> float:
        """``max_wall_s`` for the next run: what is left of the budget (a run started with
        none left stops at its first check, after its first mode or ~50 ms of it)."""
        from .executor import MAX_WALL_S
        return min(max(self.left_s(), MIN_WALL_S), MAX_WALL_S)

    def trial_scenario(self, sc):
        return _quiet(sc.replace, simulation=self.trial_sim)

    def run(self, scs: list, attractor: str, stage: str):
        """Simulate trial scenarios (in order; fewer if the budget runs out) -> [(sc, result, attempt)]."""
        from ..run.driver import simulate
        out = []
        todo = []
        for sc in scs:
            if not self.left():
                break
            key = self._key(sc)
            if key in self.cached:
                continue
            todo.append((key, sc))
            if self.opts.max_trials is not None and len(self.attempts) + len(todo) >= self.opts.max_trials:
                break
        if self.opts.workers > 1 and len(todo) > 1:
            from .batch import simulate_many
            # each trial ends at the budget, as below
            results = simulate_many([self.trial_scenario(sc) for _, sc in todo], workers=self.opts.workers,
                                    max_wall_s=self.wall_left())
            through = [i for i, ((_, sc), r) in enumerate(zip(todo, results)) if self._through(sc, r)]
            if through:   # as in one process: the round ends at the first candidate that gets through
                results = results[:through[0] + 1]
        else:
            results = []
            for _, sc in todo:
                if not self.left() and results:
                    break
                # a trial ends at the budget (a run cut there is `failed`, never kept)
                r = simulate(self.trial_scenario(sc), max_wall_s=self.wall_left())
                results.append(r)
                if self._through(sc, r):
                    break   # the rest of the round cannot do better
        for (key, sc), r in zip(todo, results):
            att = self._record(sc, r, attractor, stage)
            self.cached[key] = (sc, r, att)
            out.append((sc, r, att))
        return out

    @staticmethod
    def _through(sc, r) -> bool:
        """The run reached every arm's target through its user landmarks, keeping the proof checks."""
        return r.status == "reached" and r.proof_ok and progress(sc, r)[0] == goals(sc)

    def _key(self, sc):
        return (getattr(sc.control, "attractor", "target"),
                tuple(tuple((lm.center, lm.radius, lm.eta, lm.auto) for lm in s.landmarks) for s in sc.arms))

    def _record(self, sc, r, attractor, stage, kept=False) -> Attempt:
        passed, to_go = progress(sc, r)
        if not r.proof_ok:   # a run that broke a proof check counts as no progress at all
            passed, to_go = -1, math.inf
        auto = tuple((a, i, float(lm.center[0]), float(lm.center[1])) for a, i, lm in auto_landmarks(sc))
        att = Attempt(len(self.attempts), attractor, auto, r.status, r.message, passed, to_go, kept, stage,
                      bool(r.proof_ok))
        self.attempts.append(att)
        return att

    def keep(self, att: Attempt):
        self.attempts[att.index] = replace(att, kept=True)

    def _stuck(self, sc, r) -> list[int]:
        """The arms that have not passed all their user goals, the least advanced first (the
        fewest goals passed, then the furthest from the next)."""
        per = [(arm_progress(s, x), len(s.user_landmarks) + 1) for s, x in zip(sc.arms, r.arms)]
        stuck = [a for a, ((p, _), g) in enumerate(per) if p < g]
        return sorted(stuck, key=lambda a: (per[a][0][0] - per[a][1], -per[a][0][1]))

    def room(self, sc, a: int) -> int:
        """Automatic landmarks arm ``a`` may still get (``max_landmarks`` is per arm)."""
        return self.opts.max_landmarks - sum(lm.auto for lm in sc.arms[a].landmarks)

    def full(self, sc, r) -> bool:
        """Every arm still short of its goals has its ``max_landmarks`` automatic landmarks."""
        return all(self.room(sc, a) <= 0 for a in self._stuck(sc, r))

    def proposals(self, sc, r, widen: int) -> list:
        """This round's candidate scenarios: for every arm short of its goals, the composite
        with a chain of automatic landmarks inserted before the goal that arm missed; the arms'
        lists interleaved, the least advanced arm first."""
        self.rounds += 1   # wide and narrow landmarks in turn, round by round (a round stays short)
        scs, rs = sc.arms, r.arms
        lists = []
        for a in self._stuck(sc, r):
            part = self.parts[a]
            rad = part.auto_radii[(self.rounds - 1) % len(part.auto_radii)]
            # the other arms where the run left them: an arm stuck behind one gets landmarks around it
            others = [(scs[b].arm.chain.positions(np.asarray(rs[b].final_angles, float)),
                       self.link_radii[a] + self.link_radii[b]) for b in range(len(scs)) if b != a]
            one = []
            for chain in part.candidates(scs[a], rs[a], widen, rad, self.room(sc, a), others):
                inserted = part.insert(scs[a], rs[a], chain, rad)
                if inserted is None:
                    continue
                try:
                    one.append(with_arm(sc, a, inserted))
                except ScenarioError:
                    continue
            lists.append(one)
            # or the other arm in the way yields: a detour of its own, away from this arm
            for b in self._blockers(sc, r, a):
                rad_b = self.parts[b].auto_radii[0]
                yields = []
                for chain in self.parts[b].yields(scs[b], rs[b], scs[a].arm.chain.positions(
                        np.asarray(rs[a].final_angles, float)), rad_b, self.room(sc, b)):
                    inserted = self.parts[b].insert(scs[b], rs[b], chain, rad_b)
                    if inserted is not None:
                        try:
                            yields.append(with_arm(sc, b, inserted))
                        except ScenarioError:
                            continue
                lists.append(yields)
        return [c for group in itertools.zip_longest(*lists) for c in group if c is not None]

    def _blockers(self, sc, r, a: int) -> list[int]:
        """The other arms that ended within BLOCKED of arm ``a``'s links (beyond their r_a + r_b)."""
        scs, rs = sc.arms, r.arms
        pts_a = scs[a].arm.chain.positions(np.asarray(rs[a].final_angles, float))
        out = []
        for b in range(len(scs)):
            if b == a:
                continue
            pts_b = scs[b].arm.chain.positions(np.asarray(rs[b].final_angles, float))
            gap = min(float(np.min(distances(pts_a, pts_b))), float(np.min(distances(pts_b, pts_a))))
            if gap - self.link_radii[a] - self.link_radii[b] < BLOCKED * self.parts[a].total:
                out.append(b)
        return out


def world_of(sc: Scenario) -> World:
    """The static geometry of one arm's scenario: its polygons, walls and workspace box
    (issue 26's keys) and its disks (with their safety)."""
    polys = tuple(np.asarray(p.vertices, float) for p in sc.polygons)
    walls = np.array([w.segment for w in sc.walls], float).reshape(-1, 2, 2)
    box = sc.workspace
    disks = np.array([(*ob.center, ob.radius + ob.safety) for ob in sc.obstacles], float).reshape(-1, 3)
    return World(polys, walls, None if box is None else np.asarray(box.bounds, float), disks)


class _Arm:
    """One arm's candidate escape landmarks: its reach, joint box and goal poses (its own
    one-arm scenario; the composite's run record of it)."""

    def __init__(self, scenario: Scenario, opts: PlanOptions, rng):
        self.scenario = scenario
        self.opts = opts
        self.rng = rng
        arm = scenario.arm
        self.base = np.array(arm.base, float)
        self.chain = arm.chain           # any joint types: a pose is the joint states (angles, lengths)
        self.total = float(np.sum(arm.max_lengths()))
        # the annulus the scenario checks its disks against (a prismatic arm: 0 to its longest reach)
        self.annulus = (0.0, reach(arm.max_lengths())[1]) if arm.prismatic else reach(arm.lengths)
        from .reachability import _inside, joint_box
        self.box = _inside(joint_box(scenario), 1e-3)
        radii = [lm.radius for lm in scenario.user_landmarks] or [scenario.target.radius]
        small = float(np.median(radii))
        # automatic landmarks' radii: wide ones first (a waypoint need not be hit closely, and an
        # early switch keeps the arm out of jams), then the user's own size (near obstacles)
        self.auto_radii = [max(small, AUTO_RADIUS * self.total)] + ([small] if AUTO_RADIUS * self.total > small else [])
        self.goal_poses: dict = {}     # goal centre -> poses that put X there (witnesses)
        self.world = world_of(scenario)

    def routes(self, starts, goal) -> list[np.ndarray]:
        """Chains of waypoints along the end effector's shortest workspace routes (kept
        ROUTE_PADS clear of every polygon, wall, disk and the box, within reach) from each start
        to the goal's centre: the turning points alone, and cut ROUTE_SPACING apart."""
        inner, outer = self.annulus
        cell = ROUTE_CELL * self.total
        if self.world.bounds is not None:
            region = self.world.bounds
        else:
            region = np.c_[self.base - outer, self.base + outer]
        out = []
        for pad_f in ROUTE_PADS:
            pad = pad_f * self.total

            def allowed(p, pad=pad):
                d = np.hypot(*(p - self.base).T)
                return (d > inner + pad) & (d < outer - pad)
            for start in starts:
                path, grid = route(self.world, start, goal.center, region=region, pad=pad, cell=cell, allowed=allowed)
                if path is None or len(path) < 3:
                    continue
                for spacing in (math.inf, ROUTE_SPACING * self.total):
                    pts = waypoints(grid, path, spacing=spacing)[:-1]   # the goal itself is the last
                    if len(pts) and not any(len(c) == len(pts) and np.allclose(c, pts) for c in out):
                        out.append(pts)
        return out

    def _x(self, phi):
        return self.chain.positions(np.asarray(phi, float))[..., -1, :]

    def _goal_poses(self, center, radius):
        key = tuple(center)
        if key not in self.goal_poses:
            from .reachability import comfortable_poses
            self.goal_poses[key] = comfortable_poses(self.scenario, center, radius, seed=self.opts.seed)
        return self.goal_poses[key]

    def candidates(self, sc: Scenario, r, widen: int, rad: float, room: int, others=()) -> list[np.ndarray]:
        """Candidate chains of automatic landmarks of radius ``rad``, each (j, 2) centres in
        visiting order (at most ``room``), to insert before the goal that this arm's record
        ``r`` missed; ``others``: (joint positions, r_a + r_b) of every other arm where it stopped."""
        lms = sc.landmarks
        passed = min(len(r.switch_times), len(lms))
        goal = lms[passed] if passed < len(lms) else sc.target
        seg = r.mode == r.mode[-1]
        phi_0 = np.asarray(r.angles[int(np.argmax(seg))], float)   # where the missed goal's mode began
        phi_s = np.asarray(r.final_angles, float)
        x_s = np.asarray(r.final_end_effector, float)
        k = self.opts.candidates
        chains = []
        # joint-space paths (inside D: the joint box is convex) from where the mode began, and from
        # where it stalled, to poses that reach the goal far from the joint limits; one, two or
        # three landmarks along each (a jam needs the arm to unfold on the way, not only to move)
        lo, hi = self.box[:, 0], self.box[:, 1]
        # a prismatic joint's distance to its limits in radians' stead: its stroke counts as pi
        unit = state_scale(self.box, self.chain.prismatic)
        near = np.minimum(phi_s - lo, hi - phi_s) / unit
        jammed = bool(near.min() < JAMMED)   # a joint pressed to its limit (else: a local minimum, a trap)

        def even(m):
            return np.arange(1, m + 1) / (m + 1)
        if self.world.beyond_disks:   # polygons, walls, a box: the end effector's routes around them first
            chains += self.routes([x_s, self._x(phi_0)], goal)
        for j, phi_g in enumerate(self._goal_poses(goal.center, goal.radius)):
            plans = [(phi_0, even(1)), (phi_0, even(2)), (phi_0, even(3)), (phi_s, (0.3,)), (phi_s, (0.6,)),
                     (phi_s, even(2))]
            if jammed and j < 2:   # longer chains hold the arm closer to the path (a curled jam needs 4-8)
                plans += [(phi_s, even(4)), (phi_s, even(6)), (phi_0, even(4)), (phi_0, even(6))]
            for start, fractions in plans:
                chains.append(np.array([self._x(start + f * (phi_g - start)) for f in fractions]))
        singles = []
        # the stalled pose unfolded (every revolute joint after the first towards straight; a
        # prismatic joint keeps its length)
        unfold = phi_s.copy()
        turns = ~self.chain.prismatic
        turns[0] = False
        unfold[turns] *= 0.4
        singles.append(self._x(unfold))
        # a jam: each joint near its limit turned back from it, alone (a landmark there pulls X
        # along -J_i, which turns that joint away from its barrier)
        for i in np.argsort(near)[:2]:
            if near[i] > JAMMED:
                break
            away = 1.0 if phi_s[i] - lo[i] < hi[i] - phi_s[i] else -1.0
            for turn in (0.6, 1.2):
                q = phi_s.copy()
                q[i] = np.clip(q[i] + away * turn * unit[i], lo[i], hi[i])
                singles.append(self._x(q))
        # around where it stopped and where it came closest to the goal, widening without progress
        ee = r.end_effector[seg] if np.any(seg) else r.end_effector
        closest = ee[int(np.argmin(np.hypot(*(ee - np.asarray(goal.center)).T)))]
        scale = 0.12 * self.total * (1.6 ** min(widen, 5))
        for anchor in (x_s, closest):
            for _ in range(max(1, k // 3)):
                rho = scale * math.sqrt(self.rng.uniform(0.05, 1.0))
                a = self.rng.uniform(0, 2 * math.pi)
                singles.append(anchor + rho * np.array([math.cos(a), math.sin(a)]))
        # curl up near the base: from a jam the arm often gets through by folding up and then
        # stretching out again in another shape (measured: the common jam short of the paper's LM1)
        for _ in range(3 if jammed else 0):
            rho = self.total * self.rng.uniform(0.06, 0.2)
            a = self.rng.uniform(0, 2 * math.pi)
            curl = self.base + rho * np.array([math.cos(a), math.sin(a)])
            singles.append(curl)
            chains.append(np.array([x_s, curl]))   # into the jam first, then curl up from there
        # an obstacle trap: around the obstacle nearest to the stalled arm, on all sides
        if sc.obstacles:
            pts_s = self.chain.positions(phi_s)
            centers = np.array([ob.center for ob in sc.obstacles], float).reshape(-1, 2)
            gaps = distances(pts_s, centers).min(axis=0) - np.array([ob.radius + ob.safety for ob in sc.obstacles])
            ob = sc.obstacles[int(np.argmin(gaps))]
            ring = ob.radius + ob.safety + 2.0 * self.auto_radii[0]
            for a in np.linspace(0, 2 * math.pi, 8, endpoint=False) + self.rng.uniform(0, math.pi / 4):
                singles.append(np.asarray(ob.center) + ring * np.array([math.cos(a), math.sin(a)]))
        # anywhere the arm can reach (exploration)
        for _ in range(max(2, k // 4)):
            singles.append(self._x(self.rng.uniform(self.box[:, 0], self.box[:, 1])))
        # stuck behind another arm: around the point of the nearest other arm closest to this one
        if len(others):
            pts_s = self.chain.positions(phi_s)
            gaps = [float(np.min(distances(pts_s, pts_b))) - need for pts_b, need in others]
            pts_b, need = others[int(np.argmin(gaps))]
            d = distances(pts_s, pts_b)
            near_b = pts_b[np.unravel_index(int(np.argmin(d)), d.shape)[1]]
            ring = need + 2.0 * self.auto_radii[0]
            for a in np.linspace(0, 2 * math.pi, 8, endpoint=False) + self.rng.uniform(0, math.pi / 4):
                singles.append(near_b + ring * np.array([math.cos(a), math.sin(a)]))
        chains += [np.array([p]) for p in singles]
        return [c for c in chains if len(c) <= room and len(self._admissible(sc, c, rad)) == len(c)]

    def yields(self, sc: Scenario, r, other: np.ndarray, rad: float, room: int) -> list[np.ndarray]:
        """Detours for this arm when it is in another arm's way (``other``: that arm's joint
        positions where it stopped): single landmarks curled up near this arm's base, and reachable
        points, the furthest from the other arm of a few drawn, before the goal it is heading to."""
        if room <= 0:
            return []
        pts = []
        for _ in range(3):
            rho = self.total * self.rng.uniform(0.06, 0.2)
            a = self.rng.uniform(0, 2 * math.pi)
            pts.append(self.base + rho * np.array([math.cos(a), math.sin(a)]))
        drawn = np.array([self._x(self.rng.uniform(self.box[:, 0], self.box[:, 1])) for _ in range(8)])
        far = distances(other, drawn).min(axis=0)   # (8,): each point's distance to the other arm's links
        pts += list(drawn[np.argsort(-far)[:2]])
        return [np.array([p]) for p in pts if len(self._admissible(sc, np.array([p]), rad)) == 1]

    def _admissible(self, sc: Scenario, pts: np.ndarray, pad: float) -> np.ndarray:
        inner, outer = self.annulus
        d = np.hypot(*(pts - self.base).T)
        ok = (d < outer - pad) & (d > inner + pad)
        for ob in sc.obstacles:
            ok &= np.hypot(*(pts - np.asarray(ob.center)).T) > ob.radius + ob.safety + pad
        for lm in list(sc.landmarks) + [sc.target]:
            ok &= np.hypot(*(pts - np.asarray(lm.center)).T) > lm.radius + pad
        if self.world.beyond_disks:
            ok &= clearance(self.world, pts) > pad
        return pts[ok]

    def insert(self, sc: Scenario, r, chain, radius: float) -> Scenario | None:
        """``sc`` with automatic landmarks at the centres ``chain`` (j, 2), of this radius, just
        before the goal ``r`` missed."""
        lms = list(sc.landmarks)
        passed = min(len(r.switch_times), len(lms))
        goal = lms[passed] if passed < len(lms) else sc.target
        new = [Landmark((float(c[0]), float(c[1])), radius, goal.eta, name="auto landmark", auto=True)
               for c in chain]
        try:
            return with_landmarks(sc, lms[:passed] + new + lms[passed:])
        except ScenarioError:
            return None



def plan(scenario: Scenario, **options) -> Plan:
    """Plan a run through the scenario's landmarks from its initial pose, adding automatic
    escape landmarks where runs stall.

    The scenario as given is tried first, then the user's landmarks alone under each
    attractor; from the most promising, each round inserts candidate landmarks (``auto =
    True``) just before the goal the best run missed, until a run reaches the target through
    every user landmark in order or the budget is spent. Every run is a plain LbCS run, its
    proof checked as always; one that breaks a check is never kept. ``armnav plan`` is this
    function.

    Parameters
    ----------
    scenario : Scenario or ArmsScenario
        What to plan, of K >= 1 arms; its ``[control] switching`` must be ``"reach"``. Several
        arms are searched on the composite (the arms run together): an arm short of its goals,
        stuck behind an obstacle or another arm, gets automatic landmarks of its own
        (``max_landmarks`` per arm), and the plan reaches when every arm does.
    **options
        The fields of :class:`PlanOptions`: ``budget_s``, ``max_landmarks``, ``attractor``,
        ``max_trials``, ``candidates``, ``seed``, ``workers``.

    Returns
    -------
    Plan
        The planned scenario and its run (the best attempt when no plan was found:
        ``reached`` is then False and ``reason`` says why).

    Raises
    ------
    ScenarioError
        Before any work: bad options; rule ``paper`` (added landmarks break Def. 3's ordering,
        which it needs); a landmark or the target that the joint limits provably keep out of
        reach.
    TypeError
        ``scenario`` is not a :class:`Scenario`.

    Examples
    --------
    >>> import armnav
    >>> p = armnav.plan(armnav.paper_example(), budget_s=300, max_trials=2)   # room for a first compile
    >>> p.reached, len(p.auto_landmarks), p.attractor
    (True, 0, 'target')
    >>> sorted(p.summary())[:4]
    ['attempts', 'attractor', 'auto_landmarks', 'budget_s']
    """
    from ..scenario.arms import ArmsScenario
    if not isinstance(scenario, (Scenario, ArmsScenario)):
        raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")
    opts = PlanOptions(**options)
    from ..core.clearance import require_static
    require_static(scenario, "`armnav plan` (its escape landmarks around obstacles)")
    if scenario.control.switching != "reach":
        raise ScenarioError(f"`control.switching` must be \"reach\" for `armnav plan` (added landmarks break "
                            f"the ordering of Def. 3 that rule \"paper\" needs), got {scenario.control.switching!r}")
    start = time.perf_counter()   # the budget covers everything from here: proofs, compiles, runs
    if opts.attractor is not None:   # the planned run's attractor, also when the scenario reaches as given
        scenario = _quiet(scenario.replace, control=replace(scenario.control, attractor=opts.attractor))
    from .reachability import scenario_reach
    arms = scenario.arms
    reachable = []
    for a, s in enumerate(arms):   # every arm's disks, named as its [[arms]] table names them
        found = scenario_reach(s, deadline=start + opts.budget_s)
        reachable += found if not scenario.in_arms_tables else \
            [replace(r, label=f"arms[{a}].{r.label}") for r in found]
    for r in reachable:
        if r.verdict == "unreachable":
            raise ScenarioError(r.sentence())

    def clock():
        return time.perf_counter() - start

    search = _Search(scenario, opts, clock)
    own = getattr(scenario.control, "attractor", "target")
    best = None

    def consider(item):
        nonlocal best
        if item is not None and (best is None or _better(_score(item), _score(best))):
            best = item

    def _score(item):
        return (item[2].user_passed, item[2].to_go)

    from ..run.driver import simulate
    if opts.budget_s == 0:
        return _as_given_only(scenario, search, own, opts, reachable, clock)
    # 1. the scenario as given, with its own method, within the budget: what `armnav run`
    # refuses (rk4 leaving D) is refused here, before any search
    given = simulate(_quiet(scenario.replace, simulation=replace(scenario.simulation, stop_on_stall=True)),
                     max_wall_s=search.wall_left())
    ran_out = "during the run of the scenario as given" if out_of_time(given) else None
    att = search._record(scenario, given, own, "given")
    as_given = (scenario, given, att)
    search.cached[search._key(scenario)] = as_given
    consider(as_given)
    goal_count = goals(scenario)
    done = att.user_passed == goal_count
    # 2. the user's landmarks alone, under each attractor allowed
    choices = [opts.attractor] if opts.attractor else sorted(attractors(), key=lambda a: a != "landmark")
    roots = []
    if not done:
        for a in choices:
            for item in search.run([user_only(scenario, a)], a, "attractor"):
                consider(item)
                roots.append(item)
    # 3-4. insert automatic landmarks, greedily, with widening and backtracking; from the most
    # promising attractor first, then (with the rest of the budget) from the others
    roots.sort(key=lambda it: (-it[2].user_passed, it[2].to_go))
    roots = roots or [best]
    phase = 0
    stack = [roots[0]]
    stale = 0

    def phase_over():
        share = (phase + 1) / len(roots)
        if opts.max_trials is not None and len(search.attempts) >= share * opts.max_trials:
            return True
        return clock() >= share * opts.budget_s

    while not best[2].user_passed == goal_count and search.left():
        if phase + 1 < len(roots) and phase_over():
            phase += 1
            stack, stale = [roots[phase]], 0
        sc, r, att = stack[-1]
        full = search.full(sc, r)
        if full or stale > PATIENCE:
            if len(stack) > 1:
                stack.pop()
                stale = 0
                continue
            if full:
                if phase + 1 < len(roots):
                    phase += 1
                    stack, stale = [roots[phase]], 0
                    continue
                break
        a = getattr(sc.control, "attractor", "target")
        tried = search.run(search.proposals(sc, r, stale), a, "candidate")
        if not tried:
            if not search.left():
                break
            stale += 1
            continue
        top = None
        for item in tried:
            if top is None or _better(_score(item), _score(top)):
                top = item
        # a landmark must buy real progress (a goal, or MIN_GAIN of the arm's length closer)
        if _better(_score(top), _score(stack[-1]), MIN_GAIN * search.total):
            search.keep(top[2])
            stack.append(top)
            consider(top)
            stale = 0
        else:
            stale += 1
    # 5. the final run, exactly what `armnav run planned.toml` does, within what is left of the
    # budget; past it, the best the search has (the plan and its trial run), said so
    planned, result, final = best
    refused = None
    if ran_out is None and search.left_s() <= 0:
        ran_out = "before the final run of planned.toml"
    if ran_out is None:
        try:
            run = simulate(planned, max_wall_s=search.wall_left())
        except DomainError as exc:   # the scenario's own (rk4) method refuses what the trials found
            refused = str(exc)
            planned, result, final = as_given   # the scenario as given, which step 1 ran with this method
            run = simulate(planned, max_wall_s=search.wall_left()) if search.left_s() > 0 else None
        if run is None or out_of_time(run):
            ran_out = "during the final run of planned.toml"
        else:
            result = run
            final = search._record(planned, result, getattr(planned.control, "attractor", "target"), "final")
    reached = (ran_out is None and result.status == "reached" and result.proof_ok
               and final.user_passed == goal_count)
    elapsed = clock()
    reason = _reason(reached, result, final, search, opts, reachable, elapsed, ran_out)
    if refused is not None:
        reason = f"the best plan's run was refused ({refused}); planned.toml is the scenario as given: {reason}"
    return Plan(scenario=planned, result=result, reached=reached, reason=reason, attempts=search.attempts,
                time_s=elapsed, options=opts, reach=reachable, out_of_budget=ran_out)


def _as_given_only(scenario, search, own, opts, reachable, clock) -> "Plan":
    """``budget_s`` = 0: the scenario as given, run exactly as `armnav run` runs it (its own
    t_final, no wall-clock limit), and no search: planned.toml is the scenario itself."""
    from ..run.driver import simulate
    result = simulate(scenario)
    att = search._record(scenario, result, own, "given")
    reached = result.status == "reached" and result.proof_ok and att.user_passed == goals(scenario)
    if reached:
        reason = (f"{_reaches(scenario)} as given ({count(1, 'trial')}) "
                  f"with `budget_s` = 0: no search")
    else:
        reason = (f"no plan: `budget_s` = 0 runs the scenario as given only ({count(1, 'trial')}, no "
                  f"search), and its run {result.message}")
        if not result.proof_ok:
            reason += " (and it broke a proof check: a bug, please report it)"
    return Plan(scenario=scenario, result=result, reached=reached, reason=reason, attempts=search.attempts,
                time_s=clock(), options=opts, reach=reachable, out_of_budget=None)


def _reaches(sc) -> str:
    """What a plan that succeeds does, for one arm or several."""
    k = len(sc.arms)
    return "reaches the target through every user landmark in order" if k == 1 else \
        f"every arm of {k} reaches its target through its user landmarks in order"


def _reason(reached, result, final, search, opts, reachable, elapsed, ran_out=None) -> str:
    n_auto = len(final.auto)
    trials = len([a for a in search.attempts if a.stage != "final"])
    if reached:
        how = "as given" if n_auto == 0 else f"with {count(n_auto, 'automatic landmark')}"
        return f"{_reaches(search.scenario)} {how} ({count(trials, 'trial')})"
    if ran_out is not None and result.status == "reached" and result.proof_ok and final.user_passed == goals(search.scenario):
        return (f"the budget of {opts.budget_s:g} s ran out {ran_out} ({count(trials, 'trial')}): the "
                f"plan's trial run reached the target through every user landmark in order, but the run "
                f"`armnav run planned.toml` makes was not finished within it")
    if opts.max_trials is not None and trials >= opts.max_trials and ran_out is None:
        spent = f"the cap of {count(opts.max_trials, 'trial')}"
    elif ran_out is not None or elapsed >= opts.budget_s:
        spent = f"the budget of {opts.budget_s:g} s ({count(trials, 'trial')})"
        if ran_out is not None:
            spent += f", which ran out {ran_out}"
    else:
        spent = (f"every candidate within {count(opts.max_landmarks, 'automatic landmark')} "
                 f"({count(trials, 'trial')})")
    why = f"no plan within {spent}: the best run {result.message}"
    unsure = [r for r in reachable if r.verdict == "unknown"]
    if unsure:
        why += "; " + "; ".join(r.sentence() for r in unsure)
    if not result.proof_ok:
        why += " (and it broke a proof check: a bug, please report it)"
    return why


def out_of_time(result) -> bool:
    """Whether a run was stopped by its ``max_wall_s`` (it ended ``failed``, out of wall-clock time)."""
    from ..support.status import message
    head = message("failed_out_of_time", t=0.0, p=1, budget=1.0).split(" at ")[0]
    return result.status == "failed" and str(result.message).startswith(head)


def check_attractor_option(value):
    """For the CLI: an unknown attractor is an input error before any work."""
    PlanOptions(attractor=value)
    return value


