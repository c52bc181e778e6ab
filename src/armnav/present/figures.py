"""Figures like the paper's (Figs. 2-4), plus the Lyapunov and margin record of a run.

matplotlib is imported here only, and only when a figure is asked for. Every function
returns the figure; ``save_all`` writes the three PNGs of ``armnav run`` atomically.

Start-up matters here (the figures were half of a warm ``armnav run``, issue #16): figures
that are only written (``save_all``) are bare ``Figure`` objects, never pyplot's (no pyplot
import, no backend to resolve), and a PNG is drawn once, by the Agg canvas itself
(``savefig`` draws a figure with a layout engine twice: once to lay it out, once to print).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import numpy as np

from ..support.files import atomic_path
from ..scenario.schema import landmark_label
from ..support.text import count

PNG_DPI = 120
PNG_COMPRESSION = 1    # zlib level: 3-4x faster to encode than PIL's 6, files ~15% larger
_bare = ContextVar("armnav_bare_figures", default=False)   # inside written_only(): no pyplot


def _plt():
    import matplotlib
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg") and not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


@contextmanager
def written_only():
    """Within it, the figure functions make bare ``matplotlib.figure.Figure`` objects (not
    pyplot's): for figures that are only written to files, never shown."""
    token = _bare.set(True)
    try:
        yield
    finally:
        _bare.reset(token)


def subplots(*args, figsize=None, layout=None, **kw):
    """``plt.subplots``, or, within :func:`written_only`, the same axes on a bare Figure."""
    if not _bare.get():
        return _plt().subplots(*args, figsize=figsize, layout=layout, **kw)
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*args, **kw)


def fit_title(ax, text: str, **kw):
    """``ax.set_title`` with the text wrapped to the axes' width, so that a long title (the
    attractor, automatic landmarks, ...) is never cut off at the figure's edge."""
    import textwrap
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties
    size = FontProperties(size=kw.get("fontsize", rcParams["axes.titlesize"])).get_size_in_points()
    width = ax.get_position(original=True).width * ax.figure.get_figwidth() * 72   # points, before the layout
    chars = max(16, int(width / (0.6 * size)))   # DejaVu Sans averages ~0.55 em per character
    return ax.set_title("\n".join(textwrap.wrap(text, chars)) or text, **kw)


def fit_suptitle(fig, text: str, **kw):
    """``fig.suptitle`` wrapped to the figure's width."""
    import textwrap
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties
    size = FontProperties(size=kw.get("fontsize", rcParams["figure.titlesize"])).get_size_in_points()
    chars = max(16, int(0.95 * fig.get_figwidth() * 72 / (0.6 * size)))
    return fig.suptitle("\n".join(textwrap.wrap(text, chars)) or text, **kw)


def legend_outside(ax, **kw):
    """The legend beside the axes (right, top-aligned): it can hide no data, and the layout
    (constrained or tight) makes room for it; ``loc="best"`` both covered data and cost most
    of a figure's drawing time on long runs."""
    kw.setdefault("fontsize", 8)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def _plain_ticks(axis):
    """A log or symlog axis with plain tick labels ("0", "10", "1e-05") at most ~8 decades
    apart and no minor ticks: L_p spans up to 20 decades, and matplotlib's default (a mathtext
    label per decade, nine minor ticks in each) was most of a figure's drawing time."""
    from matplotlib import ticker
    if axis.get_scale() == "log":
        axis.set_major_locator(ticker.LogLocator(numticks=8))
    axis.set_major_formatter(ticker.FuncFormatter(lambda v, pos: f"{v:g}"))
    axis.set_minor_locator(ticker.NullLocator())


def _has_display() -> bool:
    import os
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _time_axis(ax, t_end: float):
    """Long runs are fast at the start and slow at the end: stretch the start."""
    if t_end > 20:
        ax.set_xscale("symlog", linthresh=1.0, linscale=1.0)
        _plain_ticks(ax.xaxis)
        ax.set_xlabel("t (linear to 1, logarithmic after)")
    else:
        ax.set_xlabel("t")
    if t_end > 0:  # a run that failed at t = 0 has a single instant
        ax.set_xlim(0, t_end)


