"""An obstacle that moves

Beyond the paper (MATH.md section 11): an obstacle given a `path` of time-stamped points comes
down across the end effector's way from landmark 3 to landmark 4 just as the arm passes, goes on
through the workspace and parks at the right. Its centre o(t) is part of L_p, so the controller
keeps every link clear of it where it is at each instant; the proof check takes off the part of
dL/dt that the obstacle's own motion makes (dL/dt - dL/dt|_q <= 0), and the clearance is measured
against o(t). The workspace figure draws its path (dotted) and, faded, where it was at the times
of the arm's snapshots. A second run puts an obstacle on a course through the arm's base, which
no motion of the arm can escape: it ends `failed`, saying when, which link and how much clearance
was lost.

The same scenario as a file: `examples/moving_obstacle.toml`.
"""

import sys
from pathlib import Path

import armnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/09_moving_obstacle")
here = Path(__file__).resolve().parent
sc = armnav.load_scenario(here / "moving_obstacle.toml")
print("path of obstacles[0]:", sc.obstacles[0].path)

result = armnav.simulate(sc)
print(result.report())
result.write_summary(out / "summary.json")
result.save_figures(out)

base_hit = sc.replace(obstacles=(armnav.Obstacle(center=(12.0, 5.5), radius=0.8, velocity=(-3.0, 0.0)),))
caught = armnav.simulate(base_hit, t_final=5.0)
print(caught.status, "-", caught.message)
