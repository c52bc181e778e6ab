"""The harness: the same seeded start poses through every method, timed, judged alike.

:func:`compare` checks every option before any work, builds one :class:`Context` (the scenario
as compared, its arm and model), draws the poses with :func:`armnav.scenario.sampling.random_poses` (or
takes them from an earlier ``compare.csv``), sets each method up once (compiling, imports,
planner set-up: ``setup_s``, counted apart), then runs every method on every pose within the
same simulated time (``t_final``) and wall-clock budget, timing each run (``compute_s``), and
judges it (:mod:`.judge`).
"""

from __future__ import annotations

import importlib.util
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..support import checks
from ..support.errors import OrderingWarning, ScenarioError
from ..support.text import short
from . import cbf_qp, judge, lbcs, potential, rrt
from .method import Method, Run

METHODS: dict[str, Method] = {m.name: m for m in (lbcs.LBCS, lbcs.LBCS_PLAN, rrt.METHOD, cbf_qp.METHOD,
                                                  potential.METHOD)}
DEFAULT_POSES = 20
DEFAULT_BUDGET_S = 10.0     # wall-clock seconds per run, every method
DEFAULT_DT = 0.01           # the control period of the stepped baselines and the replay
DEFAULT_SPEED = 1.0         # rad per unit time, every joint, when the scenario sets no limit
MAX_POSES = 100_000         # more runs than any comparison finishes
MAX_STEPS = 10_000_000      # control periods per run (a replay holds one sample each)


@dataclass
class ArmContext:
    """One arm as the methods see it: its one-arm scenario (the baselines'), model, geometry,
    speed limit and stall speed."""

    scenario: object
    model: object
    arm: object
    vmax: np.ndarray
    stall_speed: float


@dataclass
class Context:
    """What every method sees: the baselines' scenario (speed limit and t_final in), the
    scenario LbCS runs (as given, with t_final and only an explicit speed limit), every arm
    (:class:`ArmContext`), their compound geometry (:class:`.geometry.Arms`: the state q is every
    arm's joints in order) and the shared settings."""

    scenario: object
    arms: tuple
    geometry: object
    t_final: float
    dt: float
    budget_s: float
    vmax: np.ndarray
    seed: int
    speed_limit_source: str
    lbcs_scenario: object = None   # what lbcs and lbcs-plan run: the speed limit and timing applied
    row_seed: tuple = ()

    @property
    def n_arms(self) -> int:
        return len(self.arms)


@dataclass
class Comparison:
    """What :func:`compare` returns: every row, the per-method summary and the settings.

    ``summary()`` is ``compare.json``; ``rows`` the lines of ``compare.csv``; ``table()`` the
    Markdown table the docs show; ``write(out)`` writes the files.
    """

    rows: list
    methods: dict
    settings: dict
    n_links: int
    scenario: object = None
    files: list = field(default_factory=list)
    interrupted: bool = False   # stopped by a signal: ``rows`` are the runs that finished

    def summary(self) -> dict:
        return {"interrupted": self.interrupted, "settings": self.settings, "methods": self.methods}

    def table(self) -> str:
        from .report import table
        return table(self)

    def write(self, out, *, plots: bool = True, inputs=(), force: bool = False) -> list[str]:
        from .report import write
        self.files = write(self, out, plots=plots, inputs=inputs, force=force)
        return self.files


def _known(name: str, value):
    if isinstance(value, str):
        value = [v for v in value.split(",") if v]
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
        raise ScenarioError(f"`{name}` must be a non-empty list of method names from {', '.join(METHODS)}, "
                            f"got {short(value)}")
    for v in value:
        if v not in METHODS:
            raise ScenarioError(f"`{name}` has unknown method {short(v)} (known: {', '.join(METHODS)})")
    if len(set(value)) != len(value):
        raise ScenarioError(f"`{name}` names a method twice: {short(list(value))}")
    return [m for m in METHODS if m in value]   # the table's order


def missing_package(method: str) -> str | None:
    """The first package a method needs that is not installed, else None."""
    for pkg in METHODS[method].requires:
        if importlib.util.find_spec(pkg) is None:
            return pkg
    return None


def _pose_indices(value, poses):
    if value is None:
        return None
    items = [value] if not isinstance(value, (list, tuple)) else list(value)
    for v in items:
        checks.integer("pose", v, 0)
        if poses is not None and v >= poses:
            raise ScenarioError(f"`pose` = {v} is not among the {poses} poses drawn (0..{poses - 1}); "
                                f"raise `poses`")
    return sorted(set(items))