def snapshot_indices(result, count: int = 6) -> list[int]:
    """Samples at which to draw the arm: the start, each switch, and spread-out times to the end."""
    t = result.t
    switches = [s for r in result.arms for s in r.switch_times]   # every arm's (one arm: its own)
    wanted = [0.0, *switches, t[-1]]
    if t[-1] > 0:
        wanted += list(np.geomspace(max(t[-1] * 1e-3, t[1] if len(t) > 1 else 1e-3), t[-1], count))
    idx = sorted({int(np.argmin(np.abs(t - w))) for w in wanted})
    if len(idx) > count + len(switches) + 2:
        idx = idx[:: max(1, len(idx) // (count + 2))] + [len(t) - 1]
    return sorted(set(idx))


def draw_scene(ax, scenario, *, label=True, colour=None, prefix="", obstacles=True, moving=True):
    """Landmarks (the user's numbered LM1.., automatic ones from `armnav plan` a1.., orange and
    dashed), the target and, when a scenario has them (and ``obstacles``), obstacles (a moving
    one where it is at t = 0, unless ``moving`` is False: an animation draws it frame by frame).

    ``colour``: one colour for this arm's landmarks and target (several arms, each in its own;
    by default landmarks blue, the target red); ``prefix`` goes before every label ("arm 2 ")."""
    from matplotlib.patches import Circle
    lm_colour = colour or "tab:blue"
    tg_colour = colour or "tab:red"
    for p, lm in enumerate(scenario.landmarks, start=1):
        name = prefix + landmark_label(scenario, p)
        if lm.auto:   # added by `armnav plan`: orange, dashed, numbered a1, a2, ..
            ax.add_patch(Circle(lm.center, lm.radius, facecolor="tab:orange", alpha=0.3, lw=0))
            ax.add_patch(Circle(lm.center, lm.radius, fill=False, color="tab:orange", ls="--", lw=1.0))
            ax.plot(*lm.center, "d", color="tab:orange", ms=4)
            if label:
                ax.annotate(name, lm.center, xytext=(6, -12), textcoords="offset points", color="tab:orange")
            continue
        ax.add_patch(Circle(lm.center, lm.radius, color=lm_colour, alpha=0.35 if colour is None else 0.25, lw=0))
        ax.plot(*lm.center, "+", color=lm_colour)
        if label:
            ax.annotate(name, lm.center, xytext=(6, 6), textcoords="offset points", color=lm_colour)
    tg = scenario.target
    ax.add_patch(Circle(tg.center, tg.radius, color=tg_colour, alpha=0.35 if colour is None else 0.25, lw=0))
    if colour is not None:   # several arms: the target told from the landmarks by its outline
        ax.add_patch(Circle(tg.center, tg.radius, fill=False, color=tg_colour, lw=1.2))
    ax.plot(*tg.center, "x", color=tg_colour)
    if label:
        ax.annotate(prefix + "target", tg.center, xytext=(6, 6), textcoords="offset points", color=tg_colour)
    if obstacles:
        draw_obstacles(ax, getattr(scenario, "obstacles", ()), label=label, moving=moving)
        draw_world(ax, scenario, label=label)


OBSTACLE_GREY = "0.3"
MAX_LABELLED = 12   # polygons (walls) labelled P1.. (W1..) up to this many: the horn has 2(n - 1) walls


def rounded_outline(vertices, r: float, arc: int = 12) -> np.ndarray:
    """The outline of a convex polygon (V >= 3 vertices, either orientation) or a segment
    (V = 2) grown by ``r`` >= 0: the Minkowski sum with a disk of radius r, every edge moved out
    by r along its outward normal and an arc of radius r round every vertex (the set a safety
    distance or a link radius keeps clear, MATH.md section 12). Counter-clockwise, (V (arc + 1), 2);
    the vertices themselves (counter-clockwise) when r = 0, a circle for a segment of length 0."""
    v = np.asarray(vertices, float)
    if len(v) >= 3:
        from ..terms.polygons import convex_ccw
        v = convex_ccw(v)
    if r <= 0:
        return v.copy()
    d = np.roll(v, -1, axis=0) - v                 # edge j: V_j -> V_(j+1)
    if len(v) == 2 and not np.any(d):               # a point: its disk
        a = np.linspace(0.0, 2 * np.pi, 2 * arc + 2)[:-1]
        return v[0] + r * np.c_[np.cos(a), np.sin(a)]
    normal = np.arctan2(-d[:, 0], d[:, 1])         # the outward normal (d_y, -d_x) of a counter-clockwise edge
    start = np.roll(normal, 1)                      # at V_j the arc turns from edge j-1's normal to edge j's
    turn = np.mod(normal - start, 2 * np.pi)        # (0, pi) at a convex vertex, pi at a segment's end
    s = np.linspace(0.0, 1.0, arc + 1)
    a = start[:, None] + turn[:, None] * s[None, :]             # (V, arc + 1)
    return (v[:, None, :] + r * np.stack([np.cos(a), np.sin(a)], axis=-1)).reshape(-1, 2)


def capsules_path(points, r: float):
    """The links of one pose ((n+1, 2) joint positions) as matplotlib Path of n closed
    capsules of radius r (each link grown by r); every capsule counter-clockwise, so a fill
    (non-zero winding) covers their union once, overlaps at the joints included."""
    from matplotlib.path import Path
    parts, codes = [], []
    for a, b in zip(points[:-1], points[1:]):
        ring = rounded_outline(np.array([a, b]), r, arc=8)
        parts.append(np.vstack([ring, ring[:1]]))
        codes += [Path.MOVETO] + [Path.LINETO] * (len(ring) - 1) + [Path.CLOSEPOLY]
    return Path(np.concatenate(parts), codes)


def draw_body(ax, points, r: float, colour="k", **kw):
    """The links' thickness (an arm's ``link_radius`` r > 0) at one pose: their capsules, filled
    faintly; None when r = 0 (a link is its segment)."""
    if not r > 0:
        return None
    from matplotlib.patches import PathPatch
    style = {"facecolor": colour, "alpha": 0.18, "lw": 0}
    style.update(kw)
    return ax.add_patch(PathPatch(capsules_path(np.asarray(points, float), r), **style))


def draw_world(ax, scenario, *, label=True):
    """What every arm shares beyond the disks (MATH.md section 12): the workspace box (a black
    outline), convex polygons P1.. (filled grey, as the disks) and walls W1.. (thick grey
    segments), each with a dashed outline at its safety distance when it has one."""
    from matplotlib.patches import Polygon as PolygonPatch, Rectangle
    box = scenario.workspace
    if box is not None:
        (x0, x1), (y0, y1) = box.bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=1.4, label="workspace box"))
    polygons, walls = scenario.polygons, scenario.walls
    for k, pg in enumerate(polygons):
        v = np.asarray(pg.vertices, float)
        ax.add_patch(PolygonPatch(v, closed=True, color=OBSTACLE_GREY, alpha=0.6, lw=0))
        if pg.safety > 0:
            ax.add_patch(PolygonPatch(rounded_outline(v, pg.safety), closed=True, fill=False, color=OBSTACLE_GREY,
                                      ls="--", lw=0.8))
        if label and len(polygons) <= MAX_LABELLED:
            ax.annotate(f"P{k + 1}", v.mean(axis=0), ha="center", va="center", fontsize=7, color="0.1")
    for k, wall in enumerate(walls):
        s = np.asarray(wall.segment, float)
        ax.plot(s[:, 0], s[:, 1], color=OBSTACLE_GREY, lw=2.5, solid_capstyle="round")
        if wall.safety > 0:
            ax.add_patch(PolygonPatch(rounded_outline(s, wall.safety), closed=True, fill=False, color=OBSTACLE_GREY,
                                      ls="--", lw=0.8))
        if label and len(walls) <= MAX_LABELLED:
            ax.annotate(f"W{k + 1}", s.mean(axis=0), xytext=(4, 4), textcoords="offset points", fontsize=7,
                        color=OBSTACLE_GREY)


