"""The record of several arms' closed loop on rigid bodies (:func:`armnav.physics.loop.run_physics`
of an ``[[arms]]`` scenario): one :class:`~armnav.physics.loop.PhysicsRun` per arm on the common
control samples (its torques, speed errors, path distance from its own kinematic path, clearance
from the obstacles), and what is of the arms together: the worst outcome, the composite's domain
margin and the smallest arm-to-arm clearance d - r_a - r_b of the physical arms (MATH.md
section 11), where and when it happened.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np

from ..support.status import message as status_message
from .run_files import RunFiles

WORST = ("reached", "timeout", "stalled", "failed")   # better first


@dataclass(eq=False)
class ArmsPhysicsRun(RunFiles):
    """K arms' closed loop: ``.arms`` (one PhysicsRun each), ``.status`` (reached when every arm
    reached, else the worst arm's, the message naming it), ``.t`` the kept control samples."""

    scenario: object
    spec: object
    status: str
    message: str
    arms: list = field(repr=False)
    kinematic: object = field(repr=False)    # the ArmsResult of simulate on the same scenario
    time_to_target: float | None = None
    min_margin: float = math.inf             # the composite's domain margin (S, W, arm pairs), min over steps
    min_arm_clearance: float = math.inf      # d - r_a - r_b, min over the control steps and pairs
    arm_clearance_at: dict | None = None
    facts: dict = field(default_factory=dict)

    @classmethod
    def assemble(cls, scenario, spec, records, kin, *, min_margin, arm_gap, arm_gap_at, diverged, time_to_target,
                 facts):
        from ..run.arms_model import point_name
        where = None
        if arm_gap_at is not None:
            t, a, link, b, j = arm_gap_at
            where = {"t": float(t), "arm": a + 1, "link": link + 1, "other_arm": b + 1, "point": j,
                     "point_name": point_name(j, scenario.arms[b].arm.n), "clearance": float(arm_gap)}
        worst = max(range(len(records)), key=lambda a: WORST.index(records[a].status))
        status = records[worst].status
        if diverged is not None:
            message = status_message("physics_diverged", t=diverged)
        elif status == "reached":
            message = status_message("arms_reached", k=len(records), arms="arms")
        else:
            message = status_message("arms_worst", a=worst + 1, message=records[worst].message)
        if status == "reached" and not arm_gap > 0:   # the kinematic model keeps them apart; MuJoCo may not
            status, message = "failed", message + status_message("physics_arms_touched", clearance=arm_gap)
        return cls(scenario=scenario, spec=spec, status=status, message=message, arms=list(records), kinematic=kin,
                   time_to_target=time_to_target, min_margin=float(min_margin), min_arm_clearance=float(arm_gap),
                   arm_clearance_at=where, facts=dict(facts))

    in_arms_tables = True   # the record of an [[arms]] scenario

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def t(self) -> np.ndarray:
        return self.arms[0].t

    @property
    def switch_times(self) -> list[list[float]]:
        return [r.switch_times for r in self.arms]

    @property
    def domain_kept(self) -> bool:
        return bool(self.min_margin > 0)

    def summary(self) -> dict:
        """The composite's facts, then every arm's one-arm summary."""
        from ..support.strict_json import finite_or_none
        return finite_or_none({
            "status": self.status, "message": self.message, "n_arms": self.n_arms,
            "time_to_target": self.time_to_target, "final_time": float(self.t[-1]),
            "min_margin": self.min_margin, "domain_kept": self.domain_kept,
            "min_arm_clearance": self.min_arm_clearance, "arm_clearance_kept": bool(self.min_arm_clearance > 0),
            "arm_clearance_at": self.arm_clearance_at, "link_radii": list(self.scenario.link_radii),
            **self.facts,
            "kinematic": {"status": str(self.kinematic.status), "time_to_target": self.kinematic.time_to_target,
                          "min_arm_clearance": float(self.kinematic.min_arm_clearance)},
            "physics": self.spec.to_dict(),
            "arms": [r.summary() for r in self.arms]})

    def report(self) -> str:
        lines = [f"status:        {self.status}", f"               {self.message}"]
        for a, r in enumerate(self.arms):
            f = r.facts
            ttt = r.time_to_target
            lines += [f"arm {a + 1}:         {r.status}", f"               {r.message}",
                      f"               time to target {'never' if ttt is None else f'{ttt:.6g}'}; path within "
                      f"{f['path_distance']:.3g} of the kinematic one; max torque {f['max_torque_fraction']:.3g} of "
                      f"the limit; min joint margin {f['min_margin']:.6g}"
                      + ("" if f.get("min_clearance") is None else f"; min clearance {f['min_clearance']:.6g}")]
        where = self.arm_clearance_at
        if where is not None:
            lines.append(f"min arm-to-arm clearance: {self.min_arm_clearance:.6g} at t = {where['t']:.6g} (link "
                         f"{where['link']} of arm {where['arm']} and {where['point_name']} of arm {where['other_arm']}; "
                         f"{'kept' if self.min_arm_clearance > 0 else 'ARMS TOUCHED'}; kinematic run "
                         f"{self.kinematic.min_arm_clearance:.6g})")
        lines += [f"min margin:    {self.min_margin:.6g} ({'D kept' if self.domain_kept else 'D LEFT'}; every arm's "
                  f"joint limits, obstacles and the arm pairs)",
                  f"speed:         {self.facts['realtime_factor']:.3g} simulated seconds per wall second"]
        return "\n".join(lines)

    def to_csv(self) -> str:
        """``t``, then per arm a: ``arm<a>_mode``, ``arm<a>_x``, ``arm<a>_y`` and its joint states
        (``arm<a>_phi_i`` / ``arm<a>_l_i``), as the kinematic run's trajectory.csv of several arms."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        head = ["t"]
        for a, r in enumerate(self.arms):
            p = f"arm{a + 1}_"
            head += [p + "mode", p + "x", p + "y"] + [p + s for s in r.state_names]
        w.writerow(head)
        for k in range(len(self.t)):
            row = [repr(float(self.t[k]))]
            for r in self.arms:
                row += [int(r.mode[k]), repr(float(r.end_effector[k, 0])), repr(float(r.end_effector[k, 1]))]
                row += [repr(float(v)) for v in r.angles[k]]
            w.writerow(row)
        return buf.getvalue()
