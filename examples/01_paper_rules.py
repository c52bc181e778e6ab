"""The paper's example under both switching rules

The example of Sec. VI of the paper: a six-link arm with its base at (5, 5) visits four
landmarks in order and ends at the target (4, 28.5). Under the ``reach`` rule (armnav's
default: switch to the next landmark once the end effector is inside the current one's disk)
the arm reaches the target. Under the paper's own rule (eq. 9, on the distance from the start)
it stalls just short of landmark 1, at a local minimum of L_1 (see *How it works*, section 5),
and armnav says so instead of reporting a success.

This is what `armnav run` and `armnav run --switching paper` do; the files written are the ones
the command line writes (`summary.json`, `trajectory.csv`, the three figures).
"""

import sys
from dataclasses import replace
from pathlib import Path

import armnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/01_paper_rules")
paper = armnav.paper_example()                       # the scenario of examples/paper.toml

for rule in ("reach", "paper"):
    sc = paper.replace(control=replace(paper.control, switching=rule))
    result = armnav.simulate(sc)
    print(f"--- rule {rule!r}")
    print(result.report())
    result.write_summary(out / rule / "summary.json")
    result.write_csv(out / rule / "trajectory.csv")
    result.save_figures(out / rule)                  # workspace.png, angles.png, lyapunov.png
    (out / rule / "report.txt").write_text(result.report() + "\n")
