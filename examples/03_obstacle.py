"""An obstacle in the way

An `[[obstacles]]` table adds the LbCS avoidance terms beta / W_ik to L_p for every link i
(beyond the paper; *How it works*, section 8), so no link touches the obstacle. Here a disk of
radius 0.8 sits between landmarks 2 and 3 of the paper's example, where the unobstructed arm
would pass. `min_clearance` in the summary is the smallest distance between any link and the
obstacle over the run.

The same scenario as a file: `examples/obstacle.toml`.
"""

import sys
from pathlib import Path

import armnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/03_obstacle")
here = Path(__file__).resolve().parent
sc = armnav.load_scenario(here / "obstacle.toml")
print(f"obstacle: centre {sc.obstacles[0].center}, radius {sc.obstacles[0].radius}")

result = armnav.simulate(sc)
print(result.report())
result.write_summary(out / "summary.json")
result.save_figures(out)      # the workspace figure draws the obstacle; the Lyapunov one adds a clearance panel
