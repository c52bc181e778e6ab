"""The online controller: eq. (12) as a component for a real control loop.

``Controller(scenario).command(phi)`` takes *measured* joint angles and returns the joint
velocity command v = s * (-g * dL_p/dphi) (eqs. 11-12, with the speed-limit factor s and the
obstacle terms of MATH.md section 8 when the scenario has them), advancing its own mode p by
the scenario's switching rule (MATH.md section 5) as the end effector meets each landmark.

These are the same numbers as :func:`armnav.simulate`'s right-hand side: both come from
:func:`velocity_field`, the one place this module touches the math's internals. It uses the
compiled ``rhs_facts`` of the model's terms (``model.math``, the very function the compiled
integrator steps with) when the kernel implements the scenario, else the NumPy model of
:mod:`armnav.core.closed_loop` (the SciPy path's right-hand side).

Switching on samples: the simulator locates a switch instant by root-finding; an online
controller sees the rule's gap only at its samples, so it switches at the first sample at
or past the crossing (forward only, several at once if a sample is past several).
"""

from __future__ import annotations

import math

import numpy as np

from ..support.errors import ScenarioError
from .model import Model
from ..core.speed_limit import stall_speed
from ..core.switching import RULES, disk_gap, target_disk
from ..support.text import one_line

MOVING, REACHED, STALLED, OUTSIDE = "moving", "reached", "stalled", "outside"


def velocity_field(model: Model, scenario=None):
    """The right-hand side of every mode: ``field(phi, p) -> (v, |dX/dt|, min_k S_k, x, y)``.

    v (n,) is the joint velocity command of eq. (12) in mode p (1..h+1) within the speed
    limits: what ``simulate`` integrates. |dX/dt| is the end-effector speed it gives (eq. 2),
    min_k S_k the smallest joint-limit margin, with obstacles also min W_ik (> 0 inside D;
    when it is not, v is meaningless), (x, y) the end effector (eq. 1). Compiled (the
    integrator's own ``rhs_facts``) when ``scenario`` is given and the kernel implements it
    (``integrators.compiled.supports``), else the NumPy model of :mod:`armnav.core.closed_loop`.
    """
    if scenario is not None and _compiled_ok(scenario):
        return _compiled_field(model)
    return _numpy_field(model)


def _compiled_ok(scenario) -> bool:
    """Whether the compiled kernel implements the scenario (``integrators.compiled.supports``)."""
    from ..integrators.compiled import supports
    return supports(scenario) is None


def _compiled_field(model):
    """``model.math.rhs_facts``, the function the Rodas4 kernel steps with (every term of L_p,
    obstacles included, composed in :mod:`armnav.terms`). Its arguments are matched by name (the
    model's arrays and the kernel's work arrays), so a change of their order or a new work array
    cannot silently shift them."""
    import inspect
    compose = model.math
    n = model.n
    rhs = compose.rhs_facts
    names = list(inspect.signature(getattr(rhs, "py_func", rhs)).parameters)
    tp, toff = model.term_params
    pool = {"fixed": model.fixed, "jt": model.jt, "tp": tp, "toff": toff, "gain": model.gain,
            "vmax": np.zeros(0) if model.vmax is None else np.ascontiguousarray(model.vmax, dtype=float),
            "px": np.empty(n + 1), "py": np.empty(n + 1), "tj": np.zeros(n), "dtj": np.zeros(n),
            "gp": np.zeros((2, n + 1)), "jm": model.joint_max, "tau": model.tau}
    unknown = [a for a in names if a not in pool and a not in ("t", "q", "prm", "out")]
    if unknown:
        raise RuntimeError(f"the kernel's rhs_facts takes {unknown!r}, which the Controller does not know")
    templates = [[compose.mode_params(model, p) if a == "prm" else pool.get(a) for a in names]
                 for p in range(1, model.h + 2)]
    i_t, i_phi, i_out = names.index("t"), names.index("q"), names.index("out")
    px, py = pool["px"], pool["py"]

    def field(phi, p, t=0.0):
        out = np.empty(n)
        args = templates[p - 1].copy()
        args[i_t], args[i_phi], args[i_out] = float(t), phi, out
        smin, speed = rhs(*args)[:2]
        return out, speed, smin, px[n], py[n]
    return field


def _numpy_field(model):
    from ..core.closed_loop import ModeDynamics
    dyns = {}

    def field(phi, p, t=0.0):
        dyn = dyns.get(p)
        if dyn is None:
            dyn = dyns[p] = ModeDynamics(model, p)
        pts = model.chain.positions(phi)
        x, y = float(pts[-1, 0]), float(pts[-1, 1])
        smin = dyn.domain_margin(phi, t)   # joint-limit margins S_k and obstacle clearances W_ik
        if not smin > 0:
            return np.zeros(model.n), 0.0, smin, x, y
        v = dyn.velocity(phi, t)
        return v, float(np.linalg.norm(v @ model.chain.columns(pts, phi))), smin, x, y
    return field