def draw_obstacles(ax, obstacles, *, label=True, moving=True):
    """The obstacles (shared by every arm), O1.. grey; the moving ones only if ``moving``."""
    from matplotlib.patches import Circle
    for k, ob in enumerate(obstacles):
        if getattr(ob, "moving", False) and not moving:
            continue
        ax.add_patch(Circle(ob.center, ob.radius, color=OBSTACLE_GREY, alpha=0.6, lw=0))
        if getattr(ob, "safety", 0.0) > 0:
            ax.add_patch(Circle(ob.center, ob.radius + ob.safety, fill=False, color=OBSTACLE_GREY, ls="--", lw=0.8))
        if label:
            ax.annotate(f"O{k + 1}", ob.center, xytext=(6, -12), textcoords="offset points", color=OBSTACLE_GREY)


def draw_obstacle_paths(ax, scenario, t_end: float, times=()) -> None:
    """Each moving obstacle's centre over [0, t_end] (dotted) and, faded, its disk at the given
    times (MATH.md section 11). Neither widens the axes: a fast obstacle's path may run far
    out of the arm's workspace."""
    from matplotlib.patches import Circle

    from ..core.clearance import track
    obs = getattr(scenario, "obstacles", ())
    moving = [k for k, ob in enumerate(obs) if ob.moving]
    if not moving:
        return
    knots = [p[0] for k in moving if obs[k].path is not None for p in obs[k].path if p[0] <= t_end]
    ts = np.union1d(np.linspace(0.0, t_end, 400), knots)
    c = track(obs, ts)
    at = track(obs, list(times)) if len(times) else None
    for j, k in enumerate(moving):
        ax.plot(c[:, k, 0], c[:, k, 1], ls=":", color="0.3", lw=1.0, scalex=False, scaley=False,
                label="moving obstacle's path" if j == 0 else None)
        drawn = obs[k].center
        for i, t in enumerate(times):
            if t <= 0.0 or np.hypot(*(at[i, k] - drawn)) < 0.5 * obs[k].radius:   # not moved since
                continue
            drawn = at[i, k]
            ax.add_artist(Circle(at[i, k], obs[k].radius, color="0.3", alpha=0.12, lw=0))
            ax.annotate(f"{t:.3g}", at[i, k], fontsize=6, color="0.45", ha="center", va="center",
                        annotation_clip=True)


