"""Several arms (MATH.md section 11): what a run of K arms costs against one arm's.

    PYTHONPATH=src python benchmarks/arms.py [--quick]

Every case is measured against one arm of its kind run as a one-arm ``[arm]`` file (the usual
path), in this process: the paper example for the paper's arm with its mirror image (two 6-link
arms whose workspaces overlap) and the paper's arm twice, 60 apart; a 6-link arm with one
target for 2, 3 and 4 copies side by side, 3 apart (close enough that the arm-to-arm terms
shape the run), and 2 copies 30 apart. Each time is the best of a few repeats after a warm-up
run (compiles excluded). Besides the run's ratio it prints the ratio per right-hand-side
evaluation (the run's time over its evaluations, against the same for the one arm): the
section-11 terms enter every arm's bracket, so arms close together follow other, stiffer
trajectories (more evaluations) than one arm alone, while arms far apart follow the one arm's.
"""

from __future__ import annotations

import argparse
import math
import time

import armnav
from armnav.scenario.arms import parse_arms
from armnav.scenario.parser import parse


def best(fn, repeat):
    out = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        out = min(out, time.perf_counter() - t)
    return out, res


def _paper_arm():
    d = armnav.paper_example().to_dict()
    one = dict(d["arm"], gain=d["control"]["gain"], landmarks=d["landmarks"], target=d["target"], link_radius=0.1)
    ctl = {k: v for k, v in d["control"].items() if k != "gain"}
    return one, ctl, d["simulation"]


def mirrored_pair():
    """The paper's arm and its mirror image about x = 17.5 (bases 25 apart, reaches 25.2)."""
    one, ctl, sim = _paper_arm()
    mir = lambda p: [35.0 - p[0], p[1]]   # noqa: E731
    two = dict(one, base=mir(one["base"]),
               initial_angles=[math.pi - one["initial_angles"][0]] + [-x for x in one["initial_angles"][1:]],
               landmarks=[dict(lm, center=mir(lm["center"])) for lm in one["landmarks"]],
               target=dict(one["target"], center=mir(one["target"]["center"])))
    return parse_arms({"arms": [one, two], "control": ctl, "simulation": sim})


def paper_twice(dx=60.0):
    """The paper's arm and a copy dx to its right (with its landmarks and target)."""
    one, ctl, sim = _paper_arm()
    move = lambda p: [p[0] + dx, p[1]]   # noqa: E731
    two = dict(one, base=move(one["base"]), landmarks=[dict(lm, center=move(lm["center"])) for lm in one["landmarks"]],
               target=dict(one["target"], center=move(one["target"]["center"])))
    return parse_arms({"arms": [one, two], "control": ctl, "simulation": sim})


def _row_arm(x):
    return {"base": [x, 0.0], "lengths": [0.5] * 6, "initial_angles": [1.2, 0.4, 0.3, 0.2, 0.1, 0.1],
            "link1_limit": 0.2, "joint_max": 2.6, "link_radius": 0.05, "gain": 5.0,
            "target": {"center": [x + 0.8, 2.2], "radius": 0.1, "eta": 0.1}}


ROW_CONTROL = {"xi": 0.01, "tau": 1e-4}
ROW_SIMULATION = {"t_final": 50.0}


def row(k, gap=3.0):
    """k six-link arms in a row, gap apart, each reaching up to its own target."""
    return parse_arms({"arms": [_row_arm(gap * a) for a in range(k)], "control": dict(ROW_CONTROL, arm_beta=0.01),
                       "simulation": ROW_SIMULATION})


def row_arm_alone():
    """One arm of the row as a one-arm [arm] file."""
    a = _row_arm(0.0)
    return parse({"arm": {k: a[k] for k in ("base", "lengths", "initial_angles", "link1_limit", "joint_max")},
                  "target": a["target"], "control": dict(ROW_CONTROL, gain=a["gain"]),
                  "simulation": ROW_SIMULATION})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    repeat = 3 if ap.parse_args().quick else 9
    refs = {"the paper example": armnav.paper_example(), "one arm of the row": row_arm_alone()}
    cases = [("paper arm + its mirror (2 x 6)", mirrored_pair(), "the paper example"),
             ("paper arm twice, 60 apart", paper_twice(), "the paper example"),
             ("2 six-link arms 30 apart", row(2, 30.0), "one arm of the row")]
    cases += [(f"{k} six-link arms 3 apart", row(k), "one arm of the row") for k in (2, 3, 4)]
    print(f"{'case':32s} {'status':8s} {'evals':>7s} {'run / one arm':>14s} {'per eval':>9s}   one arm (evals)")
    for name, sc, ref in cases:
        base = refs[ref]
        armnav.simulate(base)
        armnav.simulate(sc)   # compiles on the first call
        t = t1 = math.inf
        for _ in range(repeat):   # taking turns, so that both see the same load of the shared machine
            d1, r1 = best(lambda: armnav.simulate(base), 1)
            d, r = best(lambda: armnav.simulate(sc), 1)
            t, t1 = min(t, d), min(t1, d1)
        print(f"{name:32s} {r.status!s:8s} {r.nfev:7d} {t / t1:14.2f} {(t / r.nfev) / (t1 / r1.nfev):9.2f}   "
              f"{ref} ({r1.nfev})")


if __name__ == "__main__":
    main()
