"""Figures of a closed-loop run, drawn with :mod:`armnav.present.figures`'s own figures: the
workspace with the physical and the kinematic paths, the joint angles, and the tracking
record (torque against the limit, commanded-vs-actual joint speed)."""

from __future__ import annotations

from pathlib import Path

from ..present import figures as plotting


def workspace(run):
    fig = plotting.workspace(run)
    ax = fig.axes[0]
    several = plotting.several(run)
    for a, r in enumerate(run.arms if several else [run]):   # each arm's kinematic path beside its physical one
        k = r.kinematic.end_effector
        ax.plot(k[:, 0], k[:, 1], color=plotting.arm_colour(a) if several else "tab:orange", lw=1.0, ls="--",
                label=f"arm {a + 1} kinematic path (simulate)" if several else "kinematic path (simulate)")
    for line in ax.lines:
        label = line.get_label()
        if label.endswith("end-effector path"):
            line.set_label(label.replace("end-effector path", "physical path (MuJoCo)"))
    if several:
        worst = max(r.facts["path_distance"] for r in run.arms)
        plotting.fit_title(ax, f"{run.status}: {run.n_arms} arms on rigid bodies, paths within {worst:.3g} of the "
                               f"kinematic ones; min arm-to-arm clearance {run.min_arm_clearance:.3g}")
    else:
        plotting.fit_title(ax, f"{run.status} on the rigid-body arm: path within {run.facts['path_distance']:.3g} "
                               f"of the kinematic one")
    plotting.legend_outside(ax)
    return fig


def tracking(run):
    """Torque against the limit and commanded-vs-actual joint speed; of several arms, one line
    per arm in its colour."""
    plt = plotting._plt()
    several = plotting.several(run)
    records = run.arms if several else [run]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, layout="constrained")
    for a, r in enumerate(records):
        kw = {"color": plotting.arm_colour(a), "label": f"arm {a + 1}"} if several else {"color": "tab:red"}
        a1.plot(r.t, r.torque, lw=1.0, **kw)
        kw = {"color": plotting.arm_colour(a), "label": f"arm {a + 1}"} if several else {"color": "tab:purple"}
        a2.plot(r.t, r.speed_error, lw=1.0, **kw)
    a1.axhline(1.0, color="k", lw=0.8, ls="--")
    a1.set_ylabel("max_i |torque_i| / limit_i")
    force = " (a slide's force)" if any(r.scenario.arm.prismatic for r in records) else ""
    peak = max(r.facts["max_torque_fraction"] for r in records)
    plotting.fit_title(a1, f"Motor torque{force} against its limit (peak {peak:.3g})")
    from ..scenario.physics_table import speed_unit
    unit = speed_unit(records[0].scenario) if not force else speed_unit(next(r.scenario for r in records
                                                                             if r.scenario.arm.prismatic))
    a2.set_ylabel(f"max_i |target_i - speed_i| ({unit})")
    err = max(r.facts["max_speed_error"] for r in records)
    plotting.fit_title(a2, f"Commanded minus actual joint speed (peak {err:.3g} {unit})")
    for ax in (a1, a2):
        for r in records:
            for s in r.switch_times:
                ax.axvline(s, color="0.5", ls=":", lw=0.8)
        ax.grid(alpha=0.3)
        if several:
            ax.legend(loc="upper right", fontsize=8)
    plotting._time_axis(a2, float(run.t[-1]))
    return fig


def save_all(run, out_dir) -> list[Path]:
    """workspace.png, angles.png and tracking.png in ``out_dir``."""
    out = Path(out_dir)
    return [plotting.save_figure(workspace(run), out / "workspace.png"),
            plotting.save_figure(plotting.angles(run), out / "angles.png"),
            plotting.save_figure(tracking(run), out / "tracking.png")]