def draw_arm(ax, points, **kw):
    """The links as a polyline with joints as dots; points (n+1, 2)."""
    style = {"color": "k", "lw": 1.5, "marker": "o", "ms": 3}
    style.update(kw)
    return ax.plot(points[:, 0], points[:, 1], **style)


ARM_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def arm_colour(a: int) -> str:
    """Arm a's colour (0-based) in every figure of several arms: its landmarks, target, path, links."""
    return ARM_COLOURS[a % len(ARM_COLOURS)]


def several(result) -> bool:
    """Whether ``result`` is drawn as a run of several arms (an ``[[arms]]`` scenario's, K = 1 included)."""
    return result.in_arms_tables


def _figure(ax, size):
    if ax is None:
        return subplots(figsize=size, layout="constrained")
    return ax.figure, ax


def draw_track(ax, result, idx, shades, labels, *, path_colour="tab:green", path_label="end-effector path",
               base_colour="k", ip="IP"):
    """One arm's run on ``ax``: its base, its end-effector path, the arm at the samples ``idx``
    (in ``shades``, with ``labels``) and the initial point."""
    ax.plot(*result.scenario.arm.base, "s", color=base_colour, ms=8)
    ax.plot(result.end_effector[:, 0], result.end_effector[:, 1], color=path_colour, lw=1.2, label=path_label)
    r = result.scenario.arm.link_radius
    for shade, label, i in zip(shades, labels, idx):
        draw_body(ax, result.joint_positions(i), r, shade)
        draw_arm(ax, result.joint_positions(i), color=shade, alpha=0.85, label=label)
    ax.plot(*result.end_effector[0], "o", color=path_colour, ms=6)
    ax.annotate(ip, result.end_effector[0], xytext=(6, -12), textcoords="offset points")


