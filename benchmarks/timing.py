"""Time to target at the speed limit (issue 28): LbCS timed "limit" against RRT-Connect.

    PYTHONPATH=src python benchmarks/timing.py [--poses 20] [--seed 0] [--settings paper,obstacle,long]

On the three settings of docs/compare.md (the paper's example, examples/obstacle.toml,
``armnav.long_arm(12)``), every method at 1 rad per unit time, it runs ``armnav.compare`` with
every method (lbcs timed "limit", compare's default; ``--methods`` for fewer, rrt-connect always
among them), and the same poses once more
through ``armnav.simulate`` on the scenario as given (timed "gradient", unlimited). It prints, per setting, each method's median time to target as a
ratio to RRT-Connect's in the same run (smaller is faster), how many poses each reached, and
whether "limit" reaches from exactly the poses "gradient" reaches from, every proof check kept
(compare counts a row as reached only with them).
"""

from __future__ import annotations

import argparse
import statistics
from dataclasses import replace
from pathlib import Path

import armnav

ROOT = Path(__file__).resolve().parents[1]
SPEED = 1.0   # rad per unit time, every method


def settings() -> dict:
    return {"paper": armnav.paper_example(),
            "obstacle": armnav.load_scenario(ROOT / "examples" / "obstacle.toml"),
            "long": armnav.long_arm(12)}


def _median(rows, method):
    times = [r.time_to_target for r in rows if r.method == method and r.reached]
    return statistics.median(times) if times else None


def measure(sc, poses: int, seed: int, methods) -> dict:
    """compare's rows of the methods (lbcs timed "limit"); and per pose, the scenario as given
    (timed "gradient", no limit): (reached with every proof check, time to target)."""
    from armnav.scenario.sampling import pose_values, random_poses, with_values
    limited = armnav.compare(sc, poses=poses, seed=seed, methods=methods, max_joint_speed=SPEED)
    gradient = []
    for q in random_poses(sc, poses, seed):
        res = armnav.simulate(with_values(sc, pose_values(q, sc)))
        gradient.append((res.status == "reached" and res.proof_ok, res.time_to_target))
    return {"limit": limited, "gradient": gradient}


def main(argv=None) -> int:
    from armnav.comparison.harness import METHODS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settings", default="paper,obstacle,long")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated (default: all)")
    args = ap.parse_args(argv)
    methods = [m for m in METHODS if m in args.methods.split(",") or m in ("lbcs", "rrt-connect")]
    table = settings()
    print(f"{args.poses} poses, seed {args.seed}, every method at {SPEED:g} rad per unit time; "
          f"median time to target / RRT-Connect's (same run), the median in brackets, then reached")
    columns = [m if m != "lbcs" else "lbcs (limit)" for m in methods] + ["lbcs (gradient)"]
    print("| setting | " + " | ".join(columns) + " | same poses |")
    print("|" + " --- |" * (len(columns) + 2))
    for name in args.settings.split(","):
        m = measure(table[name], args.poses, args.seed, methods)
        rows, grad = m["limit"].rows, m["gradient"]
        ref = _median(rows, "rrt-connect")

        def cell(value, reached):
            shown = "-" if value is None or ref is None else f"{value / ref:.3g} ({value:.3g})"
            return f"{shown}, {reached}/{args.poses}"
        cells = [cell(_median(rows, meth), sum(r.reached for r in rows if r.method == meth)) for meth in methods]
        grad_times = [t for ok, t in grad if ok]
        cells.append(cell(statistics.median(grad_times) if grad_times else None, len(grad_times)))
        same = (sorted(r.pose for r in rows if r.method == "lbcs" and r.reached)
                == [i for i, (ok, _) in enumerate(grad) if ok])
        print(f"| {name} | " + " | ".join(cells) + f" | {'yes' if same else 'NO'} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
