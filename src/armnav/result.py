"""The result of a run: arrays, a status with a sentence, the proof checks, and writers.

Computing stays apart from plotting: ``Result.plot_*`` hand off to :mod:`armnav.plotting`,
which imports matplotlib only when called.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .files import write_text
from .kinematics import joint_positions
from .scenario import landmark_label
from .lyapunov import joint_velocity_many, lyapunov_many
from .speed_limit import limited_velocity_many
from .switching import target_gap

from .status import STATUSES, Status, message as _message  # noqa: F401  (STATUSES re-exported)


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
class Result:
    """What [`simulate`][armnav.simulate.simulate] returns: the samples, the outcome and the proof checks.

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
        The peak max_i abs(dphi_i/dt) over the integrator's steps (rad per unit time).
    clearance : numpy.ndarray or None, default None
        With obstacles: (k,) the smallest distance from any link to any obstacle's boundary.
    min_clearance : float or None, default None
        With obstacles: the minimum of ``clearance`` over the run.
    clearance_kept : bool, default True
        Every link stayed outside every obstacle's safety disk (radius + safety).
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
    clearance: np.ndarray | None = field(default=None, repr=False)
    min_clearance: float | None = field(default=None, metadata=_IN_SUMMARY)
    clearance_kept: bool = field(default=True, metadata=_IN_SUMMARY)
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
        from .chain import BY_NAME, state_names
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
    def joint_speed_limit(self):
        """The scenario's max_joint_speed (a number, a list, or None)."""
        return _limit(self.scenario.control.max_joint_speed)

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
        from .strict_json import finite_or_none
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
            f"time to target: {'never' if self.time_to_target is None else f'{self.time_to_target:.6g}'}",
            f"min margin:    {self.min_margin:.6g} ({'D kept' if self.domain_kept else 'D BROKEN'})",
            f"L_p non-increasing in every mode: {proof}",
            f"peak joint speed: {self.max_joint_speed:.6g} rad/s"
            + ("" if self.scenario.control.max_joint_speed is None
               else f" (limit {_limit_text(self.scenario.control.max_joint_speed)})"),
        ]
        if self.min_clearance is not None:
            lines.append(f"min clearance: {self.min_clearance:.6g} from the nearest obstacle "
                         f"({'kept' if self.clearance_kept else 'OBSTACLE HIT'})")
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
        from .strict_json import dumps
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
        from . import export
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
            Passed to ``armnav.animation.animate`` (e.g. ``progress=True``).

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        from . import animation
        return animation.animate(self, path, fps=animation.FPS if fps is None else fps,
                                 duration=animation.DURATION if duration is None else duration, **kw)

    def plot_workspace(self, ax=None, **kw):
        """The workspace figure (the paper's Figs. 2-3): disks, path, the arm at several instants.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; by default a new figure.
        **kw
            Passed to ``armnav.plotting.workspace`` (e.g. ``snapshots=6``).

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on.
        """
        from . import plotting
        return plotting.workspace(self, ax=ax, **kw)

    def plot_angles(self, ax=None, **kw):
        """The joint angles over time (the paper's Fig. 4), switches marked.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Where to draw; by default a new figure.
        **kw
            Passed to ``armnav.plotting.angles``.

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on.
        """
        from . import plotting
        return plotting.angles(self, ax=ax, **kw)

    def plot_lyapunov(self, **kw):
        """L_p of the active mode and the smallest margin over time (and the clearance with obstacles).

        Parameters
        ----------
        **kw
            Passed to ``armnav.plotting.lyapunov``.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from . import plotting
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
        from . import plotting
        return plotting.save_all(self, out_dir)


def _limit(v):
    return None if v is None else [float(x) for x in v] if isinstance(v, tuple) else float(v)


def _limit_text(v) -> str:
    return ", ".join(f"{x:g}" for x in v) if isinstance(v, tuple) else f"{v:g}"


# -- building a result from the driver's pieces -------------------------------------------

def _margins_all(model, phi):
    """min_k S_k for every row of phi (k, n) -> (k,): the margins the integrators enforce
    (``terms.joint_limits``, any chain)."""
    from .lyapunov import margins_min_many
    return margins_min_many(model, phi)


def _samples(pieces, t_eval):
    """Concatenate the pieces; a boundary sample belongs to the piece that starts there."""
    ts, ys, ms = [], [], []
    last = len(pieces) - 1
    for i, (p, seg, t0) in enumerate(pieces):
        t1 = float(seg.t[-1])
        if t_eval is None:
            keep = slice(None) if i == last else slice(0, -1)
            ts.append(seg.t[keep]); ys.append(seg.y[keep])
        else:
            sel = t_eval[(t_eval >= t0) & ((t_eval <= t1) if i == last else (t_eval < t1))]
            if sel.size == 0:
                continue
            ts.append(sel); ys.append(np.atleast_2d(np.asarray(seg.dense(sel)).T.reshape(sel.size, -1)))
        ms.append(np.full(len(ts[-1]), p))
    return np.concatenate(ts), np.concatenate(ys), np.concatenate(ms).astype(int)


def _step_facts(model, pieces):
    """The integrator's per-step facts (x, y, L_p, |dX/dt|, max |v_i|) for the samples of
    ``_samples(pieces, None)``, or None unless every piece has them (the compiled path) and
    they mean what the NumPy functions compute (the kernel evaluates the same functions of
    :mod:`armnav.terms.compose`; with speed limits its |dX/dt| and max |v_i| are those of the
    limited velocity, as here)."""
    if any(seg.facts is None for _, seg, _ in pieces):
        return None
    last = len(pieces) - 1
    return np.concatenate([seg.facts if i == last else seg.facts[:-1] for i, (_, seg, _) in enumerate(pieces)])


def _joint_speeds(model, phi, mode):
    """max_i |dphi_i/dt| from the right-hand side of the active mode at every row. (k,)."""
    v = limited_velocity_many(joint_velocity_many(model, mode, phi), model.vmax)
    return np.max(np.abs(v), axis=1)


def _clearances(scenario, model, phi):
    """Per sample: the distance from the arm to the nearest obstacle boundary, min_ik (d_ik - r_k),
    and the margin to the nearest safety disk, min_ik (d_ik - r_k - safety_k) (> 0 iff all
    W_ik > 0). phi (k, n) -> (k,), (k,).
    """
    from .terms.obstacles import clearances_many
    radius = np.array([ob.radius for ob in scenario.obstacles], float)
    return clearances_many(np.ascontiguousarray(phi, dtype=float), model.base, model.fixed, model.jt,
                           model.obstacle_centers, radius, model.obstacle_radii - radius)


def _lyapunov_values(model, phi, mode):
    return lyapunov_many(model, mode, phi)


def _lyapunov_check(lyap, mode, rtol=0.0, noise=None):
    """Largest rise of L between consecutive samples j, j+1 of the same mode, relative to L_j,
    among the rises that the integration does not explain: only a rise above rtol |L_j| +
    noise(j) counts (0.0 if none does). ``noise(j)`` (indices -> array) is the change of L the
    integrator's accepted local error can cause at step j+1 (:func:`_tolerance_noise`). NaN when
    L is not finite somewhere: the check never passes on NaN."""
    lyap = np.asarray(lyap, float)
    if not np.all(np.isfinite(lyap)):
        return float("nan")
    j = np.flatnonzero(mode[1:] == mode[:-1])
    j = j[lyap[j + 1] - lyap[j] > rtol * np.abs(lyap[j])]
    if j.size and noise is not None:
        j = j[lyap[j + 1] - lyap[j] > rtol * np.abs(lyap[j]) + noise(j)]
    if j.size == 0:
        return 0.0
    return float(np.max((lyap[j + 1] - lyap[j]) / np.maximum(np.abs(lyap[j]), 1e-300)))


def _tolerance_noise(model, phi, mode, rtol, atol):
    """noise(j): how much L_p can rise from step j to j+1 by the local error the integrator
    accepted there, so that a smaller rise is no evidence against dL_p/dt <= 0.

    The step is accepted when the error e satisfies sum_i (e_i / sc_i)^2 <= n, with
    sc_i = atol + rtol max(|phi_j,i|, |phi_j+1,i|) (the RMS norm of Rodas and SciPy). Over that
    ellipsoid the first-order change g.e of L_p (g = grad L_p = -v / gain, eqs. 11-12) is largest
    at e* = sqrt(n) sc^2 g / |sc g|; noise is max |L_p(phi_j+1 +- e*) - L_p(phi_j+1)|, which
    holds the second-order part along e* too (near the target, where g -> 0 and L_p ~ 1e-23,
    that part is all there is). Evaluated only at the few steps that rose (O(n) each)."""
    def noise(j):
        y, p = phi[j + 1], mode[j + 1]
        sc = atol + rtol * np.maximum(np.abs(phi[j]), np.abs(y))
        g = -joint_velocity_many(model, p, y) / model.gain
        norm = np.sqrt(np.sum((sc * g) ** 2, axis=1))[:, None]
        n = y.shape[1]
        safe = np.where(norm > 0, norm, 1.0)
        e = np.where(norm > 0, np.sqrt(n) * sc * sc * g / safe, sc)
        lp = lyapunov_many(model, p, y)
        return np.maximum(np.abs(lyapunov_many(model, p, y + e) - lp), np.abs(lyapunov_many(model, p, y - e) - lp))
    return noise


class _Dense:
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


SLOW_FACTOR = 10.0   # a mode whose peak end-effector speed stays below this x stall_speed is "slow"
LIMIT_FACTOR = 1e-3  # a joint speed limit that cuts the command below this fraction "holds it back"


def _mode_peak_speed(model, p, phi, mode, facts, t_stop) -> float:
    """The end effector's peak speed in mode p up to the stall (from the integrator's per-step
    facts when it has them, else from the right-hand side at up to 200 of the samples)."""
    from .dynamics import ModeDynamics
    sel = np.flatnonzero(mode == p)
    if facts is not None and len(facts) == len(mode):
        return float(np.max(facts[sel, 3])) if sel.size else 0.0
    if sel.size > 200:
        sel = sel[np.linspace(0, sel.size - 1, 200).astype(int)]
    dyn = ModeDynamics(model, p)
    return max((dyn.end_effector_speed(phi[k]) for k in sel), default=0.0)


def _stall_reason(model, p, x_end, phi_end, *, peak_speed=None, v_stall=None) -> str:
    """A likely cause of a stall, for the message: the target (every L_p vanishes there), an
    arm that is slow rather than stuck (a tight joint speed limit, or units that make every
    speed small against ``stall_speed``), a joint at its limit, or a local minimum of L_p."""
    from .dynamics import constraint_name
    from .lyapunov import joint_margins, joint_velocity
    from .speed_limit import speed_scale
    if p <= model.h and target_gap(model, x_end) <= 0 and model.attractor == "target":
        return _message("stall_target")
    phi_end = np.asarray(phi_end, float)
    if model.vmax is not None:
        v = joint_velocity(model, p, phi_end)
        s, a = speed_scale(v, model.vmax)
        if a >= 0 and s < LIMIT_FACTOR:
            return _message("stall_held_back", joint=a + 1, asked=abs(v[a]), limit=model.vmax[a])
    if peak_speed is not None and v_stall is not None and peak_speed < SLOW_FACTOR * v_stall:
        return _message("stall_slow", peak=peak_speed, p=p, v_stall=v_stall)
    s = joint_margins(model, phi_end)
    k = int(np.argmin(s))
    if s[k] < 0.05:
        joint, name = constraint_name(k, model)
        return _message("stall_joint_limit", joint=joint, name=name, margin=s[k])
    if peak_speed is None:
        return _message("stall_local_minimum_bare", p=p)
    return _message("stall_local_minimum", p=p, peak=peak_speed)


def _nonfinite(t, phi, lyap, x) -> str | None:
    """A message if the state, L_p or the end effector is not finite anywhere (float64
    overflow), else None: such a run is ``failed``, never reached, stalled or timed out."""
    ok = np.isfinite(phi).all(axis=1) & np.isfinite(lyap)
    if ok.all() and np.isfinite(x).all():
        return None
    k = int(np.argmin(ok)) if not ok.all() else 0
    return _message("failed_nonfinite", t=t[k])


def failed_result(scenario, method: str, message: str, error: str | None = None) -> Result:
    """The Result of a run that raised before it could finish: status ``failed`` with the
    message, one sample at t = 0 (the initial state). :func:`armnav.simulate_many` puts it in
    the run's place, so one bad run does not sink a batch."""
    from .model import Model
    model = Model.from_scenario(scenario)
    phi = model.phi0[None, :].copy()
    x = model.chain.positions(phi)[:, -1, :]
    mode = np.ones(1, int)
    with np.errstate(all="ignore"):
        lyap = _lyapunov_values(model, phi, mode)
    margin = _margins_all(model, phi)
    from types import SimpleNamespace
    seg = SimpleNamespace(t=np.zeros(1), y=phi, dense=lambda t, _y=phi[0]: _y.copy())
    return Result(scenario=scenario, status=Status.FAILED, message=message, t=np.zeros(1), angles=phi,
                  end_effector=x, mode=mode, lyapunov=lyap, margin=margin, switch_times=[], time_to_target=None,
                  min_margin=float(margin[0]), domain_kept=bool(margin[0] > 0), lyapunov_nonincreasing=True,
                  lyapunov_max_rise=0.0, lyapunov_tolerance=0.0, method=method, nfev=0,
                  dense=_Dense([(1, seg, 0.0)]), error=error)