def workspace(result, ax=None, snapshots: int = 6):
    """Landmarks, target, end-effector path and the arm at several instants (Figs. 2-3); of
    several arms, every arm in its own colour with its own landmarks and target, obstacles shared."""
    from matplotlib import colormaps
    fig, ax = _figure(ax, (8.6, 7))
    if several(result):
        _workspace_arms(result, ax, snapshots)
    else:
        sc = result.scenario
        draw_scene(ax, sc)
        idx = snapshot_indices(result, snapshots)
        draw_obstacle_paths(ax, sc, float(result.t[-1]), [float(result.t[i]) for i in idx])
        cmap = colormaps["viridis"]
        shades = [cmap(j / max(1, len(idx) - 1)) for j in range(len(idx))]
        draw_track(ax, result, idx, shades, [f"t = {result.t[i]:.3g}" for i in idx])
        n_auto = sum(1 for lm in sc.landmarks if getattr(lm, "auto", False))
        extra = f", {count(n_auto, 'automatic landmark')} (a1..)" if n_auto else ""
        fit_title(ax, f"{result.status}: {sc.arm.n}-link arm, rule {sc.control.switching!r}, "
                      f"attractor {sc.control.attractor!r}{extra}")
    # several arms: the limits widen to fill the box (the box shrinking to the data's aspect after
    # the layout could push the tick labels off the figure's edge)
    ax.set_aspect("equal", adjustable="datalim" if several(result) else "box")
    ax.set_xlabel("z1")
    ax.set_ylabel("z2")
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return fig


def _lighter(colour, weight: float):
    """``colour`` mixed with white: weight 1 is the colour itself, 0 white."""
    from matplotlib.colors import to_rgb
    return tuple(weight * c + (1.0 - weight) for c in to_rgb(colour))


def _workspace_arms(result, ax, snapshots):
    """Every arm at the same instants (the start, every arm's switches, spread to the end),
    lighter earlier, in its own colour."""
    sc = result.scenario
    draw_obstacles(ax, sc.obstacles)
    draw_world(ax, sc)
    idx = snapshot_indices(result, snapshots)
    draw_obstacle_paths(ax, sc, float(result.t[-1]), [float(result.t[i]) for i in idx])
    for a, r in enumerate(result.arms):
        c = arm_colour(a)
        draw_scene(ax, r.scenario, colour=c, prefix=f"arm {a + 1} ", obstacles=False)
        shades = [_lighter(c, 0.3 + 0.7 * j / max(1, len(idx) - 1)) for j in range(len(idx))]
        labels = ["_nolegend_"] * (len(idx) - 1) + [f"arm {a + 1} at t = {result.t[idx[-1]]:.3g} (lighter: earlier)"]
        draw_track(ax, r, idx, shades, labels, path_colour=c, path_label=f"arm {a + 1} end-effector path",
                   base_colour=c, ip=f"IP{a + 1}")
    links = "/".join(str(r.scenario.arm.n) for r in result.arms)
    gap = result.min_arm_clearance
    fit_title(ax, f"{result.status}: {result.n_arms} arms ({links} links), rule {sc.control.switching!r}, "
                  f"attractor {sc.control.attractor!r}; min arm-to-arm clearance {gap:.3g}")


