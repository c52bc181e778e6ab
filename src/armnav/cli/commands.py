"""The command line: ``armnav run``, ``plan``, ``view``, ``example``, ``export``, ``physics``, ``sweep``, ``tune``,
``compare``.
A thin layer over the API.

Exit codes (the README's "What armnav guarantees" has the full table):

- ``run``: 0 reached; 1 stalled, timeout or failed (outputs still written);
- ``plan``: 0 reached through every user landmark; 1 no plan within the budget (outputs still written);
- ``compare``: 0 every run finished (whatever its outcome: a baseline that fails is a row);
- ``view``: 0 stopped with Ctrl-C; 1 the server could not start;
- ``sweep``, ``tune``: 0 done; 1 done, but some runs ended ``failed`` (the integrator broke
  down, raised, or passed ``--run-timeout``), or ``tune`` has no finished trial to report;
- every command: 2 invalid input or an output that cannot be written (one line on stderr
  naming the field or the path; nothing new written), also for an output name taken by a file
  armnav did not write (or that was changed since), unless ``--force``; 130 SIGINT, 143 SIGTERM
  (one line; ``sweep``, ``tune`` and ``compare`` keep what finished and say how much).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import replace
from pathlib import Path

from ..support import startup_interrupt as _cli_interrupt
from ..support.errors import DomainError, OutputError, ScenarioError
from ..integrators import INTEGRATORS, METHODS
from ..scenario.schema import ATTRACTORS, SWITCHING_RULES, TIMINGS

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_INPUT = 0, 1, 2
EXIT_OK, EXIT_SOME_FAILED = 0, 1   # sweep and tune: done; done but some runs ended `failed`


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own usage errors: one line, exit 2, a bounded quote
        from ..support.text import one_line
        self.exit(EXIT_INPUT, f"armnav: error: {one_line(message, 300)} (see `armnav --help`)\n")



def _figure_options(p):
    """The figure and animation options that `run` and `physics` share."""
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--animate", action="store_true",
                   help="also write animation.gif (and animation.mp4 when ffmpeg is available)")
    p.add_argument("--fps", type=float, help="animation frames per second (default: 15)")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="animation length in seconds of video (default: 10)")


def _force_option(p):
    """Every command that writes has it: armnav never replaces a file it did not write without it."""
    p.add_argument("--force", action="store_true",
                   help="replace output files armnav did not write (or that were changed since); without it "
                   "such a file is refused before any work")


def _progress_option(p):
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (one is shown only on a terminal, for runs over a second)")

def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="armnav", description="Navigate planar arms (revolute and prismatic joints, one or "
                 "several) through ordered landmarks to a target, among obstacles, with switched "
                 "Lyapunov-based (LbCS) velocity controllers.")
    from .. import __version__
    ap.add_argument("--version", action="version", version=f"armnav {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="simulate a scenario (default: the paper's Sec. VI example)",
                         description="Simulate a scenario file, or the paper's example when none is given; "
                         "print a report and write summary.json, trajectory.csv and figures to --out.")
    run.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    run.add_argument("--out", default="armnav-out", help="output folder (default: armnav-out)")
    run.add_argument("--method", choices=METHODS, help="override [simulation] method: auto (the first of "
                     + ", ".join(i.name for i in INTEGRATORS if i.auto) + " that supports the scenario), "
                     + "; ".join(f"{i.name}: {i.summary}" for i in INTEGRATORS))
    run.add_argument("--dt", type=float, help="RK4 step (override [simulation] dt)")
    run.add_argument("--t-final", type=float, help="override [simulation] t_final")
    run.add_argument("--switching", choices=SWITCHING_RULES, help="override [control] switching")
    run.add_argument("--attractor", choices=ATTRACTORS,
                     help="override [control] attractor: target (the paper's eq. 8) or landmark (MATH.md section 9)")
    _timing_option(run)
    _figure_options(run)
    run.add_argument("--trajectory", metavar="TRAJ.json",
                     help="also write the joint trajectory (ROS JointTrajectory-shaped JSON, and TRAJ.csv)")
    run.add_argument("--rate", type=float, metavar="HZ",
                     help="trajectory sample rate, evenly spaced from dense output (default: 20)")
    _progress_option(run)
    run.add_argument("--html", action="store_true",
                     help="also write report.html: the run in a self-contained page that plays it (no network)")
    _force_option(run)
    run.set_defaults(func=cmd_run)

    view = sub.add_parser("view", help="open the interactive viewer in a browser (edit, re-run, play)",
                          description="Serve the interactive viewer of a scenario (default: the paper's example) "
                          "on a local web server and open it in the browser: drag landmarks, the target, "
                          "obstacles and the base, edit the controller, and watch every change re-run. "
                          "Prints the URL first; Ctrl-C stops it. Needs the `view` extra (starlette, uvicorn).")
    view.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    view.add_argument("--port", type=int, default=8765, help="port (default: 8765; 0 picks a free one)")
    view.add_argument("--host", default="127.0.0.1",
                      help="address to listen on (default: 127.0.0.1, this machine only)")
    view.add_argument("--no-browser", action="store_true", help="do not open a browser")
    view.add_argument("--budget", type=float, default=10.0, metavar="SECONDS",
                      help="wall-clock limit of one run; a run past it is stopped (default: 10)")
    view.set_defaults(func=cmd_view)

    exp = sub.add_parser("export", help="write a URDF or an MJCF (MuJoCo) model of a scenario's arm",
                         description="Write the arm of a scenario (default: the paper's example) as a URDF "
                         "and/or an MJCF model: a planar chain with joint limits from link1_limit and joint_max; "
                         "the MJCF adds capsule links, velocity servos and torque limits from [physics].")
    exp.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    exp.add_argument("--urdf", metavar="ARM.urdf", help="the URDF file to write")
    exp.add_argument("--mjcf", metavar="ARM.xml", help="the MJCF (MuJoCo XML) file to write")
    exp.add_argument("--velocity-limit", type=float, metavar="RAD_PER_S",
                     help="joint velocity limit: the URDF's joint limits and the MJCF servos' command range "
                     "(default: [control] max_joint_speed, else 2 pi, for the URDF; none for the MJCF); "
                     "a prismatic joint's is [control] max_length_speed, else its stroke per second")
    exp.add_argument("--name", help="robot name (default: the scenario file's name)")
    _force_option(exp)
    exp.set_defaults(func=cmd_export)

    pl = sub.add_parser("plan", help="add automatic escape landmarks until the run reaches the target",
                        description="Run a scenario and, where it stalls short of a landmark or the target, insert "
                        "landmarks of its own (auto = true) between the user's, until the run reaches the target "
                        "through every user landmark in order or the budget is spent. Writes planned.toml (which "
                        "`armnav run` reproduces), plan.json, summary.json, trajectory.csv and figures to --out. "
                        "Several arms ([[arms]]) are searched together: each arm short of its goals gets landmarks "
                        "of its own. Exit 0: reached; 1: no plan within the budget; 2: invalid input.")
    pl.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    pl.add_argument("--out", default="armnav-plan", help="output folder (default: armnav-plan)")
    pl.add_argument("--budget-s", type=float, metavar="SECONDS",
                    help="wall-clock seconds of search (default: 5; 0: run the scenario as given only)")
    pl.add_argument("--max-landmarks", type=int, metavar="N", help="automatic landmarks at most, per arm (default: 8)")
    pl.add_argument("--max-trials", type=int, metavar="N", help="simulations at most (default: no cap)")
    pl.add_argument("--attractor", help="the attractor of the planned run (default: the planner chooses)")
    pl.add_argument("--seed", type=int, help="seed of the candidate sampling (default: 0)")
    pl.add_argument("--workers", type=int, help="processes per round of candidates (default: 1)")
    pl.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    _force_option(pl)
    _timing_option(pl)
    pl.set_defaults(func=cmd_plan)
    ph = sub.add_parser("physics", help="run the controller on a rigid-body arm in MuJoCo ([physics] table)",
                        description="Closed loop on a physical arm: MuJoCo integrates the rigid-body arm of "
                        "[physics] (masses, inertia, velocity servos, torque limits); at the control rate the "
                        "controller reads the joint angles and sets the servos' targets. Writes summary.json, "
                        "trajectory.csv and figures (physical and kinematic paths) to --out. Needs the `physics` extra "
                        "(mujoco): pip install \"armnav[physics]\", or from a clone pip install \".[physics]\".")
    ph.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    ph.add_argument("--out", default="armnav-physics", help="output folder (default: armnav-physics)")
    ph.add_argument("--rate", type=float, metavar="HZ", help="control rate (override [physics] control_rate)")
    ph.add_argument("--t-final", type=float, help="override [simulation] t_final")
    _timing_option(ph)
    _figure_options(ph)
    _progress_option(ph)
    _force_option(ph)
    ph.set_defaults(func=cmd_physics)

    ex = sub.add_parser("example", help="print the paper's example (or a several-arm one) as a scenario TOML to "
                        "start from")
    ex.add_argument("--out", help="write it to this file instead of standard output")
    ex.add_argument("--arms", type=int, nargs="?", const=2, choices=(2, 3), metavar="K",
                    help="a scenario of K arms in one workspace ([[arms]] tables), K = 2 (the default) or 3, "
                    "whose arms must pass each other")
    _force_option(ex)
    ex.set_defaults(func=cmd_example)
    _add_sweep_and_tune(sub)
    _add_compare(sub)
    return ap


def _add_compare(sub):
    cp = sub.add_parser("compare", help="LbCS beside RRT-Connect, a CBF-QP and a potential field on the same poses",
                        description="Run the same seeded start poses through lbcs (the scenario as given, at the common speed "
                        "limit, timed limit unless it sets a timing), lbcs-plan "
                        "(armnav plan, then the planned run), rrt-connect (OMPL, time-parameterised with Ruckig), "
                        "cbf-qp (a barrier QP on joint velocities) and potential-field (Khatib), judged alike; write "
                        "compare.json, compare.csv (one row per pose and method), compare.png and scenario.toml to "
                        "--out. The baselines need the `compare` extra: pip install \"armnav[compare]\" (from a clone: "
                        "pip install \".[compare]\").")
    cp.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    cp.add_argument("--poses", type=int, default=20, help="start poses drawn uniformly inside the joint limits")
    cp.add_argument("--seed", type=int, default=0, help="seed of the pose draw")
    cp.add_argument("--out", default="armnav-compare", help="output folder")
    cp.add_argument("--methods", metavar="LIST", help="comma-separated subset of lbcs, lbcs-plan, rrt-connect, "
                    "cbf-qp, potential-field (default: all)")
    cp.add_argument("--pose", type=int, action="append", metavar="K",
                    help="only pose K (0-based; repeat for more): rerun single rows")
    cp.add_argument("--poses-from", metavar="compare.csv",
                    help="take the poses from an earlier compare.csv instead of drawing them")
    cp.add_argument("--t-final", type=float, help="override [simulation] t_final (every method's simulated time)")
    cp.add_argument("--budget-s", type=float, default=10.0, metavar="SECONDS",
                    help="wall-clock budget of one run, every method")
    cp.add_argument("--dt", type=float, default=0.01, help="control period of cbf-qp and potential-field")
    cp.add_argument("--max-joint-speed", type=float, metavar="RAD_PER_TIME",
                    help="joint speed limit of every method, LbCS too (default: the scenario's, else 1; LbCS "
                    "runs at it timed [control] timing, else limit)")
    _timing_option(cp, "; default for compare: limit, every method at the same speed limit")
    cp.add_argument("--no-plots", action="store_true", help="skip compare.png")
    cp.add_argument("--problem", choices=("corridor", "constricted", "horn"),
                    help="instead of a scenario: OMPL's planar problem (docs/compare.md), run by rrt-connect, kpiece1 "
                    "(OMPL) and lbcs with OMPL's validity rules; writes compare.json and compare.csv")
    cp.add_argument("--n", type=int, help="with --problem: the chain's number of links (default: 10)")
    cp.add_argument("--runs", type=int, help="with --problem: runs per method (OMPL's seed once, then on; "
                    "default: 10)")
    _progress_option(cp)
    _force_option(cp)
    cp.set_defaults(func=cmd_compare)


def cmd_compare(args) -> int:
    if args.problem is not None:
        return _compare_problem(args)
    for option in ("n", "runs"):   # OMPL's problems' own: silently comparing the scenario instead would mislead
        if getattr(args, option) is not None:
            raise ScenarioError(f"`--{option}` = {getattr(args, option)} applies to OMPL's problems: give --problem "
                                f"corridor, constricted or horn with it, or leave it out")
    from ..comparison import compare
    from ..comparison.harness import prepare
    from ..present.output_folders import check_folder
    from ..comparison.report import OUTPUTS
    sc = _load(args.scenario, args)      # one arm or several ([[arms]]: the compound joint space)
    options = dict(poses=args.poses, seed=args.seed, methods=args.methods, pose=args.pose,
                   poses_from=args.poses_from, t_final=args.t_final, budget_s=args.budget_s, dt=args.dt,
                   max_joint_speed=args.max_joint_speed)
    prepare(sc, **options)                  # every check before any work
    inputs = _inputs(args) + ((args.poses_from,) if args.poses_from else ())
    check_folder(args.out, "--out", OUTPUTS if not args.no_plots else _without(OUTPUTS, "compare.png"), inputs,
                 args.force)
    show = sys.stderr.isatty() and not args.no_progress

    def progress(method, pose, row):
        if show:
            print(f"  {method} pose {pose}: {'reached' if row.reached else row.failure[:80]}",
                  file=sys.stderr, flush=True)
    _note_compile("compare", sc)
    result = compare(sc, **options, out=args.out, plots=not args.no_plots, progress=progress, inputs=_inputs(args),
                     force=args.force)
    print(result.table())
    print(f"wrote {', '.join(result.files)} to {args.out}/")
    return 0


def _compare_problem(args) -> int:
    """`armnav compare --problem NAME --n N`: OMPL's planar problem (comparison/planar.py)."""
    from ..comparison.planar import DEFAULT_RUNS, OUTPUTS, compare_problem, write
    from ..present.output_folders import check_folder
    scenario_only = ("scenario", "pose", "poses_from", "t_final", "max_joint_speed", "timing")
    given = [("SCENARIO.toml" if k == "scenario" else f"--{k.replace('_', '-')}") for k in scenario_only
             if getattr(args, k, None) is not None]
    if given:
        raise ScenarioError(f"`--problem` {args.problem}: {given[0]} applies to a scenario's comparison, not to OMPL's "
                            f"problems (their options: --n, --runs, --seed, --methods, --budget-s, --out)")
    check_folder(args.out, "--out", OUTPUTS, _inputs(args), args.force)
    show = sys.stderr.isatty() and not args.no_progress

    def progress(method, run, row):
        if show:
            print(f"  {method} run {run}: {'solved' if row.reached else row.failure[:80]}", file=sys.stderr, flush=True)
    result = compare_problem(args.problem, 10 if args.n is None else args.n,
                             runs=DEFAULT_RUNS if args.runs is None else args.runs, seed=args.seed, methods=args.methods,
                             budget_s=args.budget_s, progress=progress)
    files = write(result, args.out, inputs=_inputs(args), force=args.force)
    print(result.table())
    print(f"wrote {', '.join(files)} to {args.out}/")
    return 0


