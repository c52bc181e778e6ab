"""A joint speed limit

`[control] max_joint_speed` caps every joint speed |dphi_i/dt| by scaling all of them by one
common factor (beyond the paper; *How it works*, section 8). The end effector follows the same
path, the switches happen at the same points and L_p still never rises; only the timing
changes. On the paper's example the unlimited controller peaks at over a thousand rad/s in the
first instants; with a 1 rad/s limit the run takes a little longer to reach the target.

The same scenario as a file: `examples/speed_limit.toml`.
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

import armnav
from armnav.core.kinematics import joint_positions

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/02_speed_limit")
free = armnav.paper_example()
limited = free.replace(control=replace(free.control, max_joint_speed=1.0))   # rad/s, every joint

runs = {"unlimited": armnav.simulate(free), "max_joint_speed = 1": armnav.simulate(limited)}
for name, r in runs.items():
    ttt = "never" if r.time_to_target is None else f"{r.time_to_target:.4g}"
    print(f"{name:20s} {r.status}: peak joint speed {r.max_joint_speed:8.4g} rad/s, "
          f"switches at {', '.join(f'{s:.3g}' for s in r.switch_times)}, time to target {ttt}")

# the same path: the switches happen at the same points (where the path enters each landmark's disk)
def switch_points(r):
    arm = r.scenario.arm
    return np.array([joint_positions(np.array(arm.base), np.array(arm.lengths), phi)[-1]   # eq. (1)
                     for phi in r.at(r.switch_times)])


gap = np.max(np.abs(switch_points(runs["unlimited"]) - switch_points(runs["max_joint_speed = 1"])))
print(f"the switch points of the two runs differ by at most {gap:.1g}")

import matplotlib.pyplot as plt

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
for name, r in runs.items():
    speed = np.max(np.abs(np.gradient(r.angles, r.t, axis=0)), axis=1)
    ax1.loglog(r.t[1:], speed[1:], label=name)
    ax2.plot(*r.end_effector.T, label=name)
ax1.set(xlabel="t", ylabel="max_i |dphi_i/dt| (rad/s)", title="joint speeds")
ax2.set(xlabel="x", ylabel="y", title="end-effector paths (the same)", aspect="equal")
for ax in (ax1, ax2):
    ax.legend()
out.mkdir(parents=True, exist_ok=True)
fig.tight_layout()
fig.savefig(out / "speed_limit.png", dpi=90)
runs["max_joint_speed = 1"].save_figures(out / "limited")
