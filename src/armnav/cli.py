"""The command line: ``armnav run``, ``armnav example``. A thin layer over the API.

Exit codes: 0 reached; 1 stalled, timeout or failed (outputs still written); 2 invalid
input (one line on stderr naming the field and the value; nothing written).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import replace
from pathlib import Path

from .errors import DomainError, ScenarioError

EXIT_REACHED, EXIT_NOT_REACHED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own usage errors: one line, exit 2
        self.exit(EXIT_INPUT, f"armnav: error: {message} (see `armnav --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="armnav", description="Navigate a planar n-link revolute arm through ordered "
                 "landmarks to a target with switched Lyapunov-based (LbCS) velocity controllers.")
    from . import __version__
    ap.add_argument("--version", action="version", version=f"armnav {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="simulate a scenario (default: the paper's Sec. VI example)",
                         description="Simulate a scenario file, or the paper's example when none is given; "
                         "print a report and write summary.json, trajectory.csv and figures to --out.")
    run.add_argument("scenario", nargs="?", help="scenario TOML file (default: the paper's example)")
    run.add_argument("--out", default="armnav-out", help="output folder (default: armnav-out)")
    run.add_argument("--method", choices=("auto", "scipy", "rk4"), help="override [simulation] method")
    run.add_argument("--dt", type=float, help="RK4 step (override [simulation] dt)")
    run.add_argument("--t-final", type=float, help="override [simulation] t_final")
    run.add_argument("--switching", choices=("reach", "paper"), help="override [control] switching")
    run.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    run.set_defaults(func=cmd_run)

    ex = sub.add_parser("example", help="print the paper's example as a scenario TOML to start from")
    ex.add_argument("--out", help="write it to this file instead of standard output")
    ex.set_defaults(func=cmd_example)
    return ap


def _load(path):
    from .scenario import load_scenario, paper_example
    return paper_example() if path is None else load_scenario(path)


def _override(sc, args):
    from .scenario import Simulation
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
    return sc


def cmd_run(args) -> int:
    from .simulate import simulate
    sc = _override(_load(args.scenario), args)
    result = simulate(sc)
    out = Path(args.out)
    result.write_summary(out / "summary.json")
    result.write_csv(out / "trajectory.csv")
    written = ["summary.json", "trajectory.csv"]
    if not args.no_plots:
        written += [p.name for p in result.save_figures(out)]
    print(result.report())
    print(f"wrote {', '.join(written)} to {out}/")
    return EXIT_REACHED if result.status == "reached" else EXIT_NOT_REACHED


def cmd_example(args) -> int:
    from .files import write_text
    from .scenario import paper_example
    text = ("# The paper's Sec. VI example (disk radii 0.5: the paper gives none). Angles in radians.\n"
            + paper_example().to_toml())
    if args.out:
        write_text(args.out, text)
    else:
        sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = args.func(args)
        except (ScenarioError, DomainError) as exc:
            _flush(caught)
            print(f"armnav: error: {exc}", file=sys.stderr)
            return EXIT_INPUT
        except KeyboardInterrupt:
            print("armnav: interrupted", file=sys.stderr)
            return 130
        except BrokenPipeError:  # e.g. `armnav run | head`: not an error of ours
            import os
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return code if "code" in locals() else 0
    _flush(caught)
    return code


def _flush(caught):
    for w in caught:
        if issubclass(w.category, UserWarning):
            print(f"armnav: warning: {w.message}", file=sys.stderr)