def _without(names, name) -> tuple:
    return tuple(n for n in names if n != name)


def _timing_option(p, note: str = "") -> None:
    p.add_argument("--timing", choices=TIMINGS,
                   help="override [control] timing: gradient (eq. 12 as it is) or limit (the same path with the "
                   "fastest joint at max_joint_speed, which it then needs; MATH.md section 8)" + note)


def _with_timing(sc, args):
    """The scenario with ``--timing`` (checked by the scenario: limit needs max_joint_speed)."""
    timing = getattr(args, "timing", None)
    return sc if timing is None else sc.replace(control=replace(sc.control, timing=timing))


def _inputs(args) -> tuple:
    """The files a command reads: its outputs may never replace or remove them."""
    return tuple(p for p in (getattr(args, "scenario", None),) if p is not None)


def _load(path, args=None):
    """The scenario file (default: the paper's example), with ``--timing`` when args has it."""
    from ..scenario.loading import load_scenario
    from ..scenario.examples import paper_example
    sc = paper_example() if path is None else load_scenario(path)
    return sc if args is None else _with_timing(sc, args)


def _override(sc, args):
    from ..scenario.schema import Simulation
    sim = sc.simulation
    changes = {}
    if args.method is not None:
        changes["method"] = args.method
    if args.dt is not None:
        changes["dt"] = args.dt
    if args.t_final is not None:
        changes["t_final"] = args.t_final
    if changes:
        sc = sc.replace(simulation=Simulation(**{**sim.__dict__, **changes}))
    if args.switching is not None:
        sc = sc.replace(control=replace(sc.control, switching=args.switching))
    if args.attractor is not None:
        sc = sc.replace(control=replace(sc.control, attractor=args.attractor))
    return sc


