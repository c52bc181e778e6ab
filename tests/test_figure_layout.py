"""Every figure armnav writes, at its default size: no text outside the figure (a clipped title,
label or tick) and no legend over data (a line's or a scatter's points, a disk or the arm)."""

import numpy as np
import pytest

import armnav
from armnav.present import figures as plotting
from armnav.scenario.schema import Control, Obstacle

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def _dense(xy, step=2.0):
    """A polyline in display coordinates with points at most ``step`` pixels apart."""
    if len(xy) < 2:
        return xy
    seg = np.diff(xy, axis=0)
    k = np.clip(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step), 1, 2000)
    k = np.where(np.isfinite(k), k, 1).astype(int)
    parts = [xy[i] + np.linspace(0, 1, k[i], endpoint=False)[:, None] * seg[i] for i in range(len(seg))]
    return np.concatenate(parts + [xy[-1:]])


def _data_points(ax):
    """The display coordinates of what ax shows as data (not axhline/axvline's blended lines):
    lines (their segments too, not only their vertices), scatter points and patches."""
    pts = []
    for line in ax.lines:
        if line.get_visible() and line.get_transform() is ax.transData and len(line.get_xydata()):
            xy = ax.transData.transform(line.get_xydata())
            pts.append(_dense(xy) if line.get_linestyle() not in ("None", "none", "", " ") else xy)
    for coll in ax.collections:
        off = coll.get_offsets()
        if coll.get_visible() and len(off):
            pts.append(coll.get_offset_transform().transform(off))
    for patch in ax.patches:
        if patch.get_visible():
            pts.append(_dense(patch.get_transform().transform(patch.get_path().vertices)))
    if not pts:
        return np.zeros((0, 2))
    pts = np.concatenate(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    box = ax.bbox   # what the axes clips away is not drawn
    keep = (pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1) & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1)
    return pts[keep]


def layout_problems(fig) -> list[str]:
    from matplotlib.text import Text
    fig.draw_without_rendering()   # the layout engine and every position, without rasterizing
    renderer = fig.canvas.get_renderer()
    fb = fig.bbox
    out = []

    def outside(bb):
        return bb.x0 < fb.x0 - 0.5 or bb.y0 < fb.y0 - 0.5 or bb.x1 > fb.x1 + 0.5 or bb.y1 > fb.y1 + 0.5

    texts = list(fig.texts)
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison:
            continue
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            texts += [t.label1 for t in axis.get_major_ticks() if lo <= t.get_loc() <= hi]
        legend = ax.get_legend()
        if legend is not None:
            texts += legend.get_texts()
            box = legend.get_window_extent(renderer)
            pts = _data_points(ax)
            inside = ((pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0) & (pts[:, 1] < box.y1))
            if inside.any():
                out.append(f"the legend of {ax.get_title()!r} covers {int(inside.sum())} data points")
        if outside(ax.get_tightbbox(renderer)):
            out.append(f"the axes {ax.get_title()!r} reach outside the figure")
    for t in texts:
        if isinstance(t, Text) and t.get_visible() and t.get_text().strip():
            if t.axes is not None and t in t.axes.texts and not t.get_window_extent(renderer).overlaps(fb):
                continue   # an annotation whose point is off the axes is not drawn
            if outside(t.get_window_extent(renderer)):
                out.append(f"text {t.get_text()!r} is cut off at the figure's edge")
    return out


def _check(fig):
    problems = layout_problems(fig)
    matplotlib.pyplot.close(fig)
    assert not problems, problems


def _run(sc):
    return armnav.simulate(sc)


@pytest.fixture(scope="module")
def runs(paper):
    obstacles = (Obstacle(center=(14.0, 14.0), radius=1.0), Obstacle(center=(20.0, 20.0), radius=0.6, safety=0.3))
    return {
        "paper": _run(paper),
        "landmark attractor": _run(paper.replace(control=Control(xi=0.001, gain=0.05, tau=1e-5,
                                                                 attractor="landmark"))),
        "paper rule": _run(paper.replace(control=Control(xi=0.001, gain=0.05, tau=1e-5, switching="paper"))),
        "obstacles": _run(paper.replace(obstacles=obstacles)),
    }


