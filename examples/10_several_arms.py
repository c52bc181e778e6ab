"""Two arms that must pass each other

Two 3-link arms stand 3.5 apart (MATH.md section 11). Arm 1 reaches over to the right by a
high landmark while arm 2 swings under it to the left: their paths cross. One composite
Lyapunov function L = L_1 + L_2 drives both; each arm's L_a counts the other arm's base and
joints as disks of radius r_1 + r_2 (the links' radii), so the links stay apart, and each arm
switches alone. The proof check runs on L in every combination of modes; the report gives
the smallest arm-to-arm clearance and where it happened. The figures draw each arm in its own
colour with its own landmark and target; the Lyapunov figure shows L beside each L_a.

The same scenario as a file: `examples/two_arms.toml` (`armnav example --arms`); a third arm
below them is `examples/three_arms.toml`.
"""

import sys
from pathlib import Path

import armnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/10_several_arms")
here = Path(__file__).resolve().parent
sc = armnav.load_scenario(here / "two_arms.toml")
print("arms:", sc.n_arms, "link radii:", sc.link_radii)

result = armnav.simulate(sc)
print(result.report())
result.write_summary(out / "summary.json")
result.write_csv(out / "trajectory.csv")
result.save_figures(out)