def _check_run_options(args):
    """Options that are not part of the scenario, checked before any work."""
    from ..present.export import DEFAULT_RATE, check_rate, check_trajectory_path
    from ..present.animation import DURATION, FPS, check_options
    for name in ("fps", "duration"):
        if getattr(args, name) is not None and not args.animate:
            raise ScenarioError(f"`--{name}` needs `--animate`")
    if args.animate:
        check_options(FPS if args.fps is None else args.fps, DURATION if args.duration is None else args.duration)
    if args.rate is not None and args.trajectory is None:
        raise ScenarioError("`--rate` needs `--trajectory`")
    if args.trajectory is not None:
        check_trajectory_path(args.trajectory, "--trajectory")
        check_rate(DEFAULT_RATE if args.rate is None else args.rate, "--rate")


RUN_OUTPUTS = ("summary.json", "trajectory.csv")
FIGURES = ("workspace.png", "angles.png", "lyapunov.png")
ANIMATION = ("animation.gif", "animation.mp4")
REPORT = "report.html"


def _run_outputs(args) -> list[str]:
    """The names `armnav run` writes into --out with these options (the MP4 only with ffmpeg)."""
    return (list(RUN_OUTPUTS) + ([] if args.no_plots else list(FIGURES)) + (list(ANIMATION) if args.animate else [])
            + ([REPORT] if args.html else []))