def _with_length_speeds(scenario, limit, length_limit):
    """Every joint's speed limit, one per joint, when the arm has prismatic joints: a revolute
    joint's from ``limit`` (rad per unit time), a prismatic joint's from a list's entry, else
    ``[control] max_length_speed``, else the share of its stroke a revolute joint covers of pi at
    ``limit`` (l_max - l_min over pi per rad: :func:`armnav.scenario.schema.state_scale`). Without
    prismatic joints, ``limit`` as given. Every baseline then has a finite limit per joint
    (Ruckig needs one) in that joint's own unit."""
    from ..scenario.schema import state_box, state_scale
    pr = list(scenario.arm.prismatic)
    if not pr:
        return limit
    n = scenario.arm.n
    if isinstance(limit, (list, tuple)):
        return tuple(float(v) for v in limit)
    unit = state_scale(state_box(scenario.arm), [i in pr for i in range(n)])
    return tuple(float(limit) if i not in pr else float(length_limit) if length_limit is not None
                 else float(limit) * float(unit[i]) for i in range(n))


def _speed_limited(sc, limit, length_limit, sim):
    """Every arm at the common limit (a prismatic joint's derived per arm: :func:`_with_length_speeds`)."""
    def own(arm):
        lim = _with_length_speeds(arm, limit, length_limit)
        return arm.replace(control=replace(arm.control, max_joint_speed=lim, max_length_speed=None))
    arms = sc.arms
    if len(arms) == 1:
        return own(sc).replace(simulation=sim)
    return sc.replace(simulation=sim, arms=tuple(own(a) for a in arms))


def _timed(sc, timing):
    arms = sc.arms
    if len(arms) == 1:
        return sc.replace(control=replace(sc.control, timing=timing))
    return sc.replace(arms=tuple(a.replace(control=replace(a.control, timing=timing)) for a in arms))


def _draw(sc, count, seed):
    """``count`` valid compound start poses, seeded: armnav's own draw
    (:func:`armnav.scenario.sampling.random_poses` for one arm; of several arms every arm's pose
    drawn together by the sweep's draw, arms apart at the start)."""
    from ..scenario.sampling import random_poses
    arms = sc.arms
    if len(arms) == 1:
        return random_poses(sc, count, seed)
    from ..scenario.sampling import DEFAULT_INSET, SweepSpec, iter_draws
    spec = SweepSpec(samples=count, vary=("initial_angles",), seed=seed, angle_inset=DEFAULT_INSET)
    out = []
    for values, drawn in iter_draws(sc, spec):
        out.append(tuple(float(v) for a in drawn.arms for v in a.arm.initial_state))
    return out


