"""Planning: automatic escape landmarks

From most starting poses the paper's controller stalls short of a landmark (a local minimum of
L_p, a jam against the joint limits). `armnav plan` (`armnav.plan` from Python) searches for
landmarks of its own to insert before the goal the arm missed, marked `auto = true`, and for the
attractor, until a run reaches the target through every user landmark in order; the outcome is
a plain scenario whose run keeps every proof check (*Planning* guide).

Here: twelve seeded random poses of the paper's example, each run as given and then planned
(`max_trials` caps the search, so the plans are the same on any machine), and the first stalled
pose's run next to its plan, with the automatic landmarks orange and labelled a1, a2, ..
`armnav plan my.toml --out plan-out` does the same from the command line.
"""

import sys
import warnings
from dataclasses import replace
from pathlib import Path

import armnav
from armnav.support.errors import OrderingWarning
from armnav.scenario.sampling import random_poses

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/07_planning")
paper = armnav.paper_example()
with warnings.catch_warnings():                   # random starts need not keep Def. 3's order
    warnings.simplefilter("ignore", OrderingWarning)
    starts = [paper.replace(arm=replace(paper.arm, initial_angles=pose))
              for pose in random_poses(paper, 12, seed=3)]

given = [armnav.simulate(sc) for sc in starts]
plans = [armnav.plan(sc, max_trials=200) for sc in starts]
print(f"{len(starts)} random poses: {sum(r.status == 'reached' for r in given)} reach as given, "
      f"{sum(p.reached for p in plans)} with a plan")
for i, (r, p) in enumerate(zip(given, plans)):
    if r.status != "reached":
        print(f"pose {i:2d}: as given {r.status:8s} -> plan {'found' if p.reached else 'not found'}, "
              f"{len(p.auto_landmarks)} automatic landmark(s), attractor {p.attractor!r}, "
              f"{len(p.attempts)} runs")

first = next(i for i, r in enumerate(given) if r.status != "reached")
shown = plans[first]
out.mkdir(parents=True, exist_ok=True)
(out / "planned.toml").write_text(shown.scenario.to_toml())   # `armnav run` repeats the run

import matplotlib.pyplot as plt

fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
given[first].plot_workspace(ax=axes[0])
axes[0].set_title(f"pose {first} as given: {given[first].status}")
shown.result.plot_workspace(ax=axes[1])
axes[1].set_title(f"planned: {shown.result.status}, {len(shown.auto_landmarks)} automatic landmark(s)")
fig.tight_layout()
fig.savefig(out / "planning.png", dpi=80)
THUMBNAIL = "planning.png"