def angles(result, ax=None, title: str | None = None):
    """Joint angles phi_i over time (Fig. 4), switches marked; a prismatic joint's length l_i
    beside them, on its own axis (right). Of several arms, one panel per arm."""
    if several(result):
        if ax is not None:
            raise ValueError("the angles of several arms take one panel each: call it without `ax`")
        k = result.n_arms
        fig, axes = subplots(k, 1, figsize=(8, 1.5 + 3.0 * k), sharex=True, layout="constrained", squeeze=False)
        for a, (r, axa) in enumerate(zip(result.arms, axes[:, 0])):
            angles(r, ax=axa, title=f"arm {a + 1}: " + _angles_title(r).lower())
        return fig
    fig, ax = _figure(ax, (8, 4.5))
    names = getattr(result, "state_names", None) or [f"phi_{i + 1}" for i in range(result.n_links)]
    pr = [i for i, name in enumerate(names) if name.startswith("l_")]
    ax_l = ax.twinx() if pr else None   # a prismatic joint's length, on its own axis
    n = result.n_links
    for i in range(n):   # a long arm: a legend of its first and last links only
        (ax_l if i in pr else ax).plot(result.t, result.angles[:, i], lw=1.2, ls="--" if i in pr else "-",
                                        color=f"C{i % 10}",
                                        label=names[i] if n <= 12 or i in (0, n - 1) else "_nolegend_")
    if ax_l is not None:
        ax_l.set_ylabel("length")
        ax_l.legend(loc="upper right", fontsize=8)
    _angle_limits(ax, result.scenario.arm, [i for i in range(n) if i not in pr])
    for s in result.switch_times:
        ax.axvline(s, color="0.5", ls=":", lw=0.8)
    _time_axis(ax, float(result.t[-1]))
    ax.set_ylabel("angle (rad)")
    ax.set_title(title or _angles_title(result))
    legend_outside(ax)
    ax.grid(alpha=0.3)
    return fig


def _angle_limits(ax, arm, revolute):
    """The ranges the joint-limit barrier keeps (MATH.md section 12), where the file gives them
    (``angle_limits``; the paper's own form stays off its Fig. 4): dotted, in each joint's colour,
    or grey once per value on a long arm."""
    if arm.angle_limits is None or not revolute:
        return
    from ..scenario.schema import state_box
    box = state_box(arm)
    if len(revolute) <= 6:
        for i in revolute:
            for v in box[i]:
                ax.axhline(float(v), color=f"C{i % 10}", ls=(0, (1, 3)), lw=0.9, alpha=0.8)
    else:
        for v in sorted({float(v) for i in revolute for v in box[i]}):
            ax.axhline(v, color="0.55", ls=(0, (1, 3)), lw=0.9)


def _angles_title(result) -> str:
    pr = any(name.startswith("l_") for name in (getattr(result, "state_names", None) or []))
    return "Orientations of the revolute links" + (" and lengths of the prismatic ones" if pr else "")


def lyapunov(result):
    """L_p of the active mode (log scale), the smallest joint-limit margin and, with obstacles,
    the smallest clearance between the arm and an obstacle; switches marked. Of several arms:
    the composite L and every arm's L_a, every arm's margin, the arm-to-arm clearance."""
    if several(result):
        return _lyapunov_arms(result)
    clear = getattr(result, "clearance", None)
    rows = 2 if clear is None else 3
    fig, axes = subplots(rows, 1, figsize=(8, 3 * rows), sharex=True, layout="constrained")
    a1, a2 = axes[0], axes[1]
    for p in np.unique(result.mode):
        sel = result.mode == p
        a1.plot(result.t[sel], result.lyapunov[sel], lw=1.3, label=f"L_{p}")
    a1.set_yscale("log")
    _plain_ticks(a1.yaxis)
    a1.set_ylabel("L_p")
    ok = "non-increasing in every mode" if result.lyapunov_nonincreasing else "ROSE within a mode"
    fit_title(a1, f"Lyapunov function of the active mode, attractor {result.scenario.control.attractor!r} ({ok})")
    legend_outside(a1, ncol=1 if len(np.unique(result.mode)) <= 8 else 2)
    a2.plot(result.t, result.margin, color="tab:purple", lw=1.2)
    a2.axhline(0, color="k", lw=0.8)
    a2.set_ylabel("min_k S_k")
    fit_title(a2, f"Smallest joint-limit margin (min {result.min_margin:.3g})")
    if clear is not None:
        a3 = axes[2]
        a3.plot(result.t, clear, color="0.3", lw=1.2)
        a3.axhline(0, color="k", lw=0.8)
        a3.set_ylabel("min distance")
        kept = "kept" if result.clearance_kept else "OBSTACLE HIT"
        fit_title(a3, f"Smallest clearance between a link and an obstacle (min {result.min_clearance:.3g}, {kept})")
    for ax in axes:
        for s in result.switch_times:
            ax.axvline(s, color="0.5", ls=":", lw=0.8)
        ax.grid(alpha=0.3)
    _time_axis(axes[-1], float(result.t[-1]))
    return fig


