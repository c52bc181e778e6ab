"""An animation of a run: the arm moving, landmarks and target, the path so far, the mode and
the time, written as GIF (and MP4 when ffmpeg is on the PATH).

Frames are evenly spaced in *display* time. A run is fast at the start and slow at the end
(MATH.md section 6: switches near t = 0.3-1.2 on the paper's example, the last approach
with a time constant ~100 s), so display time maps to simulated time by a :class:`TimeWarp`:
linear up to ``t_linear``, logarithmic after. Each frame says so, and a timeline under the
arm shows the scale, the switches and where the frame is. The arm is drawn from the run's
dense output (``result.at``), not from the nearest sample.

matplotlib is imported only when an animation is made, as in :mod:`armnav.present.figures`.
"""

from __future__ import annotations

import bisect
import io
import math
import shutil
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from ..support.files import atomic_path
from ..scenario.schema import landmark_label

FPS = 15          # frames per second of video
DURATION = 10.0   # seconds of video (before a short hold on the last frame)
DPI = 100
HOLD = 1.0        # seconds the last frame stays
MIN_RATIO = 10.0  # a log part shorter than this factor in time is not worth it: linear throughout
SUBSTEPS = 8      # path points between two frames
MAX_FPS = 100.0   # GIF frame delays count in 1/100 s: a faster rate cannot be shown
MAX_FRAMES = 3000 # frames of one animation, hold included (each is rendered: ~20-50 ms)


@dataclass(frozen=True)
class TimeWarp:
    """Display fraction u in [0, 1] -> simulated time t in [0, t_end].

    Linear on [0, share] up to ``t_linear``, then logarithmic up to ``t_end``. With
    ``t_linear = None`` the whole run is linear.
    """

    t_end: float
    t_linear: float | None = None
    share: float = 1.0

    def __call__(self, u):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        if self.t_linear is None:
            return u * self.t_end
        f, t1 = self.share, self.t_linear
        log_part = t1 * (self.t_end / t1) ** ((u - f) / (1.0 - f))
        return np.where(u <= f, t1 * u / f, log_part)

    def inverse(self, t):
        t = np.clip(np.asarray(t, float), 0.0, self.t_end)
        if self.t_linear is None:
            return t / self.t_end
        f, t1 = self.share, self.t_linear
        with np.errstate(divide="ignore", invalid="ignore"):
            log_part = f + (1.0 - f) * np.log(np.maximum(t, t1) / t1) / math.log(self.t_end / t1)
        return np.where(t <= t1, f * t / t1, log_part)

    def describe(self) -> str:
        if self.t_linear is None:
            return "time scale: linear"
        return f"time scale: linear to t = {self.t_linear:.3g}, logarithmic after"


def choose_warp(result, t_linear: float | None = None) -> TimeWarp:
    """The warp for a run: linear through the fast part, logarithmic over the slow end.

    The fast part ends at 1.25 x the last switch, or (no switch) when the end effector has
    covered 90% of its path (of several arms: the last switch of any arm, else the latest
    such time of any arm). The linear part gets 30% of the video, or more when that keeps
    the playback speed continuous at ``t_linear``.
    """
    t_end = float(result.t[-1])
    if t_linear is None:
        t_linear = max(_fast_until(r) for r in tracks(result))
    else:
        t_linear = checks.positive("t_linear", t_linear)
    if t_end <= 0 or t_linear <= 0 or t_end / t_linear < MIN_RATIO:
        return TimeWarp(t_end=max(t_end, 0.0))
    share = max(0.3, 1.0 / (1.0 + math.log(t_end / t_linear)))
    return TimeWarp(t_end=t_end, t_linear=float(t_linear), share=share)


def tracks(result) -> list:
    """The one-arm records a run draws: the run itself, or every arm's of a run of several."""
    return list(result.arms)


def _fast_until(result) -> float:
    """Where one arm's fast part ends (see :func:`choose_warp`); 0 when it has none."""
    late = [s for s in result.switch_times if s > 0]
    if late:
        return 1.25 * max(late)
    step = np.hypot(*np.diff(result.end_effector, axis=0).T)
    walked = np.concatenate([[0.0], np.cumsum(step)])
    return float(result.t[np.searchsorted(walked, 0.9 * walked[-1])]) if walked[-1] > 0 else float(result.t[-1])


