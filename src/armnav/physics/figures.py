"""Figures of a closed-loop run, drawn with :mod:`armnav.present.figures`'s own figures: the
workspace with the physical and the kinematic paths, the joint angles, and the tracking
record (torque against the limit, commanded-vs-actual joint speed)."""

from __future__ import annotations

from pathlib import Path

from ..present import figures as plotting


def workspace(run):
    fig = plotting.workspace(run)
    ax = fig.axes[0]
    k = run.kinematic.end_effector
    ax.plot(k[:, 0], k[:, 1], color="tab:orange", lw=1.0, ls="--", label="kinematic path (simulate)")
    for line in ax.lines:
        if line.get_label() == "end-effector path":
            line.set_label("physical path (MuJoCo)")
    f = run.facts
    plotting.fit_title(ax, f"{run.status} on the rigid-body arm: path within {f['path_distance']:.3g} of the "
                           f"kinematic one")
    plotting.legend_outside(ax)
    return fig


def tracking(run):
    plt = plotting._plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, layout="constrained")
    a1.plot(run.t, run.torque, color="tab:red", lw=1.0)
    a1.axhline(1.0, color="k", lw=0.8, ls="--")
    a1.set_ylabel("max_i |torque_i| / limit_i")
    force = " (a slide's force)" if run.scenario.arm.prismatic else ""
    plotting.fit_title(a1, f"Motor torque{force} against its limit (peak {run.facts['max_torque_fraction']:.3g})")
    a2.plot(run.t, run.speed_error, color="tab:purple", lw=1.0)
    from ..scenario.physics_table import speed_unit
    unit = speed_unit(run.scenario)
    a2.set_ylabel(f"max_i |target_i - speed_i| ({unit})")
    plotting.fit_title(a2, f"Commanded minus actual joint speed (peak {run.facts['max_speed_error']:.3g} {unit})")
    for ax in (a1, a2):
        for s in run.switch_times:
            ax.axvline(s, color="0.5", ls=":", lw=0.8)
        ax.grid(alpha=0.3)
    plotting._time_axis(a2, float(run.t[-1]))
    return fig


def save_all(run, out_dir) -> list[Path]:
    """workspace.png, angles.png and tracking.png in ``out_dir``."""
    out = Path(out_dir)
    return [plotting.save_figure(workspace(run), out / "workspace.png"),
            plotting.save_figure(plotting.angles(run), out / "angles.png"),
            plotting.save_figure(tracking(run), out / "tracking.png")]