def prepare(scenario, *, poses=DEFAULT_POSES, seed=0, methods=None, pose=None, poses_from=None,
            t_final=None, budget_s=DEFAULT_BUDGET_S, dt=DEFAULT_DT, max_joint_speed=None, given=None):
    """Every check before any work; returns (context, method names, [(index, pose)]).
    ``given``: [(index, pose)] to take instead of a draw (:mod:`.planar`: the problem's own start).

    A scenario of several arms ([[arms]]) is compared on the compound state (every arm's joints
    in order); a one-arm ``[[arms]]`` file is that arm's own scenario (MATH.md section 11), so
    its rows are the ``[arm]`` file's."""
    from ..run.model import Model
    from ..scenario.arms import ArmsScenario
    from ..scenario.schema import Scenario
    from ..run.driver import _stall_speed, check
    from .geometry import Arms
    if not isinstance(scenario, (Scenario, ArmsScenario)):   # a type check of the argument, not of K
        raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")
    arms = scenario.arms
    if len(arms) == 1:
        scenario = arms[0]      # K = 1: the arm's own scenario, the same rows
    from ..core.clearance import require_static
    require_static(scenario, "`armnav compare` (its baselines)")
    names = _known("methods", [m for m in METHODS if len(arms) == 1 or METHODS[m].arms == "any"]
                   if methods is None else methods)
    for m in names:
        if len(arms) > 1 and METHODS[m].arms != "any":
            raise ScenarioError(f"`methods`: {m} runs one arm; it does not support [[arms]] scenarios of "
                                f"{len(arms)} arms yet (leave it out)")
        pkg = missing_package(m)
        if pkg is not None:
            from ..support.extras import install_hint
            raise ScenarioError(f"`methods`: {m} needs the package {pkg!r}, which is not installed: "
                                f"{install_hint('compare')}")
    if poses_from is None:
        checks.integer("poses", poses, 1)
        if poses > MAX_POSES:
            raise ScenarioError(f"`poses` = {poses} is more runs than a comparison can finish (at most {MAX_POSES})")
    checks.integer("seed", seed, 0)
    budget_s = checks.positive("budget_s", budget_s)
    dt = checks.positive("dt", dt)
    if scenario.control.switching != "reach":
        raise ScenarioError(f"`control.switching` must be \"reach\" to compare (lbcs-plan and rrt-connect's goal "
                            f"regions are the disks), got {scenario.control.switching!r}")
    sim = scenario.simulation
    if t_final is not None:
        sim = replace(sim, t_final=checks.positive("t_final", t_final))
    source = "scenario"
    limit = scenario.control.max_joint_speed
    length_limit = scenario.control.max_length_speed
    if max_joint_speed is not None:
        if len(arms) > 1 and not isinstance(max_joint_speed, (int, float)):
            raise ScenarioError(f"`max_joint_speed` must be one number for [[arms]] scenarios (every joint of every "
                                f"arm), got {short(max_joint_speed)}")
        limit = checks.scalar_or_list("max_joint_speed", max_joint_speed, arms[0].arm.n)
        source = "option"
    elif limit is None:
        limit, source = DEFAULT_SPEED, "default"
    if not dt * 10 <= sim.t_final:
        raise ScenarioError(f"`dt` = {dt!r} must be at most t_final / 10 = {sim.t_final / 10:g}")
    if sim.t_final / dt > MAX_STEPS:
        raise ScenarioError(f"`dt` = {dt!r} needs {sim.t_final / dt:.3g} control periods to reach t_final = "
                            f"{sim.t_final:g}, more than {MAX_STEPS:.0e}; use a larger `dt`")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        sc = _speed_limited(scenario, limit, length_limit, sim)
        # LbCS at the same limit, every joint's (a prismatic joint's derived one too), timed "limit"
        # unless the scenario says otherwise (MATH.md section 8: the same path, at the limit)
        own = _timed(sc, scenario.control.timing or "limit")
    check(sc)
    check(own)
    from ..studies.reachability import require_reachable
    parts = []
    for a, arm_sc in enumerate(sc.arms):
        try:
            require_reachable(arm_sc)   # a disk the joint limits keep out of reach: an input error, every method
        except ScenarioError as exc:
            if len(arms) == 1:
                raise
            from ..scenario.arms import _renamed
            raise ScenarioError(_renamed(str(exc), a)) from None
        model = Model.from_scenario(arm_sc)
        parts.append(ArmContext(scenario=arm_sc, model=model, arm=None, vmax=model.vmax,
                                stall_speed=_stall_speed(arm_sc, model, timed=False)))
    geometry = Arms([p.scenario for p in parts], None if len(parts) == 1 else sc.link_radii)
    for p, g in zip(parts, geometry.arms):
        p.arm = g
    ctx = Context(scenario=sc, arms=tuple(parts), geometry=geometry, t_final=sim.t_final, dt=dt, budget_s=budget_s,
                  vmax=np.concatenate([p.vmax for p in parts]), seed=seed, speed_limit_source=source,
                  lbcs_scenario=own)
    if given is not None:
        drawn = [(i, tuple(map(float, q))) for i, q in given]
    elif poses_from is not None:
        from .report import read_poses
        drawn = read_poses(poses_from, geometry.n)
        keep = _pose_indices(pose, None)
        if keep is not None:
            missing = sorted(set(keep) - {i for i, _ in drawn})
            if missing:
                raise ScenarioError(f"`pose` = {missing[0]} is not in `poses_from` {short(str(poses_from))}")
            drawn = [(i, q) for i, q in drawn if i in keep]
    else:
        keep = _pose_indices(pose, poses)
        drawn = list(enumerate(_draw(sc, poses, seed)))
        if keep is not None:
            drawn = [drawn[i] for i in keep]
    from ..scenario.sampling import with_values
    for i, q in drawn:     # each pose must make a valid scenario (a file's poses too)
        try:
            with_values(sc, lbcs.pose_values(sc, q))
        except ScenarioError as exc:
            raise ScenarioError(f"pose {i}: {exc}") from None
    return ctx, names, drawn