@pytest.mark.parametrize("name", ["paper", "landmark attractor", "paper rule", "obstacles"])
@pytest.mark.parametrize("figure", ["workspace", "angles", "lyapunov"])
def test_run_figures_fit_and_legends_hide_nothing(runs, name, figure):
    _check(getattr(plotting, figure)(runs[name]))


def test_the_check_can_fail():
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.set_title("a title much too long for a figure three inches wide, cut off at both ends")
    ax.plot([0, 1], [0, 1], label="the line")
    ax.legend(loc="center")
    problems = layout_problems(fig)
    plt.close(fig)
    assert any("cut off" in p for p in problems) and any("covers" in p for p in problems)


@pytest.mark.slow
def test_plan_figures_fit(paper):
    from armnav.scenario import sampling
    pose = sampling.random_poses(paper, 2, 7, 0.03)[1]   # tests/test_plan.py's `failing` pose
    p = armnav.plan(sampling.with_values(paper, sampling.pose_values(pose)), attractor="target",
                    budget_s=600.0, max_trials=150)
    assert any(lm.auto for lm in p.scenario.landmarks)   # the long title: "... automatic landmarks (a1..)"
    for figure in ("workspace", "angles", "lyapunov"):
        _check(getattr(plotting, figure)(p.result))


def test_gallery_side_by_side_workspaces_fit(runs):
    """The gallery's attractor.png / planning.png layout: two workspaces side by side."""
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, name in zip(axes, ("paper", "landmark attractor")):
        runs[name].plot_workspace(ax=ax)
        ax.set_title(f"{name}: time to target {runs[name].time_to_target:.3g}")
    fig.tight_layout()
    _check(fig)


@pytest.mark.slow
def test_sweep_figures_fit():
    import matplotlib.pyplot as plt
    from armnav.studies.sweep import Outcome
    rng = np.random.default_rng(0)
    cols = ["initial_angles[0]", "gain"]
    values = [{"initial_angles[0]": float(a), "gain": float(g)} for a, g in rng.uniform(0, 1, (60, 2))]
    statuses = ["reached", "stalled", "timeout", "failed"]
    outcomes = [Outcome(statuses[i % 4], 1.0 if i % 4 == 0 else None, 0.1, 0, 10) for i in range(60)]
    for fig in (plotting.success_figure(plt, cols, values, outcomes),
                plotting.basin_figure(plt, cols, values, outcomes, {"initial_angles[0]": 0.5, "gain": 0.5}),
                plotting.success_figure(plt, cols[:1], values, outcomes)):
        _check(fig)


@pytest.mark.slow
def test_physics_figures_fit():
    pytest.importorskip("mujoco")
    from armnav.physics import figures, run_physics
    from armnav.scenario.physics_table import PhysicsSpec
    from pathlib import Path
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / "physics.toml")
    run = run_physics(sc, PhysicsSpec.from_file(Path(__file__).parents[1] / "examples" / "physics.toml"), t_final=6.0)
    for draw in (figures.workspace, figures.tracking):
        _check(draw(run))
    _check(plotting.angles(run))


def test_the_angles_show_the_files_angle_limits_and_the_paper_figure_none():
    paper = armnav.simulate(armnav.paper_example(), t_final=5.0)
    fig = plotting.angles(paper)
    flat = lambda ax: [ln for ln in ax.lines if len(set(ln.get_ydata())) == 1 and len(ln.get_ydata()) == 2]  # noqa: E731
    assert flat(fig.axes[0]) == []   # Fig. 4 as the paper draws it
    d = armnav.paper_example().to_dict()
    d["arm"].pop("link1_limit"), d["arm"].pop("joint_max")
    from armnav.scenario.schema import joint_box
    box = joint_box(armnav.paper_example().arm)   # widened unevenly: a start inside, every value its own
    d["arm"]["angle_limits"] = [[float(lo) - 0.05 * (i + 1), float(hi) + 0.02 * (i + 1)] for i, (lo, hi) in enumerate(box)]
    run = armnav.simulate(armnav.from_dict(d), t_final=5.0)
    fig = plotting.angles(run)
    ys = sorted(float(ln.get_ydata()[0]) for ln in flat(fig.axes[0]))
    assert ys == pytest.approx(sorted(v for pair in d["arm"]["angle_limits"] for v in pair), abs=1e-12)
    _check(fig)