def _trajectory_targets(args, sc) -> list[Path]:
    """--trajectory's JSON and CSV, checked: writable, bounded, not one of the run's own files."""
    from ..present.export import DEFAULT_RATE, check_points
    from ..present.output_folders import LOCK, MANIFEST, check_file, check_folder, same_file
    from ..support.text import path as show
    inputs = _inputs(args)
    check_folder(args.out, "--out", _run_outputs(args), inputs, args.force)
    if args.trajectory is None:
        return []
    check_points(sc.simulation.t_final, DEFAULT_RATE if args.rate is None else args.rate, "--rate")
    traj = Path(args.trajectory)
    targets = [traj, traj.with_suffix(".csv")]
    own = [Path(args.out) / n for n in _run_outputs(args) + [LOCK, MANIFEST]]
    for t in targets:
        check_file(t, "--trajectory", inputs, args.force)
        if same_file(t, args.out):
            raise ScenarioError(f"`--trajectory` {show(args.trajectory)}: {show(t)} is the `--out` folder itself; "
                                f"name another file")
        for o in own:
            if same_file(t, o):
                what = "its CSV " if t is targets[1] else ""
                raise ScenarioError(f"`--trajectory` {show(args.trajectory)}: {what}{show(t)} is one of the "
                                    f"run's own outputs in `--out`; name another file")
    return targets


def _note_compile(command: str, sc) -> None:
    """Say so, before the work starts, when this command must first compile (once per installation).
    A command that runs the scenario as given checks it first (the float64 scale of every barrier,
    MATH.md section 8): a scenario refused is refused in its one line, with no note before it.
    (`run` has checked it already, before its output folder; view, sweep and tune say it as their
    server or executor starts: their runs are other scenarios, each checked as it runs.)"""
    from ..support.compile_note import ARMS, ARMS_GEOMETRY, ARMS_GEOMETRY_KERNEL, ARMS_KERNEL, notice
    from ..run.model import Geometry
    if command in ("plan", "physics", "compare"):
        from ..run.driver import check
        check(sc)
    if sc.n_arms > 1:   # the composite's own compiled math (MATH.md section 11), geometric or not (12)
        kernel = sc.simulation.method in ("auto", "compiled")
        if any(Geometry.of(one) is not None for one in sc.arms):
            functions, seconds = ARMS_GEOMETRY_KERNEL if kernel else ARMS_GEOMETRY
        else:
            functions, seconds = ARMS_KERNEL if kernel else ARMS
        notice(command, functions=functions, seconds=seconds)
        return
    from ..integrators import resolve_method
    arm = sc.arms[0]   # K = 1 runs the one-chain kernel
    kernel = resolve_method(arm, arm.simulation.method) == "compiled"
    if Geometry.of(arm) is not None:   # walls, polygons, ...: the geometric term set's own compiled code
        from ..support.compile_note import GEOMETRY, GEOMETRY_KERNEL
        functions, seconds = GEOMETRY_KERNEL if kernel else GEOMETRY
        notice(command, functions=functions, seconds=seconds)
        return
    notice(command, kernel=kernel)


def _arm_or_arms(sc):
    """The scenario a command that takes K >= 1 arms works on: the arm of a one-arm ``[[arms]]``
    file (K = 1 is that arm's own scenario: the same files, byte for byte), else the scenario."""
    return sc.arms[0] if sc.n_arms == 1 else sc


def _check_arms_run(sc, args) -> None:
    """What `armnav run` and `armnav physics` check of a several-arm scenario before any work:
    every arm's disks in reach, the method one that runs several arms."""
    from ..run.arms_driver import prepare
    from ..scenario.arms import _renamed
    from ..studies.reachability import require_reachable
    for a, arm in enumerate(sc.arms):
        try:
            require_reachable(arm)
        except ScenarioError as exc:
            raise ScenarioError(_renamed(str(exc), a)) from None
    prepare(sc)   # the method and every option, as the run will see them


