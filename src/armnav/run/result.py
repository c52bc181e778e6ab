"""The record of a run: :class:`Result` holds the samples, the status with its sentence and
the proof checks' findings, and writes them (``summary.json``, ``trajectory.csv``).

What the outcome is (the status, the message, the proof checks) is decided in
:mod:`armnav.run.outcome`, which builds the Result; this module only holds and writes it.
Computing stays apart from plotting: ``Result.plot_*`` hand off to :mod:`armnav.present.figures`,
which imports matplotlib only when called.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..support.files import write_text
from ..support.one_arm import OneArm
from ..support.status import STATUSES, Status  # noqa: F401  (STATUSES re-exported)


_IN_SUMMARY = {"summary": True}   # a field that summary() reports under its own name


def _summarized(prop):
    """A derived fact that summary() reports too (a property, under its own name)."""
    prop.fget._in_summary = True
    return prop


def _jsonable(v):
    if isinstance(v, Status):
        return v.value
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    return v


@dataclass(eq=False)
class Result(OneArm):
    """What [`simulate`][armnav.run.driver.simulate] returns: the samples, the outcome and the proof checks.

    Built by the driver, not by hand. ``summary()`` is what ``summary.json`` holds, ``report()``
    what the command line prints; ``plot_workspace()``, ``plot_angles()``, ``plot_lyapunov()``
    and ``save_figures(out_dir)`` draw it (matplotlib, imported only then); ``at(times)`` gives
    the joint angles at any times from dense output.

    Attributes
    ----------
    scenario : Scenario
        The scenario that ran (with any overrides applied).
    status : Status
        ``"reached"``, ``"stalled"``, ``"timeout"``, or ``"failed"`` (only if the integrator
        broke down, which a valid scenario should never do); a ``str`` enum.
    message : str
        One sentence about the outcome; for a stall, where, in which mode and the likely cause.
    t : numpy.ndarray
        (k,) sample times, increasing, from 0 to where the run ended.
    angles : numpy.ndarray
        (k, n) joint angles phi at the samples (rad).
    end_effector : numpy.ndarray
        (k, 2) end-effector positions X.
    mode : numpy.ndarray
        (k,) active mode at each sample, 1..h+1 (h+1: the target).
    lyapunov : numpy.ndarray
        (k,) L_p of the active mode.
    margin : numpy.ndarray
        (k,) the smallest joint-limit margin min_k S_k.
    switch_times : list of float
        The instants of the switches, located exactly.
    time_to_target : float or None
        The first time inside the target disk after the last landmark; None if never.
    min_margin : float
        The smallest margin over the run (> 0: D kept).
    domain_kept : bool
        Every S_k stayed > 0.
    lyapunov_nonincreasing : bool
        L_p never rose within a mode (relative tolerance ``lyapunov_tolerance`` between samples).
    lyapunov_max_rise : float
        The largest relative rise of L_p seen within a mode.
    lyapunov_tolerance : float
        The tolerance of that check.
    method : str
        The integrator that ran: ``"compiled"``, ``"scipy"`` or ``"rk4"``.
    nfev : int
        Right-hand-side evaluations.
    njev : int, default 0
        Jacobian evaluations.
    stall : dict or None, default None
        For a stalled run: when and where it stopped.
    dense : callable, default None
        The dense output behind ``at``.
    max_joint_speed : float, default nan
        The peak max_i abs(dphi_i/dt) of the revolute joints over the integrator's steps (rad
        per unit time; nan on an arm without any).
    max_length_speed : float or None, default None
        The peak max_i abs(dl_i/dt) of the prismatic joints (length per unit time; None on an
        arm without any): each kind of joint in its own unit.
    clearance : numpy.ndarray or None, default None
        With obstacles: (k,) the smallest distance from any link to any obstacle's boundary.
    min_clearance : float or None, default None
        With obstacles: the minimum of ``clearance`` over the run.
    clearance_kept : bool, default True
        Every link stayed outside every obstacle's safety disk (radius + safety) by more than
        the contact tolerance (1e-6 of the smallest radius + safety; closer is contact).
    clearance_bounds : list of dict or None, default None
        With obstacles: per run of one mode, the clearance to the safety disks (and to the
        polygons, walls, box and own links of MATH.md section 12) that the floor of the
        barriers certifies at every instant (MATH.md section 8, eq. 8'), ``bound``,
        beside the smallest measured at the samples, ``measured``; with ``mode``, ``t_start``,
        ``t_end``.
    clearance_closest : dict or None, default None
        With polygons, walls, a workspace box or self-collision (MATH.md section 12): the
        closest pair of the run over every kind (disks too), ``between`` naming it ("link 3 and
        obstacles[2] (polygon)", "links 2 and 5", "the end of link 4 and the workspace box"),
        with ``kind``, ``t``, ``clearance`` (the distance) and ``safe`` (less the safety kept).
    clearance_by_kind : dict or None, default None
        With those: the same entry per kind present (``disk``, ``polygon``, ``wall``,
        ``workspace``, ``self``), the smallest of each over the run.
    error : str or None, default None
        ``"Type: text"`` of the exception when the run raised (a ``failed`` result of
        ``simulate_many``).

    Examples
    --------
    >>> import armnav
    >>> res = armnav.simulate(armnav.paper_example())
    >>> str(res.status), round(res.time_to_target, 1)
    ('reached', 67.3)
    >>> res.angles.shape[1], int(res.mode[-1])
    (6, 5)
    >>> res.at([1.0]).shape
    (1, 6)
    >>> res.summary()["status"]
    'reached'
    """

    scenario: object
    status: Status = field(metadata=_IN_SUMMARY)
    message: str = field(metadata=_IN_SUMMARY)
    t: np.ndarray = field(repr=False)
    angles: np.ndarray = field(repr=False)
    end_effector: np.ndarray = field(repr=False)
    mode: np.ndarray = field(repr=False)
    lyapunov: np.ndarray = field(repr=False)
    margin: np.ndarray = field(repr=False)
    switch_times: list[float] = field(metadata=_IN_SUMMARY)
    time_to_target: float | None = field(metadata=_IN_SUMMARY)
    min_margin: float = field(metadata=_IN_SUMMARY)
    domain_kept: bool = field(metadata=_IN_SUMMARY)
    lyapunov_nonincreasing: bool = field(metadata=_IN_SUMMARY)
    lyapunov_max_rise: float = field(metadata=_IN_SUMMARY)
    lyapunov_tolerance: float = field(metadata=_IN_SUMMARY)
    method: str = field(metadata=_IN_SUMMARY)
    nfev: int = field(metadata={"summary": "n_evaluations"})
    njev: int = 0
    stall: dict | None = field(default=None, metadata=_IN_SUMMARY)
    dense: object = field(default=None, repr=False)
    max_joint_speed: float = field(default=float("nan"), metadata=_IN_SUMMARY)
    max_length_speed: float | None = field(default=None, metadata=_IN_SUMMARY)
    clearance: np.ndarray | None = field(default=None, repr=False)
    min_clearance: float | None = field(default=None, metadata=_IN_SUMMARY)
    clearance_kept: bool = field(default=True, metadata=_IN_SUMMARY)
    clearance_bounds: list | None = field(default=None, metadata=_IN_SUMMARY)
    clearance_closest: dict | None = field(default=None, metadata=_IN_SUMMARY)
    clearance_by_kind: dict | None = field(default=None, metadata=_IN_SUMMARY)
    error: str | None = None   # "Type: text" of the exception when the run raised (simulate_many)

    @_summarized
    @property
    def final_time(self) -> float:
        """The last time simulated (``t_final``, or earlier when a stall ended the run)."""
        return float(self.t[-1])

    @_summarized
    @property
    def final_end_effector(self) -> np.ndarray:
        """(2,) the end effector at the last sample."""
        return self.end_effector[-1]

    @_summarized
    @property
    def final_angles(self) -> np.ndarray:
        """(n,) the joint states at the last sample: angles (rad), a prismatic joint's length."""
        return self.angles[-1]

    @property
    def state_names(self) -> list[str]:
        """Each joint's state, in chain order: ``phi_i`` (an angle) or ``l_i`` (a prismatic
        joint's length, MATH.md section 10); the columns of ``trajectory.csv``."""
        from ..core.chain import BY_NAME, state_names
        return state_names([BY_NAME[t].code for t in self.scenario.arm.types])

    @_summarized
    @property
    def joint_types(self) -> list[str]:
        """Each joint's type, in chain order: ``"revolute"`` or ``"prismatic"``."""
        return list(self.scenario.arm.types)

    @_summarized
    @property
    def final_state(self) -> dict:
        """The joint states at the last sample by name: ``phi_i`` (rad) or ``l_i`` (length)."""
        return {k: float(v) for k, v in zip(self.state_names, self.angles[-1])}

    @_summarized
    @property
    def final_mode(self) -> int:
        """The mode at the last sample, 1..h+1."""
        return int(self.mode[-1])

    @_summarized
    @property
    def n_links(self) -> int:
        """n, the number of links."""
        return self.angles.shape[1]

    @_summarized
    @property
    def n_landmarks(self) -> int:
        """h, the number of landmarks (the target not counted)."""
        return len(self.scenario.landmarks)

    @_summarized
    @property
    def n_obstacles(self) -> int:
        """m, the number of obstacles."""
        return len(self.scenario.obstacles)

    @_summarized
    @property
    def moving_obstacles(self) -> list:
        """The obstacles that move (MATH.md section 11), each as ``{"obstacle": k, "velocity":
        [vx, vy]}`` or ``{"obstacle": k, "path": [[t, x, y], ...]}`` with its centre at t = 0 and
        at the last sample (``center_start``, ``center_end``); empty when none moves."""
        from ..core.clearance import track
        obs = self.scenario.obstacles
        moving = [k for k, ob in enumerate(obs) if ob.moving]
        if not moving:
            return []
        ends = track(obs, [0.0, float(self.t[-1])])
        out = []
        for k in moving:
            ob = obs[k]
            rec = {"obstacle": k}
            if ob.velocity is not None:
                rec["velocity"] = list(ob.velocity)
            else:
                rec["path"] = [list(p) for p in ob.path]
            rec["center_start"] = ends[0, k].tolist()
            rec["center_end"] = ends[1, k].tolist()
            out.append(rec)
        return out

    @_summarized
    @property
    def switching(self) -> str:
        """The switching rule that ran: ``"reach"`` or ``"paper"``."""
        return self.scenario.control.switching

    @_summarized
    @property
    def attractor(self) -> str:
        """The outer factor of L_p that ran: ``"target"`` or ``"landmark"``."""
        return self.scenario.control.attractor

    @_summarized
    @property
    def timing(self) -> str:
        """The timing that ran: ``"gradient"`` (eq. 12) or ``"limit"`` (the fastest joint at its
        speed limit, MATH.md section 8)."""
        return getattr(self.scenario.control, "timing", None) or "gradient"

    @_summarized
    @property
    def joint_speed_limit(self):
        """The scenario's max_joint_speed (a number, a list, or None)."""
        return _limit(self.scenario.control.max_joint_speed)

    @property
    def landmarks_visited(self) -> int:
        """Landmarks passed (switches made, at most h)."""
        return min(len(self.switch_times), len(self.scenario.landmarks))

    @property
    def proof_ok(self) -> bool:
        """dL_p/dt <= 0 within every mode (to tolerance), D kept and obstacles cleared all along."""
        return self.domain_kept and self.lyapunov_nonincreasing and self.clearance_kept

    def joint_positions(self, i: int | None = None) -> np.ndarray:
        """Joint positions P_0..P_n (eq. 1) at one sample or at all of them.

        Parameters
        ----------
        i : int, optional
            The sample; by default all samples.

        Returns
        -------
        numpy.ndarray
            (n+1, 2) for one sample, (k, n+1, 2) for all; P_0 is the base, P_n the end effector.
        """
        phi = self.angles if i is None else self.angles[i]
        return self.scenario.arm.chain.positions(phi)

    def at(self, times) -> np.ndarray:
        """Joint angles at any times within the run, from dense output.

        Parameters
        ----------
        times : float or array_like of float
            (m,) times within the run, [0, t_end].

        Returns
        -------
        numpy.ndarray
            (m, n) joint angles (rad).

        Raises
        ------
        ValueError
            A time outside the run (no extrapolation), or times not 1-D.
        """
        times = np.asarray(times, float)
        if times.ndim > 1:
            raise ValueError(f"`Result.at`: times must be a number or a 1-D list, got shape {times.shape}")
        lo, hi = float(self.dense.starts[0]), float(self.dense.end)
        bad = ~((times >= lo) & (times <= hi))   # NaN too
        if np.any(bad):
            raise ValueError(f"`Result.at`: t = {float(times[bad].ravel()[0])!r} is outside the run, which covers "
                             f"[{lo:g}, {hi:.6g}]")
        return self.dense(times)

    def summary(self) -> dict:
        """JSON-ready facts about the run: what ``summary.json`` holds.

        Every field marked for it (under its name, or the name its metadata gives), then every
        property marked ``_summarized``. Strict JSON: a number that is not finite (e.g. the peak
        speed of a run that failed at once) is None.

        Returns
        -------
        dict
            Status, message, switch times, final state, time to target, the proof checks and
            the work done; the *Getting started* page explains every key.
        """
        from ..support.strict_json import finite_or_none
        out = {}
        for f in fields(self):
            key = f.metadata.get("summary")
            if key:
                out[f.name if key is True else key] = _jsonable(getattr(self, f.name))
        for name, attr in vars(type(self)).items():
            if isinstance(attr, property) and getattr(attr.fget, "_in_summary", False):
                out[name] = _jsonable(getattr(self, name))
        return finite_or_none(out)

    def report(self) -> str:
        """A short human report, as the command line prints it.

        Returns
        -------
        str
            A few lines: status and message, switch times, final point, time to target,
            margin, the proof check, the peak joint speed (and the clearance with obstacles).
        """
        x, y = self.final_end_effector
        sw = ", ".join(f"{s:.4g}" for s in self.switch_times) or "none"
        proof = "yes" if self.lyapunov_nonincreasing else f"NO (max rise {self.lyapunov_max_rise:.3g})"
        lines = [
            f"status:        {self.status}",
            f"               {self.message}",
            f"switch times:  {sw}",
            f"final point:   ({x:.6g}, {y:.6g}) at t = {self.t[-1]:.6g}",
            f"time to target: {'never' if self.time_to_target is None else f'{self.time_to_target:.6g}'}"
            f" (timing {self.timing})",
            f"min margin:    {self.min_margin:.6g} ({'D kept' if self.domain_kept else 'D BROKEN'})",
            f"L_p non-increasing in every mode: {proof}",
            f"peak joint speed: {self.max_joint_speed:.6g} rad/s"
            + ("" if self.scenario.control.max_joint_speed is None
               else f" (limit {_limit_text(self.scenario.control.max_joint_speed)})"),
        ]
        if self.max_length_speed is not None:   # a prismatic joint's speed, in its own unit
            limit = getattr(self.scenario.control, "max_length_speed", None)
            if self.max_joint_speed == self.max_joint_speed:
                lines[-1] = lines[-1].replace("peak joint speed: ", "peak joint speed (revolute): ", 1)
            else:   # no revolute joint
                lines.pop()
            lines.append(f"peak joint speed (prismatic): {self.max_length_speed:.6g} length/s"
                         + ("" if limit is None else f" (limit {limit:.6g})"))
        if self.clearance_closest is not None:   # every kind of MATH.md section 12, the closest pair named
            c = self.clearance_closest
            lines.append(f"min clearance: {c['clearance']:.6g} between {c['between']} at t = {c['t']:.4g} "
                         f"({'kept' if self.clearance_kept else 'CONTACT'})")
            lines.append("clearance by kind: " + ", ".join(
                f"{kind} {e['clearance']:.3g} ({e['between']})" for kind, e in self.clearance_by_kind.items()))
            if self.clearance_bounds:
                lines.append("clearance certified (eq. 8'): " + ", ".join(
                    f"mode {b['mode']} >= {b['bound']:.3g} (measured {b['measured']:.3g})"
                    for b in self.clearance_bounds))
        elif self.min_clearance is not None:
            moving = any(ob.moving for ob in self.scenario.obstacles)
            when = ""
            if moving and self.clearance is not None and len(self.clearance):
                when = f" at t = {float(self.t[int(np.argmin(self.clearance))]):.4g}, obstacles where they were then"
            lines.append(f"min clearance: {self.min_clearance:.6g} from the nearest obstacle{when} "
                         f"({'kept' if self.clearance_kept else 'CONTACT'})")
            if self.clearance_bounds:
                lines.append("clearance certified (eq. 8'): " + ", ".join(
                    f"mode {b['mode']} >= {b['bound']:.3g} (measured {b['measured']:.3g})"
                    for b in self.clearance_bounds))
        return "\n".join(lines)

    def to_csv(self) -> str:
        """The samples as CSV: what ``trajectory.csv`` holds.

        Returns
        -------
        str
            A header ``t,mode,x,y,phi_1..phi_n,L`` and one row per sample, full precision.
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", "mode", "x", "y"] + self.state_names + ["L"])
        for k in range(len(self.t)):
            w.writerow([repr(float(self.t[k])), int(self.mode[k]), repr(float(self.end_effector[k, 0])),
                        repr(float(self.end_effector[k, 1]))] + [repr(float(v)) for v in self.angles[k]]
                       + [repr(float(self.lyapunov[k]))])
        return buf.getvalue()

    def write_csv(self, path) -> None:
        """Write ``to_csv()`` to ``path`` atomically (a temporary name, then a rename).

        Parameters
        ----------
        path : str or pathlib.Path
            The file to write; its folder is created if needed.
        """
        write_text(path, self.to_csv())

    def write_summary(self, path) -> None:
        """Write ``summary()`` as JSON to ``path`` atomically.

        Parameters
        ----------
        path : str or pathlib.Path
            The file to write; its folder is created if needed.
        """
        from ..support.strict_json import dumps
        write_text(path, dumps(self.summary(), indent=2) + "\n")

    def write_trajectory(self, path, rate: float | None = None, *, progress: bool = False):
        """Write the run evenly sampled, as JSON shaped like ROS's ``JointTrajectory``, and as CSV.

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.json`` file; the CSV goes beside it with the suffix ``.csv``.
        rate : float, optional
            Samples per unit time, from dense output (default 20).
        progress : bool, default False
            Show a progress bar (on a terminal only).

        Returns
        -------
        tuple of pathlib.Path
            The JSON and the CSV file written.
        """
        from ..present import export
        return export.write_trajectory(self, path, export.DEFAULT_RATE if rate is None else rate,
                                       progress=progress)

    def animate(self, path, *, fps: float | None = None, duration: float | None = None, **kw):
        """Write a GIF of the run (and an MP4 beside it when ffmpeg is available).

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.gif`` file.
        fps : float, optional
            Frames per second of video (default 15).
        duration : float, optional
            Seconds of video (default 10).
        **kw
            Passed to ``armnav.present.animation.animate`` (e.g. ``progress=True``).

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        from ..present import animation
        return animation.animate(self, path, fps=animation.FPS if fps is None else fps,
                                 duration=animation.DURATION if duration is None else duration, **kw)

    def plot_workspace(self, ax=None, **kw):
        """The workspace figure (the paper's Figs. 2-3): disks, path, the arm at several instants.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; by default a new figure.
        **kw
            Passed to ``armnav.present.figures.workspace`` (e.g. ``snapshots=6``).

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on.
        """
        from ..present import figures as plotting
        return plotting.workspace(self, ax=ax, **kw)

    def plot_angles(self, ax=None, **kw):
        """The joint angles over time (the paper's Fig. 4), switches marked.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; by default a new figure.
        **kw
            Passed to ``armnav.present.figures.angles``.

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on.
        """
        from ..present import figures as plotting
        return plotting.angles(self, ax=ax, **kw)

    def plot_lyapunov(self, **kw):
        """L_p of the active mode and the smallest margin over time (and the clearance with obstacles).

        Parameters
        ----------
        **kw
            Passed to ``armnav.present.figures.lyapunov``.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from ..present import figures as plotting
        return plotting.lyapunov(self, **kw)

    def save_figures(self, out_dir) -> list[Path]:
        """Write ``workspace.png``, ``angles.png`` and ``lyapunov.png`` to a folder.

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The folder; created if needed.

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        from ..present import figures as plotting
        return plotting.save_all(self, out_dir)


def _limit(v):
    return None if v is None else [float(x) for x in v] if isinstance(v, tuple) else float(v)


def _limit_text(v) -> str:
    return ", ".join(f"{x:g}" for x in v) if isinstance(v, tuple) else f"{v:g}"


class DenseOutput:
    """The run's dense output over its pieces (keeps only what it needs: a Result is pickled
    back from batch workers)."""

    def __init__(self, pieces):
        self.starts = np.array([t0 for _, _, t0 in pieces])
        self.end = float(pieces[-1][1].t[-1])
        self.denses = [seg.dense for _, seg, _ in pieces]
        self.n = pieces[0][1].y.shape[1]

    def __call__(self, times):
        times = np.atleast_1d(np.asarray(times, float))
        out = np.empty((times.size, self.n))
        piece = np.maximum(np.searchsorted(self.starts, times, side="right") - 1, 0)
        for i in np.unique(piece):   # one vectorised call per piece, not one per time
            sel = piece == i
            out[sel] = np.asarray(self.denses[i](times[sel])).reshape(self.n, -1).T
        return out
