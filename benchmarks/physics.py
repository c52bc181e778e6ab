"""armnav benchmarks for the online Controller and the MuJoCo closed loop (issue #12).

    PYTHONPATH=src python benchmarks/physics.py [--quick]

Prints one table; each time is the best of a few repeats, and each ratio is against a
reference measured in the same run (the machine is shared; absolute times drift).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

import armnav
from armnav.run.controller import Controller
from armnav.scenario.families import long_arm


def limited(sc, vmax=1.0):
    return sc.replace(control=replace(sc.control, max_joint_speed=vmax))


def per_call(ctl, phi, calls, repeat=5):
    best = np.inf
    ctl.command(phi)
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(calls):
            ctl.command(phi)
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def mujoco_alone(sc, seconds):
    """Wall time of the same MuJoCo steps with fixed servo targets: the floor of the loop."""
    import mujoco
    from armnav.physics.mjcf import mjcf
    from armnav.scenario.physics_table import PhysicsSpec
    spec = PhysicsSpec()
    m = mujoco.MjModel.from_xml_string(mjcf(sc, spec))
    d = mujoco.MjData(m)
    d.qpos[:] = sc.arm.initial_angles
    steps = int(seconds * spec.control_rate)
    sub = spec.substeps()
    t = time.perf_counter()
    for _ in range(steps):
        d.ctrl[:] = 0.0
        for _ in range(sub):
            mujoco.mj_step(m, d)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    from armnav.physics.loop import run_physics
    rows = []
    calls = 2000 if args.quick else 20000
    for n in (6, 100):
        sc = limited(armnav.paper_example() if n == 6 else long_arm(n))
        phi = np.array(sc.arm.initial_angles)
        fast = per_call(Controller(sc, compiled=True), phi, calls)
        slow = per_call(Controller(sc, compiled=False), phi, max(200, calls // 20))
        rows.append((f"n={n}: Controller.command, compiled", fast * 1e6, "us", "", ""))
        rows.append((f"n={n}:   NumPy model (dynamics.py)", slow * 1e6, "us", "compiled", f"{slow / fast:.0f}x slower"))
    for n, seconds in ((6, 10.0 if args.quick else 40.0), (100, 1.0 if args.quick else 3.0)):
        sc = limited(armnav.paper_example() if n == 6 else long_arm(n))
        run_physics(sc, t_final=0.05)   # warm-up: numba caches, MuJoCo
        t = time.perf_counter()
        run = run_physics(sc, t_final=seconds)
        wall = time.perf_counter() - t
        loop = run.facts["wall_time"]
        floor = mujoco_alone(sc, seconds)
        rows.append((f"n={n}: closed loop, {seconds:g} s at 1 kHz ({run.status})", seconds / loop, "sim s/s",
                     "MuJoCo steps alone", f"{loop / floor:.2f}x their time"))
        rows.append((f"n={n}:   with the kinematic reference and summary", seconds / wall, "sim s/s", "", ""))
    print(f"{'figure':58s} {'value':>9s} {'unit':8s} {'compared with':22s} ratio")
    print("-" * 112)
    for name, value, unit, ref, ratio in rows:
        print(f"{name:58s} {value:9.3g} {unit:8s} {ref:22s} {ratio}")


if __name__ == "__main__":
    main()