def cmd_run(args) -> int:
    from ..support.files import Staged
    from ..present.output_folders import OutputFolder
    from ..run.driver import simulate
    _check_run_options(args)
    sc = _override(_load(args.scenario, args), args)
    if sc.in_arms_tables:
        _check_arms_run(sc, args)
    else:
        from ..studies.reachability import require_reachable
        require_reachable(sc)   # a landmark the joint limits keep out of reach: an input error, before the run
        from ..run.driver import check
        check(sc)               # and what the run checks before any work (the barriers' float64 scale)
    traj = _trajectory_targets(args, sc)
    out = Path(args.out)
    with OutputFolder(out, "run", names=_run_outputs(args), inputs=_inputs(args), force=args.force) as folder, \
            Staged() as beside:
        _note_compile("run", sc)
        result = simulate(sc, progress=not args.no_progress)
        result.write_summary(folder.path("summary.json"))
        result.write_csv(folder.path("trajectory.csv"))
        if not args.no_plots:
            result.save_figures(folder.stage_dir(FIGURES))
        if args.animate:
            result.animate(folder.stage_dir(ANIMATION) / "animation.gif", fps=args.fps, duration=args.duration,
                           progress=not args.no_progress)
        if traj:
            staged = [beside.path(t) for t in traj]
            # of several arms every arm's joints (arm<a>_joint_i); of a one-arm [[arms]] file its arm's
            result.write_trajectory(staged[0], args.rate, progress=not args.no_progress)
        if args.html:
            from ..viewer.page import write_report
            write_report(result, folder.path(REPORT))
        written = folder.commit()
        traj_written = beside.commit()
        from ..present.output_folders import claim_file
        for t in traj_written:
            claim_file(t, "run", "--trajectory")
    print(result.report())
    print(f"wrote {', '.join(written)} to {out}/")
    if traj_written:
        print(f"wrote {' and '.join(map(str, traj_written))}")
    return EXIT_REACHED if result.status == "reached" else EXIT_NOT_REACHED


def cmd_plan(args) -> int:
    from ..present.output_folders import OutputFolder, check_folder
    from ..studies.plan import Plan, PlanOptions, plan
    options = {k: v for k, v in (("budget_s", args.budget_s), ("max_landmarks", args.max_landmarks),
                                 ("max_trials", args.max_trials), ("attractor", args.attractor),
                                 ("seed", args.seed), ("workers", args.workers)) if v is not None}
    try:
        PlanOptions(**options)   # every option checked before any work
    except ScenarioError as exc:
        flag = str(exc).split("`")[1] if "`" in str(exc) else ""
        raise ScenarioError(str(exc).replace(f"`{flag}`", f"`--{flag.replace('_', '-')}`", 1)) from None
    sc = _load(args.scenario, args)
    out = Path(args.out)
    names = list(Plan.OUTPUTS) + ([] if args.no_plots else list(Plan.FIGURES))
    check_folder(out, "--out", names, _inputs(args), args.force)
    with OutputFolder(out, "plan", names=names, inputs=_inputs(args), force=args.force) as folder:   # owned as `armnav run` owns its folder
        _note_compile("plan", sc)
        p = plan(sc, **options)
        p.write_staged(folder, figures=not args.no_plots)
        written = folder.commit()
    print(p.report())
    print(p.result.report())
    print(f"wrote {', '.join(written)} to {out}/")
    if p.out_of_budget is not None:
        print(f"armnav plan: out of budget: the {p.options.budget_s:g} s of `--budget-s` ran out "
              f"{p.out_of_budget}; wrote the best plan found so far (plan.json says why)", file=sys.stderr)
    return EXIT_REACHED if p.reached else EXIT_NOT_REACHED


def cmd_view(args) -> int:
    if not 0 <= args.port <= 65535:
        raise ScenarioError(f"`--port` must be from 0 to 65535, got {args.port!r}")
    from ..support.checks import positive_option
    positive_option("--budget", args.budget, " (seconds)")
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
    except ImportError as exc:
        from ..support.extras import install_hint
        raise ScenarioError(f"`armnav view` needs the `view` extra ({exc.name} is missing): "
                            f"{install_hint('view')}") from None
    from ..viewer.server import bind, serve
    sc = _load(args.scenario)
    sock = bind(args.host, args.port)
    return serve(sc, sock=sock, open_browser=not args.no_browser, budget=args.budget,
                 on_start=lambda: _note_compile("view", sc))


def cmd_export(args) -> int:
    from ..support.checks import positive_option
    from ..present.export import write_urdf
    from ..present.output_folders import check_file
    if args.urdf is None and args.mjcf is None:
        raise ScenarioError("`export` needs `--urdf ARM.urdf` or `--mjcf ARM.xml` (or both)")
    if args.velocity_limit is not None:
        positive_option("--velocity-limit", args.velocity_limit, " (rad/s)")
    sc = _load(args.scenario)
    spec = _physics_spec(sc) if args.mjcf is not None else None   # the file's [physics], whichever form
    sc = _arm_or_arms(sc)
    for option, path in (("--urdf", args.urdf), ("--mjcf", args.mjcf)):
        if path is not None:
            check_file(path, option, _inputs(args), args.force)
    if args.urdf is not None and args.mjcf is not None:
        from ..present.output_folders import same_file
        from ..support.text import path as show
        if same_file(args.urdf, args.mjcf):
            raise ScenarioError(f"`--urdf` {show(args.urdf)} and `--mjcf` {show(args.mjcf)} name the same file; "
                                f"name two files")
    name = args.name or (Path(args.scenario).stem if args.scenario else "paper_example")
    text = None
    if args.mjcf is not None:   # everything checked before anything is written
        from ..physics.mjcf import mjcf
        text = mjcf(sc, spec, name=name, velocity=args.velocity_limit)
    from ..present.output_folders import claim_file
    if args.urdf is not None:
        print(f"wrote {write_urdf(sc, args.urdf, name=name, velocity=args.velocity_limit)}")
        claim_file(args.urdf, "export", "--urdf")
    if text is not None:
        from ..support.files import write_text
        write_text(args.mjcf, text)
        claim_file(args.mjcf, "export", "--mjcf")
        print(f"wrote {args.mjcf}")
    return 0


def _physics_spec(sc, rate=None):
    """The scenario's [physics] table (defaults without one), checked."""
    from ..scenario.physics_table import PhysicsSpec
    spec = PhysicsSpec.from_table(sc.tables.get("physics", {}))
    if rate is not None:
        from ..present.export import check_rate
        spec = replace(spec, control_rate=check_rate(rate, "--rate"))
    return spec