def compare(scenario, *, poses: int = DEFAULT_POSES, seed: int = 0, methods=None, pose=None, poses_from=None,
            t_final: float | None = None, budget_s: float = DEFAULT_BUDGET_S, dt: float = DEFAULT_DT,
            max_joint_speed=None, out=None, plots: bool = True, progress=None, inputs=(),
            force: bool = False) -> Comparison:
    """Run LbCS and the baselines on the same seeded start poses and compare them.

    Parameters
    ----------
    scenario : Scenario
        The arm, landmarks, target and obstacles; ``[control] switching`` must be ``"reach"``.
    poses : int, default 20
        Start poses drawn by :func:`armnav.scenario.sampling.random_poses` (uniform in D, 0.05 rad
        inside every limit, each a valid scenario). Constraint: >= 1.
    seed : int, default 0
        The seed of that draw (and of the planners' random numbers). Constraint: >= 0.
    methods : list of str, optional
        A subset of ``lbcs``, ``lbcs-plan``, ``rrt-connect``, ``cbf-qp``, ``potential-field``
        (default: all), or one comma-separated string.
    pose : int or list of int, optional
        Only these pose indices (of the draw, or of ``poses_from``): to rerun single rows.
    poses_from : str or path, optional
        Take the poses from an earlier ``compare.csv`` (its ``pose`` and ``q1..qn`` columns)
        instead of drawing them; ``poses`` is then ignored.
    t_final : float, optional
        Overrides ``[simulation] t_final``: the simulated time every run has. Unit: time.
    budget_s : float, default 10
        Wall-clock seconds per run, every method (LbCS's ``max_wall_s``, the plan's budget,
        OMPL's solve time, the stepped controllers' loop). Unit: s.
    dt : float, default 0.01
        The control period of ``cbf-qp`` and ``potential-field`` and the sampling of the
        replayed ``rrt-connect`` trajectory. Unit: time. Constraint: <= t_final / 10.
    max_joint_speed : float or list of float, optional
        The joint speed limit of every method, LbCS included (which keeps its path and changes
        only its timing). Without it: the scenario's own limit for all; a scenario without one
        runs LbCS as given (unlimited) and the baselines at 1 rad per unit time (RRT-Connect's
        timing needs a limit). Unit: rad per unit time.
    out : str or path, optional
        Write compare.json, compare.csv, compare.png and scenario.toml (what LbCS ran) there.
    plots : bool, default True
        Write compare.png (with ``out``).
    progress : callable, optional
        Called as ``progress(method, pose_index, row)`` after each run.
    inputs : sequence of paths, default ()
        Files the caller read (the scenario file), which the outputs may never replace or
        remove (:mod:`armnav.present.output_folders`); ``poses_from`` is always one.
    force : bool, default False
        Replace output files in ``out`` that armnav did not write (else refused up front).

    Returns
    -------
    Comparison
        ``rows`` (one per method and pose), ``methods`` (the summary per method), ``settings``.

    Raises
    ------
    ScenarioError
        Before any work: an unknown method or a missing package for one, ``poses`` < 1, a bad
        seed, budget, dt or pose index, rule ``paper``, or an unreadable ``poses_from``.
    Interrupted
        On SIGINT or SIGTERM (inside :func:`armnav.support.interrupts.catching`, as the CLI runs it):
        the finished rows are written to ``out`` first (compare.json says ``"interrupted":
        true``), and ``kept`` is (rows kept, out).

    Examples
    --------
    >>> import armnav
    >>> c = armnav.compare(armnav.paper_example(), poses=3, seed=0, methods=["lbcs"], t_final=100.0)
    >>> [(r.pose, r.reached) for r in c.rows]
    [(0, True), (1, False), (2, True)]
    >>> c.methods["lbcs"]["reached"], [round(x, 3) for x in c.methods["lbcs"]["wilson"]]
    (2, [0.208, 0.939])
    >>> armnav.compare(armnav.paper_example(), methods=["astar"])
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: `methods` has unknown method 'astar' (known: lbcs, lbcs-plan, rrt-connect, cbf-qp, potential-field)
    """
    ctx, names, drawn = prepare(scenario, poses=poses, seed=seed, methods=methods, pose=pose,
                                poses_from=poses_from, t_final=t_final, budget_s=budget_s, dt=dt,
                                max_joint_speed=max_joint_speed)
    inputs = tuple(inputs) + ((poses_from,) if poses_from is not None else ())
    if out is not None:
        from ..present.output_folders import check_folder
        from .report import OUTPUTS
        check_folder(out, "--out", OUTPUTS if plots else tuple(n for n in OUTPUTS if n != "compare.png"),
                     inputs, force)
    rows, summaries = [], {}
    try:
        _run_methods(ctx, names, drawn, seed, progress, rows, summaries)
        stopped = None
    except KeyboardInterrupt as exc:   # a signal (armnav.support.interrupts): the finished rows are kept
        stopped = exc
    settings = {
        "poses": len(drawn), "seed": seed, "pose_indices": [i for i, _ in drawn],
        "poses_from": None if poses_from is None else str(poses_from),
        "t_final": ctx.t_final, "budget_s": ctx.budget_s, "dt": ctx.dt,
        "max_joint_speed": _limit(ctx.scenario.control.max_joint_speed), "speed_limit_source": ctx.speed_limit_source,
        "lbcs_max_joint_speed": _limit(ctx.lbcs_scenario.control.max_joint_speed),
        "lbcs_timing": ctx.lbcs_scenario.control.timing,
        "stall_speed": _one([a.stall_speed for a in ctx.arms]), "n_links": _one([a.arm.n for a in ctx.arms]),
        "n_landmarks": _one([a.model.h for a in ctx.arms]), "n_arms": ctx.n_arms, "n_states": ctx.geometry.n,
        "n_obstacles": ctx.geometry.m, "success": _SUCCESS if ctx.n_arms == 1 else _SUCCESS + _SUCCESS_ARMS,
    }
    result = Comparison(rows=rows, methods={m: s for m, s in summaries.items() if s is not None},
                        settings=settings, n_links=ctx.geometry.n, scenario=ctx.lbcs_scenario,
                        interrupted=stopped is not None)
    if out is not None:
        from ..support.interrupts import repeats
        # after a signal, compare.png only if no second one came (as sweep's figures)
        result.write(out, plots=plots and (stopped is None or repeats() == 0), inputs=inputs, force=force)
    if stopped is not None:
        import signal
        from ..support.interrupts import Interrupted
        raise Interrupted(getattr(stopped, "signum", signal.SIGINT), kept=(len(rows), out)) from None
    return result


