"""The landmark attractor

In the paper's L_p (eq. 8) the outer factor is C = |X - c_rho|^2 / 2, the distance to the
*target*, in every mode: L_p vanishes at the target whatever landmark is active, so an arm that
starts near the target can park there in mode 1 and stall. `[control] attractor = "landmark"`
(beyond the paper; *How it works*, section 9) makes mode p <= h use the active landmark's own
A_p as the outer factor instead; the final mode is unchanged. With the paper's parameters,
chosen for eq. 8, that is slow; `xi = 1.0` suits it.

Here: the paper's pose under both forms, and a few random poses (the same seeded draw for both)
to compare how often each reaches the target. `armnav run --attractor landmark` does the same
from the command line.
"""

import math
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import armnav
from armnav.support.errors import OrderingWarning
from armnav.scenario.sampling import random_poses

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/06_attractor")
paper = armnav.paper_example(t_final=100.0, stop_on_stall=True)
forms = {"target (eq. 8)": paper,
         "landmark, xi = 1": paper.replace(control=replace(paper.control, attractor="landmark", xi=1.0))}

runs = {name: armnav.simulate(sc) for name, sc in forms.items()}
for name, r in runs.items():
    print(f"paper's pose, {name:17s}: {r.status}, time to target {r.time_to_target:.4g}, "
          f"switches at {', '.join(f'{s:.3g}' for s in r.switch_times)}")

poses = random_poses(paper, 40, seed=0)          # the same poses for both forms
for name, sc in forms.items():
    with warnings.catch_warnings():               # random starts need not keep Def. 3's order
        warnings.simplefilter("ignore", OrderingWarning)
        batch = [sc.replace(arm=replace(sc.arm, initial_angles=pose)) for pose in poses]
    results = armnav.simulate_many(batch, workers=1)
    reached = sum(r.status == "reached" for r in results)
    target = sc.target
    stalled_at_target = sum(r.status == "stalled" and r.mode[-1] == 1
                            and math.dist(r.final_end_effector, target.center) <= target.radius
                            for r in results)
    print(f"{len(poses)} random poses, {name:17s}: {reached} reached, "
          f"{stalled_at_target} parked at the target in mode 1")

import matplotlib.pyplot as plt

fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
for ax, (name, r) in zip(axes, runs.items()):
    r.plot_workspace(ax=ax)
    ax.set_title(f"{name}: time to target {r.time_to_target:.3g}")
out.mkdir(parents=True, exist_ok=True)
fig.tight_layout()
fig.savefig(out / "attractor.png", dpi=80)