def assemble(scenario, model, rule, method, pieces, t_eval, switch_times, entries, *, stall, failure,
             nfev, njev, v_stall, lyapunov_rtol, tolerances=None) -> Result:
    t, phi, mode = _samples(pieces, t_eval)
    base, lengths = model.base, model.lengths
    facts = _step_facts(model, pieces)
    if facts is not None and t_eval is None:
        x, lyap = np.ascontiguousarray(facts[:, :2]), facts[:, 2].copy()
    else:
        x = model.chain.positions(phi)[:, -1, :]
        lyap = _lyapunov_values(model, phi, mode)
    margin = _margins_all(model, phi)
    # the proof checks run on the integrator's own steps, whatever t_eval asked for
    t_nat, phi_nat, mode_nat = _samples(pieces, None) if t_eval is not None else (t, phi, mode)
    if t_eval is None:
        lyap_nat = lyap
    else:
        lyap_nat = facts[:, 2] if facts is not None else _lyapunov_values(model, phi_nat, mode_nat)
    margin_nat = _margins_all(model, phi_nat) if t_eval is not None else margin
    rtol, atol = tolerances if tolerances is not None else (0.0, 0.0)
    rise = _lyapunov_check(lyap_nat, mode_nat, lyapunov_rtol,
                           None if tolerances is None else _tolerance_noise(model, phi_nat, mode_nat, rtol, atol))
    min_margin = float(min(np.min(margin_nat), np.min(margin) if margin.size else np.inf))
    domain_kept = min_margin > 0
    peak_speed = float(np.max(facts[:, 4] if facts is not None else _joint_speeds(model, phi_nat, mode_nat)))
    clearance, min_clearance, clearance_kept = None, None, True
    if model.m:
        clearance, safe = _clearances(scenario, model, phi)
        gap_nat, safe_nat = _clearances(scenario, model, phi_nat) if t_eval is not None else (clearance, safe)
        min_clearance = float(min(np.min(gap_nat), np.min(clearance) if clearance.size else np.inf))
        clearance_kept = bool(min(np.min(safe_nat), np.min(safe) if safe.size else np.inf) > 0)
    h = model.h
    t_end = float(t_nat[-1])
    x_end = facts[-1, :2].copy() if facts is not None else model.chain.positions(phi_nat[-1])[-1]
    p_end = int(mode_nat[-1])
    ttt = min(entries) if entries else None
    stall_info = None
    if failure is None:
        failure = _nonfinite(t_nat, phi_nat, lyap_nat, x)
    if failure is not None:
        status, message = Status.FAILED, failure
    elif stall is not None:
        t_s, p, gap = stall
        status = Status.STALLED
        c = model.centers[p - 1]
        name = landmark_label(scenario, p) if p <= h else None
        where = f"landmark {name} at ({c[0]:g}, {c[1]:g})" if p <= h else f"the target at ({c[0]:g}, {c[1]:g})"
        need = rule.describe(p, name) if p <= h else "entering the target disk"
        dist = float(np.hypot(*(x_end - c)))
        message = _message("stalled", p=p, t_stall=t_s, x=x_end[0], y=x_end[1], gap=gap, need=need,
                           where=where, dist=dist)
        peak = _mode_peak_speed(model, p, phi_nat, mode_nat, facts, t_s)
        why = _stall_reason(model, p, x_end, phi_nat[-1], peak_speed=peak, v_stall=v_stall)
        if why:
            message += f" ({why})"
        stall_info = {"mode": p, "t": float(t_s), "gap": float(gap), "distance": dist,
                      "landmark": p if p <= h else None, "speed_threshold": float(v_stall), "reason": why}
    else:
        inside = target_gap(model, x_end) <= 0
        d_t = float(np.hypot(*(x_end - model.target)))
        if p_end == h + 1 and inside:
            status = Status.REACHED
            via = f"through all {h} landmarks" if h else "(no landmarks)"
            message = _message("reached", via=via, t_in=ttt, dist=d_t, t_end=t_end)
        else:
            status = Status.TIMEOUT
            if p_end == h + 1:
                message = _message("timeout_target", t_end=t_end, p=p_end, gap=target_gap(model, x_end))
            else:
                c = model.centers[p_end - 1]
                name = landmark_label(scenario, p_end)
                message = _message("timeout_landmark", t_end=t_end, p=p_end, gap=rule.gap(p_end, x_end),
                                   need=rule.describe(p_end, name), name=name, cx=c[0], cy=c[1])
    ok = rise <= lyapunov_rtol
    if not ok:
        message += _message("bug_lyapunov", rise=rise)
    if not domain_kept:
        message += _message("bug_domain", margin=min_margin)
    if not clearance_kept:
        message += _message("bug_clearance", clearance=min_clearance)
    return Result(scenario=scenario, status=status, message=message, t=t, angles=phi, end_effector=x,
                  mode=mode, lyapunov=lyap, margin=margin, switch_times=list(map(float, switch_times)),
                  time_to_target=ttt, min_margin=min_margin, domain_kept=domain_kept,
                  lyapunov_nonincreasing=ok, lyapunov_max_rise=rise, lyapunov_tolerance=lyapunov_rtol,
                  method=method, nfev=nfev, njev=njev, stall=stall_info, dense=_Dense(pieces),
                  max_joint_speed=peak_speed, clearance=clearance, min_clearance=min_clearance,
                  clearance_kept=clearance_kept)