def cmd_physics(args) -> int:
    from ..present.animation import DURATION, FPS, check_options
    from ..physics.loop import check_run, import_mujoco, run_physics
    for name in ("fps", "duration"):
        if getattr(args, name) is not None and not args.animate:
            raise ScenarioError(f"`--{name}` needs `--animate`")
    if args.animate:
        check_options(FPS if args.fps is None else args.fps, DURATION if args.duration is None else args.duration)
    sc = _load(args.scenario, args)
    spec = _physics_spec(sc, args.rate)
    sc = _arm_or_arms(sc)
    from ..physics.mjcf import resolve_arm
    for a, one in enumerate(sc.arms):
        resolve_arm(spec, one, a, sc.n_arms)   # list lengths against each arm
    if sc.n_arms > 1:
        _check_arms_run(sc, args)     # every arm's disks in reach, the options as the run sees them
    sc = _with_t_final(sc, args.t_final)
    check_run(sc, spec)
    import_mujoco()                   # one line on how to install it, before any work
    from ..support.files import write_text
    from ..present.output_folders import OutputFolder, check_folder
    from ..physics.mjcf import mjcf
    figures = ("workspace.png", "angles.png", "tracking.png")
    out = Path(args.out)
    names = (("summary.json", "trajectory.csv", "arm.xml") + (() if args.no_plots else figures)
             + (ANIMATION if args.animate else ()))
    check_folder(out, "--out", names, _inputs(args), args.force)
    with OutputFolder(out, "physics", names=names, inputs=_inputs(args), force=args.force) as folder:   # owned, staged, stale files removed (as `run`)
        _note_compile("physics", sc)
        run = run_physics(sc, spec, progress=not args.no_progress)
        run.write_summary(folder.path("summary.json"))
        run.write_csv(folder.path("trajectory.csv"))
        write_text(folder.path("arm.xml"),
                   mjcf(sc, spec, name=Path(args.scenario).stem if args.scenario else "paper_example"))
        if not args.no_plots:
            run.save_figures(folder.stage_dir(figures))
        if args.animate:
            run.animate(folder.stage_dir(ANIMATION) / "animation.gif", fps=args.fps, duration=args.duration,
                        progress=not args.no_progress)
        written = folder.commit()
    print(run.report())
    print(f"wrote {', '.join(written)} to {out}/")
    return EXIT_REACHED if run.status == "reached" else EXIT_NOT_REACHED


def cmd_example(args) -> int:
    from ..support.files import write_text
    from ..present.output_folders import check_file
    from ..scenario.examples import paper_example
    if args.arms:
        from ..scenario.arms import three_arm_example, two_arm_example
        sc, what = (two_arm_example(), "two arms") if args.arms == 2 else (three_arm_example(), "three arms")
        text = (f"# {what.capitalize()} in one workspace (MATH.md section 11), whose paths cross: each arm has its own "
                f"landmarks and target and keeps its links link_radius clear of the other arms. Angles in radians.\n"
                + sc.to_toml())
    else:
        what = "the paper's example"
        text = ("# The paper's Sec. VI example (disk radii 0.5: the paper gives none). Angles in radians.\n"
                + paper_example().to_toml())
    if args.out:
        from ..present.output_folders import claim_file
        check_file(args.out, "--out", force=args.force)
        write_text(args.out, text)
        claim_file(args.out, "example", "--out")
        print(f"wrote {args.out} ({what}; edit it, then: armnav run {args.out})")
    else:
        sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    """The command line; returns the exit code (see the module docstring). Run as the
    ``armnav`` command (``argv`` None), the process ends here (:func:`_leave`)."""
    code = _main(argv)
    if argv is None:
        _leave(code)
    return code


def _leave(code: int) -> None:
    """End the process with ``code`` once the command is done, without the interpreter's
    teardown: freeing every module's objects (numba's, matplotlib's) was ~15% of a warm
    ``armnav run`` (issue #16). What that exit does that matters is done first, as
    multiprocessing does for its children: a thread still working is waited for, and a profiler
    or debugger gets its report (then Python exits as usual); the atexit callbacks run (logging, temporary folders), the standard
    streams are flushed."""
    import atexit
    import os
    import threading
    if sys.getprofile() is not None or sys.gettrace() is not None:   # a profiler or a debugger: its report comes at exit
        return
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.current_thread()):
        return
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):   # a closed or full stream: what was said is said
            pass
    os._exit(code)


def _main(argv):
    from ..support.interrupts import Interrupted, catching
    from ..support.text import one_line
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    # run as the `armnav` command (argv None): after a signal, later ones are ignored to the end
    with warnings.catch_warnings(record=True) as caught, catching(linger=argv is None) as signals:
        warnings.simplefilter("always")
        try:
            with _GuardedStdout() as out:
                code = args.func(args)
            if out.error is not None:
                print(f"armnav: warning: cannot write to standard output ({one_line(out.error.strerror or out.error)});"
                      f" the outputs are written", file=sys.stderr)
        except (ScenarioError, DomainError, OutputError) as exc:
            _flush(caught)
            print(f"armnav: error: {one_line(exc)}", file=sys.stderr)
            return EXIT_INPUT
        except Interrupted as exc:
            _forget_keyboard_interrupt()
            _flush(caught)
            print(f"armnav: {one_line(_interrupt_message(args, exc))}", file=sys.stderr)
            return exc.exit_code
        except KeyboardInterrupt:
            _forget_keyboard_interrupt()
            print("armnav: interrupted", file=sys.stderr)
            _cli_interrupt.late()
            return 130
        except BrokenPipeError:  # e.g. `armnav run | head`: not an error of ours
            import os
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return code if "code" in locals() else 0
        except OSError as exc:   # a write that failed after the checks (e.g. the disk filled up)
            _flush(caught)
            import re
            where = f" {re.sub(r'/[.]armnav-stage-[^/]+/', '/', str(exc.filename))!r}" if exc.filename else ""
            print(f"armnav: error: cannot write{where}: {one_line(exc.strerror or exc)}; nothing new "
                  f"was left half-written", file=sys.stderr)
            return EXIT_INPUT
        except Exception:
            if signals.signum is None:
                raise
            # the signal's KeyboardInterrupt came inside a C extension, which raised its own error
            # in its place (numpy's import: an ImportError, "could not import module datetime")
            _forget_keyboard_interrupt()
            _flush(caught)
            stopped = Interrupted(signals.signum)
            print(f"armnav: {one_line(_interrupt_message(args, stopped))}", file=sys.stderr)
            return stopped.exit_code
    _flush(caught)
    _forget_keyboard_interrupt()
    _cli_interrupt.late()   # the outcome is written: a Ctrl-C from here is still one line, exit 130
    return code


