"""A sweep: where does the paper's controller succeed?

`armnav sweep` runs many seeded variations of a scenario. Here: random initial poses of the
paper's arm (uniform inside the joint limits D), each run to t = 100 and stopped early once it
stalls. `basin.png` shows each run's outcome over the first two varied quantities (here phi_1
and phi_2); `success_rate.png` the share that reached the target, binned by each. The same seed
gives the same runs, on any machine and any executor.

The same from the command line (a few hundred samples are better):

    armnav sweep examples/paper.toml --samples 300 --seed 1 --t-final 100 --stop-on-stall --out sweep-out
"""

import sys
from dataclasses import replace
from pathlib import Path

import armnav
from armnav.scenario.sampling import SweepSpec
from armnav.studies.sweep import run_sweep

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/04_sweep_basin")
THUMBNAIL = "basin.png"                            # the figure the gallery index shows
paper = armnav.paper_example()
sc = paper.replace(simulation=replace(paper.simulation, t_final=100.0, stop_on_stall=True))

spec = SweepSpec(samples=60, seed=1, vary=("initial_angles",))
run = run_sweep(sc, spec, out, workers=1)     # workers=None: all cores; scheduler="local": Dask

s = run.summary
lo, hi = s["success_ci95"]
print(f"{s['runs']} runs: {s['status_counts']}")
print(f"success rate {s['success_rate']:.1%} (95% Wilson interval {lo:.1%} to {hi:.1%})")
print("files:", ", ".join(sorted(p.name for p in out.iterdir())))
print("first rows of sweep.csv:")
print("\n".join((out / "sweep.csv").read_text().splitlines()[:4]))
