"""How long armnav takes to start, as ratios to a bare scientific Python start-up (issue 16).

    PYTHONPATH=src python benchmarks/startup.py [--repeat 3] [--commands sweep,tune,plan]

B is ``python -c "import numpy, scipy.integrate, matplotlib.pyplot"`` on this machine, in
this run. Then, each as a fresh process, on a copy of the package without numba's cache (in a
temporary folder; the real cache is left alone):

- jit: ``armnav run`` with numba's cache empty and nothing compiled ahead (``NUMBA_CACHE_DIR``
  a new folder): what the first run cost before the build compiled the kernel;
- build: ``python -m armnav.warmup``, what ``pip install .`` now runs once (setup.py);
- cold: the first ``armnav run`` after it, figures included: the first run after an
  install; goal <= 10 B;
- warm: every later ``armnav run``, figures included; goal <= 2 B;
- ``armnav --help`` and ``armnav example``; goal <= 1.5 B.

``--warm-only`` times B, warm, ``--help`` and ``example`` alone, on the package as it is (its
own numba cache, filled by one run first): a minute instead of several, for trying a change.
``--commands`` also times the cold start of other commands (each in its own fresh cache) and
prints what the first call compiles, for the estimates in :mod:`armnav.support.compile_note`. Wall
and CPU seconds (user + system of the child) are printed; the ratios use the median of
``--repeat`` runs (cold: one run; it is the slow one), B measured between the others so that
load on a shared machine hits both.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BARE = [sys.executable, "-c", "import numpy, scipy.integrate, matplotlib.pyplot"]
ARMNAV = [sys.executable, "-m", "armnav"]
GOALS = {"cold": 10.0, "warm": 2.0, "--help": 1.5, "example": 1.5}


def timed(argv, env=None, cwd=None) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, stderr) of one fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)} exited {p.returncode}:\n{p.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, p.stderr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--commands", default="", help="comma-separated: also time these cold (sweep, plan, ...)")
    ap.add_argument("--warm-only", action="store_true",
                    help="only B, warm, --help and example, on the package in place (its own cache)")
    ap.add_argument("--docs", action="store_true",
                    help="also write the table into docs/getting-started.md (between its startup markers)")
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="armnav-startup-"))
    import armnav
    shutil.copytree(Path(armnav.__file__).parent, work / "src" / "armnav",
                    ignore=shutil.ignore_patterns("__pycache__"))   # the package as pip builds it
    env = dict(os.environ, PYTHONPATH=str(work / "src"))
    for name in ("NUMBA_DISABLE_JIT", "NUMBA_CACHE_DIR"):
        env.pop(name, None)
    jit_env = dict(env, NUMBA_CACHE_DIR=str(work / "numba-cache"))   # empty: nothing compiled ahead
    out = str(work / "out")
    rows: dict[str, list[tuple[float, float]]] = {"B": []}
    notice = []
    if args.warm_only:   # the package in place
        env = dict(os.environ, PYTHONPATH=str(Path(armnav.__file__).parents[1]))
        env.pop("NUMBA_DISABLE_JIT", None)
    try:
        if args.warm_only:
            timed(ARMNAV + ["run", "--out", out, "--no-progress"], env=env)   # fills its cache if need be
        else:
            cold_rows(rows, env, jit_env, out, notice)
        for k in range(args.repeat):
            rows["B"].append(timed(BARE)[:2])
            rows.setdefault("warm", []).append(timed(ARMNAV + ["run", "--out", out, "--no-progress"], env=env)[:2])
            rows.setdefault("--help", []).append(timed(ARMNAV + ["--help"], env=env)[:2])
            rows.setdefault("example", []).append(timed(ARMNAV + ["example"], env=env)[:2])
        extra = {}
        for cmd in [c for c in args.commands.split(",") if c]:
            cenv = dict(jit_env, NUMBA_CACHE_DIR=str(work / f"cache-{cmd}"))
            argv = {"sweep": ["sweep", "--samples", "20", "--workers", "1", "--out", str(work / "sw")],
                    "tune": ["tune", "--trials", "2", "--workers", "1", "--out", str(work / "tu")],
                    "plan": ["plan", "--out", str(work / "pl")],
                    "physics": ["physics", "--out", str(work / "ph"), "--no-progress"]}.get(cmd, [cmd])
            extra[cmd] = timed(ARMNAV + argv, env=cenv)[:2]
    finally:
        shutil.rmtree(work, ignore_errors=True)
    b_wall = statistics.median(w for w, _ in rows["B"])
    b_cpu = statistics.median(c for _, c in rows["B"])
    print(f"load average before/after: {os.getloadavg()[0]:.2f}")
    print(f"{'':10s} {'wall s':>8s} {'CPU s':>8s} {'wall / B':>9s} {'CPU / B':>8s}   goal")
    for name, vals in rows.items():
        w = statistics.median(v[0] for v in vals)
        c = statistics.median(v[1] for v in vals)
        goal = GOALS.get(name)
        mark = "" if goal is None else f"<= {goal:g} B  {'ok' if w / b_wall <= goal else 'MISSED'}"
        print(f"{name:10s} {w:8.2f} {c:8.2f} {w / b_wall:9.2f} {c / b_cpu:8.2f}   {mark}")
    for cmd, (w, c) in extra.items():
        print(f"{'cold ' + cmd:10s} {w:8.2f} {c:8.2f} {w / b_wall:9.2f} {c / b_cpu:8.2f}")
    if not args.warm_only:
        print("the jit run's notice:", notice[0] if notice else "(none)")
    if args.docs and not args.warm_only:
        write_docs(rows, b_wall, b_cpu)


def cold_rows(rows, env, jit_env, out, notice) -> None:
    """jit (nothing compiled ahead), build (the warm-up pip runs) and cold (the first run after it)."""
    rows["B"].append(timed(BARE)[:2])
    wall, cpu, err = timed(ARMNAV + ["run", "--out", out, "--no-progress"], env=jit_env)
    rows["jit"] = [(wall, cpu)]
    notice += [line for line in err.splitlines() if "compiling" in line]
    rows["build"] = [timed([sys.executable, "-m", "armnav.warmup"], env=env)[:2]]
    rows["B"].append(timed(BARE)[:2])
    rows["cold"] = [timed(ARMNAV + ["run", "--out", out, "--no-progress"], env=env)[:2]]


WHAT = {"jit": "first `armnav run`, nothing compiled ahead (empty numba cache)",
        "build": "`python -m armnav.warmup`, once, during `pip install .`",
        "cold": "first `armnav run` after `pip install .`, figures included",
        "warm": "every later `armnav run`, figures included",
        "--help": "`armnav --help`", "example": "`armnav example`"}


def write_docs(rows, b_wall, b_cpu) -> None:
    """The measured table into docs/getting-started.md, between <!-- startup:table --> and
    <!-- /startup -->, and the build time into <!-- startup:build -->. Wall-clock ratios are
    the goals'; the CPU ratios beside them move less with the load of a shared machine."""
    import re
    page = Path(__file__).resolve().parents[1] / "docs" / "getting-started.md"
    lines = ["| | wall | CPU | goal (wall) |", "|---|---|---|---|"]
    for name, what in WHAT.items():
        w = statistics.median(v[0] for v in rows[name])
        c = statistics.median(v[1] for v in rows[name])
        goal = GOALS.get(name)
        lines.append(f"| {what} | {w / b_wall:.1f} B | {c / b_cpu:.1f} B | {'' if goal is None else f'<= {goal:g} B'} |")
    lines.append(f"\nB = {b_wall:.2f} s of wall and {b_cpu:.2f} s of CPU time here (load average "
                 f"{os.getloadavg()[0]:.1f}).")
    text = page.read_text()
    text = re.sub(r"(<!-- startup:table -->\n).*?(<!-- /startup -->)", lambda m: m.group(1) + "\n".join(lines) + "\n"
                  + m.group(2), text, flags=re.S)
    build = statistics.median(v[0] for v in rows["build"])
    text = re.sub(r"(<!-- startup:build -->).*?(<!-- /startup -->)", lambda m: f"{m.group(1)}about {build:.0f} s"
                  f"{m.group(2)}", text, flags=re.S)
    page.write_text(text)


if __name__ == "__main__":
    main()