def _lyapunov_arms(result):
    obstacles = bool(result.scenario.obstacles)
    rows = 4 if obstacles else 3
    fig, axes = subplots(rows, 1, figsize=(8, 2.8 * rows), sharex=True, layout="constrained")
    t = result.t
    a1 = axes[0]
    a1.plot(t, result.lyapunov, color="k", lw=1.8, label="L = sum of L_a")
    for a, r in enumerate(result.arms):
        a1.plot(t, r.lyapunov, color=arm_colour(a), lw=1.1, ls="--", label=f"L_{a + 1} (arm {a + 1})")
    a1.set_yscale("log")
    _plain_ticks(a1.yaxis)
    a1.set_ylabel("L, L_a")
    ok = "non-increasing in every combination of modes" if result.lyapunov_nonincreasing else "ROSE"
    fit_title(a1, f"The composite Lyapunov function and every arm's part ({ok})")
    legend_outside(a1)
    a2 = axes[1]
    for a, r in enumerate(result.arms):
        a2.plot(t, r.margin, color=arm_colour(a), lw=1.2, label=f"arm {a + 1}")
    a2.axhline(0, color="k", lw=0.8)
    a2.set_ylabel("min_k S_k")
    fit_title(a2, f"Smallest joint-limit margin of each arm (min {min(r.min_margin for r in result.arms):.3g})")
    legend_outside(a2)
    a3 = axes[2]
    a3.plot(t, result.arm_clearance, color="0.2", lw=1.2)
    a3.axhline(0, color="k", lw=0.8)
    a3.set_ylabel("d - r_a - r_b")
    where = result.arm_clearance_at
    said = "" if not where else f" at t = {where['t']:.3g}, arm {where['arm']} and arm {where['other_arm']}"
    fit_title(a3, f"Smallest arm-to-arm clearance (min {result.min_arm_clearance:.3g}{said})")
    if obstacles:
        a4 = axes[3]
        for a, r in enumerate(result.arms):
            a4.plot(t, r.clearance, color=arm_colour(a), lw=1.2, label=f"arm {a + 1}")
        a4.axhline(0, color="k", lw=0.8)
        a4.set_ylabel("min distance")
        kept = "kept" if all(r.clearance_kept for r in result.arms) else "OBSTACLE HIT"
        low = min(r.min_clearance for r in result.arms)
        fit_title(a4, f"Smallest clearance between a link and an obstacle (min {low:.3g}, {kept})")
        legend_outside(a4)
    for ax in axes:
        for a, r in enumerate(result.arms):
            for s in r.switch_times:
                ax.axvline(s, color=arm_colour(a), ls=":", lw=0.8)
        ax.grid(alpha=0.3)
    _time_axis(axes[-1], float(t[-1]))
    return fig


def save_figure(fig, path) -> Path:
    """Write ``fig`` (PNG at PNG_DPI unless the suffix names another format) atomically, then
    close it."""
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    with atomic_path(path) as tmp:
        if fmt == "png":
            write_png(fig, tmp)
        else:
            fig.savefig(tmp, dpi=PNG_DPI, format=fmt)
    if getattr(fig.canvas, "manager", None) is not None:   # pyplot's: let it go
        _plt().close(fig)
    return Path(path)


