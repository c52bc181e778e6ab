"""Tuning the gains

`armnav tune` searches xi, one eta per landmark and for the target, the gain and tau with
Optuna (seeded TPE), scoring each trial on several initial poses: fewer failed poses always
win, then a shorter mean time to target. The scenario it starts from is trial 0. It writes
`best.toml` (a scenario `armnav run` accepts) and a report comparing the start and the best
on fresh poses. Here only a few trials and short runs, to keep this page quick to build;
real studies use more (`--trials 50`) and can share a database (`--storage`, `--resume`).

The same from the command line:

    armnav tune examples/paper.toml --trials 40 --out tune-out && armnav run tune-out/best.toml
"""

import sys
from dataclasses import replace
from pathlib import Path

import armnav
from armnav.studies.tune import TuneSpec, run_tune

out = Path(sys.argv[1] if len(sys.argv) > 1 else "armnav-out/examples/05_tuning")
paper = armnav.paper_example()
sc = paper.replace(simulation=replace(paper.simulation, t_final=100.0, stop_on_stall=True))

spec = TuneSpec(trials=8, seed=0, poses=2, eval_poses=4)
run = run_tune(sc, spec, out, workers=1)
r = run.report
for who in ("start", "best"):
    e = r["evaluation"][who]
    print(f"{who:5s}: {e['successes']}/{e['poses']} fresh poses reached, "
          f"median time to target {e['median_time_to_target']}")
print("best parameters:", {k: v if isinstance(v, str) else f"{v:.3g}"   # "attractor" is a name
                          for k, v in sorted(run.best_params.items())})

# the tuned scenario against the start, from the paper's own pose
start, best = armnav.simulate(sc), armnav.simulate(armnav.load_scenario(out / "best.toml"))
print(f"from the paper's pose: start {start.status} (time to target {start.time_to_target}), "
      f"best {best.status} (time to target {best.time_to_target})")

import matplotlib.pyplot as plt

fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
values = [t.value for t in run.study.trials if t.value is not None]
axes[0].plot(range(len(values)), values, "o-")
axes[0].set(xlabel="trial", ylabel="objective (failed poses x t_final + mean time)", title="the study")
best.plot_workspace(ax=axes[1])
axes[1].set_title("best.toml from the paper's pose")
start.plot_workspace(ax=axes[2])
axes[2].set_title("the start from the paper's pose")
fig.tight_layout()
fig.savefig(out / "tuning.png", dpi=80)