class _GuardedStdout:
    """Standard output for the length of a command: one that fails (``> /dev/full``, a full
    disk) is noted and then dropped, so that a report that cannot be printed never turns a
    command whose outputs are written into a failure (main warns instead). A broken pipe
    still ends the command (``armnav run | head``)."""

    def __init__(self):
        self.error: OSError | None = None

    def __enter__(self):
        self.inner = sys.stdout
        sys.stdout = self
        return self

    def __exit__(self, *exc):
        self.flush()
        sys.stdout = self.inner

    def _guard(self, call, *a):
        if self.error is not None:
            return None
        try:
            return call(*a)
        except BrokenPipeError:
            raise
        except OSError as exc:
            self.error = exc
            import os
            try:   # what is buffered goes nowhere, so that nothing fails again at exit (exit 120)
                os.dup2(os.open(os.devnull, os.O_WRONLY), self.inner.fileno())
                self.inner.flush()
            except (OSError, ValueError, AttributeError):
                pass
            return None

    def write(self, text):
        self._guard(self.inner.write, text)
        return len(text)

    def flush(self):
        self._guard(self.inner.flush)

    def __getattr__(self, name):   # isatty, fileno, encoding, ... as the real one
        return getattr(self.inner, name)


def _forget_keyboard_interrupt():
    """CPython marks a KeyboardInterrupt that escaped code run by eval() of a string (as
    namedtuple() does, so during many imports) as unhandled even once it is caught, and then
    ends the process by SIGINT (exit -2) instead of with our exit code; the next eval() of a
    string clears the mark (pythonrun.c, run_eval_code_obj)."""
    eval("None")


def _interrupt_message(args, exc) -> str:
    how = "interrupted" if exc.name == "SIGINT" else f"interrupted ({exc.name})"
    if args.command == "sweep" and exc.kept is not None:
        kept, planned, out = exc.kept
        return (f"{how}: kept the {kept} finished runs of {planned} in {Path(out) / 'sweep.csv'} "
                f"(summary.json says \"complete\": false)")
    if args.command == "compare" and exc.kept is not None:
        rows, out = exc.kept
        return (f"{how}: kept the {rows} finished rows in {Path(out) / 'compare.csv'} "
                f"(compare.json says \"interrupted\": true)")
    if args.command == "tune" and exc.kept is not None:
        trials, out = exc.kept
        best = f"best.toml is in {out}/" if trials else "no finished trial yet, so no best.toml"
        return f"{how}: the study keeps its {trials} finished trials; {best}; continue with --resume"
    return how


def _flush(caught):
    """Print the warnings of the command: each text once, and of a folded category (e.g. an
    OrderingWarning per sweep variation) only the first, with a count of the others."""
    from ..support.errors import FOLDED, folded_line
    from ..support.text import one_line
    seen, first, more = set(), {}, {}
    for w in caught:
        text = one_line(w.message)
        if not issubclass(w.category, UserWarning) or text in seen:   # each warning once
            continue
        seen.add(text)
        kind = next((c for c in FOLDED if issubclass(w.category, c)), None)
        if kind is not None and kind in first:
            more[kind] = more.get(kind, 0) + 1
            continue
        first[kind] = text
        print(f"armnav: warning: {text}", file=sys.stderr)
    for kind, n in more.items():
        print(f"armnav: warning: ... and {folded_line(kind, n)}", file=sys.stderr)
    caught.clear()


# -- sweep and tune -------------------------------------------------------------------------

def _add_sweep_and_tune(sub):
    def common(p, out):
        p.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
        p.add_argument("--out", default=out, help=f"output folder (default: {out})")
        p.add_argument("--seed", type=int, help="random seed (override the table's `seed`)")
        p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster: `local` starts a "
                       "LocalCluster, else the scheduler's address (tcp://host:8786); default: this machine")
        p.add_argument("--workers", type=int, help="worker processes (default: all cores)")
        p.add_argument("--t-final", type=float, help="override [simulation] t_final")
        p.add_argument("--run-timeout", type=float, metavar="SECONDS", help="wall-clock budget of one run; "
                       "a run past it is recorded as failed (default: 120 for sweep, 60 for tune; 0: none)")
        _force_option(p)
        _timing_option(p)

    sw = sub.add_parser("sweep", help="run many seeded variations of a scenario ([sweep] table)",
                        description="Run N variations of a scenario (random valid initial angles by default; "
                        "landmark jitter and parameter ranges from its [sweep] table) and write sweep.csv, "
                        "summary.json, success_rate.png and basin.png to --out. Same seed, same files.")
    common(sw, "armnav-sweep")
    sw.add_argument("--samples", type=int, help="number of runs (override [sweep] samples)")
    sw.add_argument("--vary", nargs="+", metavar="NAME", help="what to vary, e.g. initial_angles landmarks "
                    "gain (override [sweep] vary; parameters need a range in [sweep.ranges])")
    sw.add_argument("--chunk-size", type=int, help="runs per task (default: about 4 tasks per worker, <= 50)")
    sw.add_argument("--stop-on-stall", action="store_true", help="end stalled runs early "
                    "([simulation] stop_on_stall = true)")
    sw.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sw.set_defaults(func=cmd_sweep)

    tu = sub.add_parser("tune", help="search the controller's gains with Optuna ([tune] table)",
                        description="Search xi, eta per landmark and target, gain and tau for the fastest "
                        "robust run (every landmark in order, margins kept, over several initial poses); "
                        "write best.toml, report.json and report.md to --out. Several arms ([[arms]]) are tuned "
                        "together: xi and tau are shared, each arm's gain and etas are its own parameters "
                        "(arm1_gain, arm2_eta_target, ...), written back into each arm's table of best.toml.")
    common(tu, "armnav-tune")
    tu.add_argument("--trials", type=int, help="trials to run now (override [tune] trials)")
    tu.add_argument("--storage", metavar="URL", help="Optuna storage, any SQLAlchemy URL "
                    "(default: sqlite:///OUT/study.db)")
    tu.add_argument("--study", help="study name (override [tune] study; default armnav)")
    tu.add_argument("--resume", action="store_true", help="continue the study (create it if missing)")
    tu.add_argument("--poses", type=int, help="initial poses per trial (override [tune] poses)")
    tu.set_defaults(func=cmd_tune)