def check_options(fps, duration, dpi=DPI) -> None:
    """Raise ScenarioError naming the option (as the CLI spells it) when one is not > 0."""
    from ..support.checks import positive_option
    for name, v in (("--fps", fps), ("--duration", duration), ("--dpi", dpi)):
        positive_option(name, v)
    if fps > MAX_FPS:
        raise ScenarioError(f"`--fps` must be <= {MAX_FPS:g} (GIF frame delays count in 1/100 s), got {fps!r}")
    if round(fps * duration) < 2:
        raise ScenarioError(f"`--fps` x `--duration` must give at least 2 frames, got {fps!r} x {duration!r}")
    frames = round(fps * duration) + round(HOLD * fps)
    if frames > MAX_FRAMES:
        raise ScenarioError(f"`--fps` x `--duration` = {fps:g} x {duration:g} s gives {frames:.3g} frames, more "
                            f"than the limit of {MAX_FRAMES} (each one is drawn): shorten `--duration` or "
                            f"lower `--fps`")


def mp4_available() -> bool:
    """True when ffmpeg is on the PATH (and matplotlib can drive it)."""
    if shutil.which("ffmpeg") is None:
        return False
    from matplotlib.animation import writers
    return writers.is_available("ffmpeg")


def _mode_label(result, p: int, t: float) -> str:
    h = result.n_landmarks
    stalled = result.stall is not None and t >= result.stall["t"]
    if p <= h:
        return f"mode {p}: heading to {landmark_label(result.scenario, p)}" + (" (stalled)" if stalled else "")
    inside = result.time_to_target is not None and t >= result.time_to_target
    return f"mode {p}: heading to target" + (" (inside its disk)" if inside else " (stalled)" if stalled else "")


def _nice_ticks(warp: TimeWarp) -> list[float]:
    if warp.t_linear is None:
        step = 10.0 ** math.floor(math.log10(warp.t_end)) if warp.t_end > 0 else 1.0
        ticks = list(np.arange(0.0, warp.t_end * (1 + 1e-9), step))
        return ticks if len(ticks) >= 3 else list(np.linspace(0, warp.t_end, 5))
    ticks = [0.0, warp.t_linear]
    decade = 10.0 ** math.ceil(math.log10(warp.t_linear * 1.5))
    while decade < warp.t_end / 1.5:
        ticks.append(decade)
        decade *= 10
    ticks.append(warp.t_end)
    return ticks


class _Frames:
    """Everything a frame needs, computed once from the dense output."""

    def __init__(self, result, warp: TimeWarp, n_frames: int):
        arm = result.scenario.arm
        self.u = np.linspace(0.0, 1.0, n_frames)
        self.t = warp(self.u)
        self.t[-1] = warp.t_end
        fine_u = np.linspace(0.0, 1.0, (n_frames - 1) * SUBSTEPS + 1)
        fine_t = np.minimum(warp(fine_u), warp.t_end)
        chain = arm.chain   # telescoping links drawn at their current length
        self.arm = chain.positions(result.at(self.t))         # (frames, n+1, 2)
        self.path = chain.positions(result.at(fine_t))[:, -1]  # (fine, 2)
        switches = sorted(result.switch_times)
        self.mode = [1 + bisect.bisect_right(switches, float(t)) for t in self.t]
        from ..core.clearance import track
        self.obstacles = track(result.scenario.obstacles, self.t)   # (frames, m, 2): where each is


def _limits(result, frames):
    """The workspace's view: every arm's frames and path, every disk, obstacle, polygon and wall
    and the workspace box, padded."""
    pts = []
    for r, f in zip(tracks(result), frames):
        sc = r.scenario
        pts += [f.arm.reshape(-1, 2), f.path]
        for d in list(sc.landmarks) + [sc.target]:
            pts.append(np.array(d.center) + np.array([[-d.radius, -d.radius], [d.radius, d.radius]]))
    world = result.scenario
    for ob in world.obstacles:
        pts.append(np.array(ob.center) + np.array([[-ob.radius, -ob.radius], [ob.radius, ob.radius]]))
    pts += [np.asarray(pg.vertices, float) for pg in world.polygons]
    pts += [np.asarray(w.segment, float) for w in world.walls]
    if world.workspace is not None:
        pts.append(np.asarray(world.workspace.bounds, float).T)   # its corners (xmin, ymin), (xmax, ymax)
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.06 * float(np.max(hi - lo)) + 1e-9
    return lo - pad, hi + pad