def _run_methods(ctx, names, drawn, seed, progress, rows, summaries) -> None:
    """Every method on every pose, appending each finished row to ``rows`` and keeping
    ``summaries`` (per method) up to date, so that a signal between two rows loses none."""
    from ..support.interrupts import deferred
    for mi, name in enumerate(names):
        method = METHODS[name]
        began = time.perf_counter()
        broken = None
        try:
            method.setup(ctx)
        except Exception as exc:  # noqa: BLE001 - a method that cannot start fails its rows, the others go on
            broken = f"set-up failed: {_error(exc)}"
        setup_s = time.perf_counter() - began
        mine = []
        summaries[name] = None          # set once the method's first row is in (rows may stop early)
        for i, q in drawn:
            ctx.row_seed = (seed, i, mi)
            began = time.perf_counter()
            try:
                if broken is not None:
                    raise _SetupFailed(broken)
                outcome = method.run(ctx, np.array(q, float), began + ctx.budget_s)
            except _SetupFailed:
                outcome = Run.failed(q, broken)
            except Exception as exc:  # noqa: BLE001 - one method breaking on one pose is a row, not the end
                outcome = Run.failed(q, f"error: {_error(exc)}")
            compute = time.perf_counter() - began
            facts = judge.replay(ctx, outcome) if isinstance(outcome, Run) else method.judge(ctx, outcome)
            row = judge.Row(method=name, pose=i, q=tuple(map(float, q)), compute_s=compute, **facts)
            with deferred():   # the row and the method's summary agree
                mine.append(row)
                rows.append(row)
                summaries[name] = {**judge.summarize(mine, setup_s), "settings": method.settings}
            if progress is not None:
                progress(name, i, row)


class _SetupFailed(Exception):
    pass


def _error(exc) -> str:
    return f"{type(exc).__name__}: {exc}".replace("\n", " ")


_SUCCESS = ("every landmark passed in order (rule reach), inside the target disk at the end, all joint margins > 0 "
            "and every link clear of every obstacle's safety disk at every sample")
_SUCCESS_ARMS = "; of several arms: every arm so, and every link of one arm more than r_a + r_b from another's points"


def _one(values):
    """One arm's value as it is; several arms' as a list, one per arm."""
    return values[0] if len(values) == 1 else list(values)


def _limit(v):
    if v is None:
        return None
    return [float(x) for x in v] if isinstance(v, tuple) else float(v)