def write_png(fig, path, dpi: float = PNG_DPI) -> None:
    """The PNG that ``fig.savefig(path, dpi=dpi)`` writes, drawn once by the Agg canvas (the
    layout engine runs in that draw)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    fig.set_dpi(dpi)
    canvas.print_png(path, pil_kwargs={"compress_level": PNG_COMPRESSION})


def save_all(result, out_dir) -> list[Path]:
    """workspace.png, angles.png and lyapunov.png in ``out_dir``."""
    out = Path(out_dir)
    with written_only():
        return [save_figure(workspace(result), out / "workspace.png"),
                save_figure(angles(result), out / "angles.png"),
                save_figure(lyapunov(result), out / "lyapunov.png")]


# -- sweep figures (armnav sweep) -----------------------------------------------------------

STATUS_COLOURS = {"reached": "tab:green", "stalled": "tab:red", "timeout": "tab:orange", "failed": "black"}


def save_sweep_figures(out, cols, values, outcomes, base=None) -> list:
    """success_rate.png (success over each varied column, binned) and basin.png (outcomes over
    the first two columns; over the first column and time to target if there is only one)."""
    out = Path(out)
    plt = _plt()
    paths = []
    for name, fig in (("success_rate.png", success_figure(plt, cols, values, outcomes)),
                      ("basin.png", basin_figure(plt, cols, values, outcomes, base or {}))):
        with atomic_path(out / name) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        paths.append(out / name)
    return paths


def _axis(c, values):
    """The numbers to plot for a sweep column, and the category names when it is categorical
    (then each run is plotted at its category's index)."""
    raw = [v[c] for v in values]
    if raw and isinstance(raw[0], str):
        names = sorted(set(raw))
        return np.array([names.index(r) for r in raw], float), names
    return np.array(raw, float), None


def success_figure(plt, cols, values, outcomes, bins: int = 10):
    from ..support.stats import wilson_interval
    m = len(cols)
    ncols = min(4, m)
    nrows = math.ceil(m / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.6 * nrows), squeeze=False,
                             constrained_layout=True)
    ok = np.array([o.reached for o in outcomes])
    for ax, c in zip(axes.flat, cols):
        x, names = _axis(c, values)
        if names is not None:   # a categorical column (attractor): one bin per category
            edges = np.arange(len(names) + 1) - 0.5
            ax.set_xticks(range(len(names)), names)
        else:
            edges = np.linspace(x.min(), x.max(), bins + 1) if x.max() > x.min() else np.array([x.min(), x.min() + 1])
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        mid, rate, lo, hi = [], [], [], []
        for b in range(len(edges) - 1):
            sel = which == b
            if sel.any():
                k, n = int(ok[sel].sum()), int(sel.sum())
                a, z = wilson_interval(k, n)
                mid.append((edges[b] + edges[b + 1]) / 2)
                rate.append(k / n)
                lo.append(max(0.0, k / n - a))
                hi.append(max(0.0, z - k / n))
        ax.errorbar(mid, rate, yerr=[lo, hi], fmt="o-", ms=3, capsize=2)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(c)
        ax.set_ylabel("success rate")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[m:]:
        ax.axis("off")
    fit_suptitle(fig, f"Success rate (reached) over each varied quantity, {len(outcomes)} runs, 95% Wilson bars")
    return fig


def basin_figure(plt, cols, values, outcomes, base):
    fig, ax = plt.subplots(figsize=(6.4, 5.2), constrained_layout=True)
    xc = cols[0]
    yc = cols[1] if len(cols) > 1 else None
    x, xnames = _axis(xc, values)
    ynames = None
    if yc is None:
        y = np.array([np.nan if o.time_to_target is None else o.time_to_target for o in outcomes])
    else:
        y, ynames = _axis(yc, values)
    if xnames is not None:
        ax.set_xticks(range(len(xnames)), xnames)
    if ynames is not None:
        ax.set_yticks(range(len(ynames)), ynames)
    size = 30 if len(outcomes) <= 200 else max(2, 3000 / len(outcomes))
    for status, colour in STATUS_COLOURS.items():
        sel = np.array([o.status == status for o in outcomes])
        if sel.any():
            ax.scatter(x[sel], np.nan_to_num(y[sel], nan=0.0) if yc is None else y[sel], s=size, c=colour,
                       label=f"{status} ({int(sel.sum())})", alpha=0.8, linewidths=0)
    if xc in base and (yc is None or yc in base) and yc is not None:
        ax.plot(base[xc], base[yc], marker="*", ms=14, color="tab:blue", mec="white", ls="none",
                label="the scenario's own value")
    ax.set_xlabel(xc)
    ax.set_ylabel(yc if yc is not None else "time to target (0: never)")
    legend_outside(ax)
    fit_title(ax, "Outcomes over the first two varied quantities" if yc else "Outcomes")
    return fig