def _freeze_background(fig, axes, moving) -> None:
    """Render everything that does not move once, as an image, and hide it.

    Every frame is then that image plus the few moving artists: a full redraw with axes,
    ticks and labels costs ten times more, and the writers redraw for every frame.
    """
    from matplotlib.artist import Artist

    class Background(Artist):
        def __init__(self, rgba):
            super().__init__()
            self.rgba = np.ascontiguousarray(rgba[::-1])   # the renderer's rows go bottom-up
            self.set_zorder(-1)

        def draw(self, renderer):
            gc = renderer.new_gc()
            renderer.draw_image(gc, 0, 0, self.rgba)
            gc.restore()

    for a in moving:
        a.set_visible(False)
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba()).copy()
    for a in moving:
        a.set_visible(True)
    keep = set(map(id, moving))
    for a in fig.texts:   # the suptitle is one of them
        if id(a) not in keep:
            a.set_visible(False)
    for ax in axes:
        ax.set_axis_off()
        ax.patch.set_visible(False)
        for a in ax.get_children():
            if id(a) not in keep:
                a.set_visible(False)
    fig.add_artist(Background(background))


def _rgba(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def _gif_writer(fps, palette_rgba):
    """A matplotlib movie writer for GIF with one palette for all frames (from ``palette_rgba``).

    Like matplotlib's PillowWriter, but quantising each frame as it comes to a fixed palette
    is ~20x faster than a palette per frame, keeps colours steady, and holds 1 byte a pixel.
    """
    from matplotlib.animation import AbstractMovieWriter
    from PIL import Image

    class GifWriter(AbstractMovieWriter):
        def setup(self, fig, outfile, dpi=None):
            super().setup(fig, outfile, dpi=dpi)
            rgb = Image.fromarray(palette_rgba[..., :3])
            self._palette = rgb.quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
            self._frames = []

        def grab_frame(self, **savefig_kwargs):
            buf = io.BytesIO()
            self.fig.savefig(buf, **{**savefig_kwargs, "format": "rgba", "dpi": self.dpi})
            im = Image.frombuffer("RGBA", self.frame_size, buf.getbuffer(), "raw", "RGBA", 0, 1)
            self._frames.append(im.convert("RGB").quantize(palette=self._palette, dither=Image.Dither.NONE))

        def finish(self):
            # GIF counts in 1/100 s: spread the rounding so the mean rate is exactly fps
            ends = [round(100 * (k + 1) / self.fps) for k in range(len(self._frames))]
            durations = [10 * (b - a) for a, b in zip([0] + ends[:-1], ends)]
            self._frames[0].save(self.outfile, format="GIF", save_all=True, append_images=self._frames[1:],
                                 duration=durations, loop=0)

    return GifWriter(fps=fps)


class Movie:
    """The figure of an animation and how to draw frame k on it (``draw(k)``, then render).
    Of several arms, every arm moves in its own colour, with its own landmarks and target.

    ``freeze()`` turns everything that does not move into one background image, after which
    frames render ~10x faster and look the same to the pixel.
    """

    def __init__(self, result, warp: TimeWarp, n_frames: int, dpi: float = DPI):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        from .figures import arm_colour, draw_arm, draw_body, draw_obstacle_paths, draw_obstacles, draw_scene, draw_world

        self.result, self.warp, self.n_frames = result, warp, n_frames
        self.tracks = tracks(result)
        many = len(self.tracks) > 1 or result.in_arms_tables
        self.colours = [arm_colour(a) if many else None for a in range(len(self.tracks))]
        self.frames = [_Frames(r, warp, n_frames) for r in self.tracks]
        sc = result.scenario
        # sizes in whole, even pixels (video codecs want even sizes)
        self.fig = fig = Figure(figsize=(2 * round(3.0 * dpi) / dpi, 2 * round(3.4 * dpi) / dpi), dpi=dpi)
        FigureCanvasAgg(fig)
        top = 0.72 - (0.035 * len(self.tracks) if many else 0.0)   # room for a line per arm
        self.axes = ax, tl = (fig.add_axes((0.09, 0.17, 0.88, top)), fig.add_axes((0.09, 0.07, 0.88, 0.033)))
        # a moving obstacle is drawn frame by frame (below), its path once
        if many:
            draw_obstacles(ax, sc.obstacles, moving=False)
            draw_world(ax, sc)
        for a, (r, f, c) in enumerate(zip(self.tracks, self.frames, self.colours)):
            if many:
                draw_scene(ax, r.scenario, colour=c, prefix=f"arm {a + 1} ", obstacles=False)
            else:
                draw_scene(ax, r.scenario, moving=False)
            ax.plot(*r.scenario.arm.base, "s", color=c or "k", ms=7)
            ax.plot(*f.path[0], "o", color=c or "tab:green", ms=5)
        draw_obstacle_paths(ax, sc, float(self.frames[0].t[-1]))
        lo, hi = _limits(result, self.frames)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        if many:
            title = (f"{len(self.tracks)} arms, rule {sc.control.switching!r}, attractor {sc.control.attractor!r}: "
                     f"{result.status}")
        else:
            title = (f"{sc.arm.n}-link arm, rule {sc.control.switching!r}, attractor {sc.control.attractor!r}: "
                     f"{result.status}")
        fig.suptitle(title, fontsize=11, y=0.985)

        # the timeline: the warped time axis and the switches
        tl.set_xlim(0, 1)
        tl.set_ylim(0, 1)
        tl.set_yticks([])
        ticks = _nice_ticks(warp)
        tl.set_xticks(warp.inverse(ticks), [f"{v:.3g}" for v in ticks], fontsize=8)
        if warp.t_linear is not None:
            tl.axvspan(0, warp.share, color="0.9", lw=0)
        for r, c in zip(self.tracks, self.colours):
            for s in r.switch_times:
                tl.axvline(float(warp.inverse(s)), color=c or "tab:blue", lw=1.0, zorder=3)
        switched = any(r.switch_times for r in self.tracks)
        key = ("; lines: switches, in each arm's colour" if many else "; blue: switches") if switched else ""
        tl.set_title(f"{warp.describe()}{key}", fontsize=9, loc="left")
        tl.set_xlabel("t", fontsize=8, labelpad=1)

        # what moves
        self._paths, self._arms, self._goals, self._bodies = [], [], [], []
        for r, f, c in zip(self.tracks, self.frames, self.colours):
            self._paths.append(ax.plot([], [], color=c or "tab:green", lw=1.3)[0])
            # an arm's link_radius: its links' capsules, moving with it (None: r = 0)
            self._bodies.append(draw_body(ax, f.arm[0], r.scenario.arm.link_radius, c or "k"))
            self._arms.append(draw_arm(ax, f.arm[0], lw=2.0, ms=4, **({"color": c} if c else {}))[0])
            goal = Circle((0, 0), 1, fill=False, lw=1.6, ec="tab:orange")
            ax.add_patch(goal)
            self._goals.append(goal)
        if many:
            self._label = fig.text(0.09, 0.95, "", va="top", ha="left", fontsize=8, family="monospace",
                                   linespacing=1.3)
        else:
            self._label = fig.text(0.09, 0.935, "", va="center", ha="left", fontsize=10, family="monospace")
        self._many = many
        self._done = tl.axvspan(0, 0, color="tab:green", alpha=0.35, lw=0)
        self._cursor = tl.axvline(0, color="k", lw=1.5, zorder=4)
        self._disks = [list(r.scenario.landmarks) + [r.scenario.target] for r in self.tracks]
        self._obstacles = []   # (k, its disk[, its safety ring]) of each moving obstacle
        first = self.frames[0]
        for k, ob in enumerate(sc.obstacles):
            if ob.moving:
                parts = [Circle(first.obstacles[0, k], ob.radius, color="0.3", alpha=0.6, lw=0)]
                if ob.safety > 0:
                    parts.append(Circle(first.obstacles[0, k], ob.radius + ob.safety, fill=False, color="0.3",
                                        ls="--", lw=0.8))
                for c in parts:
                    ax.add_patch(c)
                self._obstacles.append((k, parts))

    @property
    def moving(self):
        return (*self._paths, *self._arms, *self._goals, *(b for b in self._bodies if b is not None),
                self._label, self._done, self._cursor,
                *(c for _, parts in self._obstacles for c in parts))

    def draw(self, k: int) -> None:
        from .figures import capsules_path
        lines = []
        for a, (r, f) in enumerate(zip(self.tracks, self.frames)):
            self._arms[a].set_data(f.arm[k][:, 0], f.arm[k][:, 1])
            if self._bodies[a] is not None:
                self._bodies[a].set_path(capsules_path(f.arm[k], r.scenario.arm.link_radius))
            self._paths[a].set_data(*f.path[: k * SUBSTEPS + 1].T)
            p = f.mode[k]
            disks = self._disks[a]
            d = disks[min(p, len(disks)) - 1]
            self._goals[a].set_center(d.center)
            self._goals[a].set_radius(d.radius * 1.6)
            lines.append(_mode_label(r, p, f.t[k]))
        t = self.frames[0].t[k]
        if self._many:
            self._label.set_text("\n".join([f"t = {t:8.3f}"] + [f"arm {a + 1}: {x}" for a, x in enumerate(lines)]))
        else:
            self._label.set_text(f"t = {t:8.3f}   {lines[0]}")
        u = self.frames[0].u[k]
        self._done.set_x(0)
        self._done.set_width(u)
        self._cursor.set_xdata([u, u])
        for j, parts in self._obstacles:
            for c in parts:
                c.set_center(self.frames[0].obstacles[k, j])

    def render(self, k: int) -> np.ndarray:
        """Frame k as an (H, W, 4) uint8 array."""
        self.draw(k)
        return _rgba(self.fig)

    def freeze(self) -> None:
        _freeze_background(self.fig, self.axes, self.moving)


def animate(result, path, *, fps: float = FPS, duration: float = DURATION, dpi: float = DPI,
            mp4: bool | None = None, t_linear: float | None = None, progress: bool = False) -> list[Path]:
    """Write ``path`` (a GIF) and, when ``mp4`` (default: if ffmpeg is available), the same
    as MP4 beside it. Both atomically. Returns the paths written.

    ``fps`` frames per second over ``duration`` seconds of video, evenly spaced in display
    time (see :func:`choose_warp`; ``t_linear`` overrides where the log scale starts),
    then the last frame for another second.
    """
    check_options(fps, duration, dpi)
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ScenarioError(f"`path` must name a .gif file (the MP4 goes beside it), got {str(path)!r}")
    if mp4 is None:
        mp4 = mp4_available()
    elif mp4 and not mp4_available():
        raise ScenarioError("`mp4` needs ffmpeg on the PATH, found none")
    from matplotlib.animation import FFMpegWriter

    from ..support.progress import progress_bar

    n_frames = max(2, int(round(fps * duration)))
    movie = Movie(result, choose_warp(result, t_linear), n_frames, dpi)
    palette = np.concatenate([movie.render(0), movie.render(n_frames - 1)])   # the colours of both ends
    targets = [(path, _gif_writer(fps, palette))]
    if mp4:
        targets.append((path.with_suffix(".mp4"), FFMpegWriter(fps=fps, bitrate=-1)))
    hold = int(round(HOLD * fps))
    with ExitStack() as stack:
        # entered first, so closed last: the bar stays while the writers finish their files
        bar = stack.enter_context(progress_bar(n_frames + hold, "animating", unit="frame",
                                               enable=None if progress else False))
        writers = []
        for out, writer in targets:
            tmp = stack.enter_context(atomic_path(out))
            stack.enter_context(writer.saving(movie.fig, str(tmp), dpi))
            writers.append(writer)
        movie.freeze()   # after the writers' setup: the figure's size is final
        for k in list(range(n_frames)) + [n_frames - 1] * hold:
            movie.draw(k)
            for writer in writers:
                writer.grab_frame()
            bar.update()
        bar.set_description("animating (writing the files)")
    return [out for out, _ in targets]