def _load_with_table(path, table: str, args=None):
    sc = _load(path, args)
    return sc, sc.tables.get(table, {})


def _with_t_final(sc, t_final, stop_on_stall=False):
    from ..scenario.schema import Simulation
    changes = {}
    if t_final is not None:
        changes["t_final"] = t_final
    if stop_on_stall:
        changes["stop_on_stall"] = True
    return sc.replace(simulation=Simulation(**{**sc.simulation.__dict__, **changes})) if changes else sc


def _timeout(args) -> dict:
    if args.run_timeout is None:
        return {}
    from ..studies.executor import MAX_WALL_S as MAX_RUN_TIMEOUT
    if not 0 <= args.run_timeout <= MAX_RUN_TIMEOUT:
        raise ScenarioError(f"`--run-timeout` must be between 0 (no limit) and {MAX_RUN_TIMEOUT:g} seconds, "
                            f"got {args.run_timeout!r}")
    return {"timeout": args.run_timeout or None}


def cmd_sweep(args) -> int:
    import time
    from ..scenario.sampling import SweepSpec
    from ..studies.sweep import run_sweep
    sc, table = _load_with_table(args.scenario, "sweep", args)
    sc = _with_t_final(sc, args.t_final, args.stop_on_stall)
    vary = None if args.vary is None else [v for item in args.vary for v in item.split(",") if v]
    spec = SweepSpec.from_table(table).with_overrides(samples=args.samples, seed=args.seed, vary=vary)
    out = Path(args.out)
    start = time.perf_counter()
    run = run_sweep(sc, spec, out, scheduler=args.scheduler, workers=args.workers,
                    chunk_size=args.chunk_size, plots=not args.no_plots, inputs=_inputs(args), force=args.force,
                    on_start=lambda: _note_compile("sweep", sc), **_timeout(args))
    wall = time.perf_counter() - start
    s = run.summary
    ttt = s["time_to_target"]
    lo, hi = s["success_ci95"]
    print(f"{s['runs']} runs: {s['status_counts']['reached']} reached, {s['status_counts']['stalled']} stalled, "
          f"{s['status_counts']['timeout']} timeout, {s['status_counts']['failed']} failed")
    print(f"success rate {s['success_rate']:.1%} (95% Wilson interval {lo:.1%} to {hi:.1%})")
    for a, arm in enumerate(s.get("arms", ())):   # several arms: each arm's own outcome
        c, t = arm["status_counts"], arm["time_to_target"]
        print(f"  arm {a + 1}: {c['reached']} reached, {c['stalled']} stalled, {c['timeout']} timeout, "
              f"{c['failed']} failed" + ("" if t is None else f"; time to target median {t['median']:.4g}"))
    if ttt is not None:
        print(f"time to target: median {ttt['median']:.4g} (q05 {ttt['q05']:.4g}, q95 {ttt['q95']:.4g}; "
              f"timing {s['timing']})")
    print(f"wrote sweep.csv, summary.json{'' if args.no_plots else ', success_rate.png, basin.png'} to {out}/ "
          f"in {wall:.1f} s ({s['runs'] / wall:.1f} runs/s)")
    return EXIT_SOME_FAILED if s["status_counts"]["failed"] else EXIT_OK


def cmd_tune(args) -> int:
    from ..studies.tune import TuneSpec, run_tune
    sc, table = _load_with_table(args.scenario, "tune", args)
    sc = _with_t_final(sc, args.t_final)
    spec = TuneSpec.from_table(table).with_overrides(trials=args.trials, seed=args.seed, study=args.study,
                                                     poses=args.poses)
    out = Path(args.out)
    run = run_tune(sc, spec, out, storage=args.storage, resume=args.resume, scheduler=args.scheduler,
                   workers=args.workers, inputs=_inputs(args), force=args.force,
                   on_start=lambda: _note_compile("tune", sc), **_timeout(args))
    if run.report is None:
        print("no finished trial yet: nothing to report (run some with --trials N)")
        return EXIT_SOME_FAILED
    r = run.report
    for who in ("start", "best"):
        e = r["evaluation"][who]
        med = e["median_time_to_target"]
        print(f"{who:5s}: success {e['successes']}/{e['poses']} fresh poses ({e['success_rate']:.0%}), "
              f"median time to target {'never' if med is None else f'{med:.4g}'}")
    study = "" if args.storage is not None else ", study.db"   # the default storage (--resume continues it)
    print(f"best trial {r['best_trial']} of {r['trials']}; wrote best.toml, report.json, report.md{study} to {out}/"
          + (f"; the study is in {r['storage']}" if args.storage is not None else ""))
    if run.failed_runs:
        print(f"{run.failed_runs} runs ended `failed` (see the trials' user attributes failed_runs)")
    return EXIT_SOME_FAILED if run.failed_runs else EXIT_OK
