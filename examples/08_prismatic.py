"""A telescoping end effector (prismatic joint)

The paper closes with prismatic arms as future work. Here the Sec. VI arm's last joint is
prismatic (MATH.md section 10): its state is the link's length l_6, within [2, 9], and its
relative angle is fixed. The same controller q' = -g dL_p/dq moves the five angles and the
length together; the barriers l_6 - 2 and 9 - l_6 keep the length inside its limits.
`final_state` in the summary names the length `l_6`; the angle figure plots it beside the
angles, and the workspace figure draws the link at its current length.

The same scenario as a file: `examples/prismatic.toml`.
"""

import sys
from pathlib import Path

import armnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/08_prismatic")
here = Path(__file__).resolve().parent
sc = armnav.load_scenario(here / "prismatic.toml")
print("joint types:", ", ".join(sc.arm.types))

result = armnav.simulate(sc)
print(result.report())
print("final state:", {k: round(v, 4) for k, v in result.final_state.items()})
result.write_summary(out / "summary.json")
result.write_csv(out / "trajectory.csv")
result.save_figures(out)