class Controller:
    """The LbCS velocity controller of a scenario, for measured joint angles.

    ``command(phi, t=None)`` returns the joint velocity command (n,) for the angles phi (n,),
    after advancing the mode. ``mode`` is 1..h+1 (h+1: heading to the target); ``status`` is
    what the controller would report now: ``"reached"`` (every landmark visited, end effector
    in the target disk), ``"stalled"`` (the command's end-effector speed is below the stall
    speed, short of the mode's goal), ``"outside"`` (phi is outside the domain D, past a joint
    limit or inside an obstacle's safety disk: the command is then zero, since eq. (8) is not
    defined there) or ``"moving"``. ``switch_times``
    records the ``t`` of each switch; a command given no ``t`` counts as time the number of
    commands since the reset (0 for the first), so ``switch_times`` is always numbers, in
    order. ``reset()`` starts over
    in mode 1; the paper rule's X_0 is the end effector at the first command after a reset.

    Parameters
    ----------
    scenario : Scenario
        The arm, landmarks, target and controller parameters (its ``[simulation]`` table only
        gives the stall speed).
    compiled : bool, optional
        Use the compiled kernel's right-hand side (True) or the NumPy model (False); by
        default compiled whenever the kernel implements the scenario.

    Raises
    ------
    TypeError
        ``scenario`` is not a Scenario.
    ScenarioError
        ``compiled=True`` for a scenario the compiled kernel cannot run.

    Examples
    --------
    >>> import armnav
    >>> ctl = armnav.Controller(armnav.paper_example())
    >>> v = ctl.command(armnav.paper_example().arm.initial_angles, t=0.0)
    >>> v.shape, ctl.mode, ctl.status
    ((6,), 1, 'moving')
    """

    def __init__(self, scenario, *, compiled: bool | None = None):
        from ..scenario.schema import Scenario
        if not isinstance(scenario, Scenario):
            raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")
        self.scenario = scenario
        self.model = Model.from_scenario(scenario)
        use = _compiled_ok(scenario) if compiled is None else bool(compiled)
        if use and not _compiled_ok(scenario):
            raise ScenarioError("`compiled` = True, but the compiled kernel cannot run this scenario")
        self.compiled = use
        self._field = velocity_field(self.model, scenario if use else None)
        self.stall_speed = stall_speed(scenario, np.sum(self.model.lengths))   # times the timing's factor
        self.reset()

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def h(self) -> int:
        return self.model.h

    def reset(self) -> None:
        """Start over: mode 1, no switches; the next command fixes X_0 (rule ``paper``)."""
        self.mode = 1
        self.status = MOVING
        self.switch_times: list[float] = []
        self._commands = 0   # commands since the reset: the time of one given no `t`
        self.end_effector = None
        self.speed = math.nan
        self.margin = math.nan
        self._disks = None

    def command(self, phi, t: float | None = None) -> np.ndarray:
        """The joint velocity command for measured angles (eq. 12), after advancing the mode.

        Parameters
        ----------
        phi : array_like of float
            (n,) the measured joint angles (rad).
        t : float, optional
            The time of the measurement, recorded in ``switch_times`` when the mode advances,
            and where a moving obstacle is (default: the number of commands since the reset).

        Returns
        -------
        numpy.ndarray
            (n,) joint speeds (rad per unit time); zeros when phi is outside D.

        Raises
        ------
        ValueError
            ``phi`` is not real numbers, has the wrong shape or is not finite; ``t`` is not a
            finite number.
        """
        raw = np.asarray(phi) if not isinstance(phi, (str, bytes)) else None
        if raw is None or raw.dtype.kind not in "iuf":   # no strings, objects, complex or booleans
            raise ValueError(f"`phi` must be an array of {self.n} real numbers, got {one_line(repr(phi), 60)}")
        if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating))
                              or not math.isfinite(t)):
            raise ValueError(f"`t` must be a finite number or None, got {one_line(repr(t), 60)}")
        phi = np.ascontiguousarray(raw, dtype=float)
        if t is None:
            t = self._commands
        if phi.shape != (self.n,):
            raise ValueError(f"`phi` must have shape ({self.n},), got {phi.shape}")
        v, speed, smin, x, y = self._field(phi, self.mode, t)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"`phi` must be finite, got {phi.tolist()!r}")
        self._commands += 1
        if self._disks is None:   # the goal disks of modes 1..h+1, as gap = sign * (|X - c| - r)
            rule = RULES[self.scenario.control.switching](self.model, np.array([x, y]))
            self._disks = [rule.disk(p) for p in range(1, self.h + 1)] + [target_disk(self.model)]
        h = self.h
        switched = False
        while self.mode <= h and self._gap(self.mode, x, y) <= 0:   # forward only (eq. 9 / reach)
            self.mode += 1
            self.switch_times.append(float(t))
            switched = True
        if switched:
            v, speed, smin, x, y = self._field(phi, self.mode, t)
        self.end_effector, self.speed, self.margin = (x, y), float(speed), float(smin)
        if not smin > 0:
            self.status = OUTSIDE
            return np.zeros(self.n)
        goal = self._gap(self.mode, x, y)
        if self.mode == h + 1 and goal <= 0:
            self.status = REACHED
        elif speed < self.stall_speed and goal > 0:
            self.status = STALLED
        else:
            self.status = MOVING
        return v

    def _gap(self, p, x, y) -> float:
        cx, cy, r, sign = self._disks[p - 1]
        return disk_gap((x, y), (cx, cy), r, sign)

    def goal_gap(self) -> float:
        """How far the last command's end effector is from what the mode needs (<= 0: met)."""
        return self._gap(self.mode, *self.end_effector)
