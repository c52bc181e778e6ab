"""Exceptions and warnings. Input errors subclass ValueError so callers can catch either."""

from __future__ import annotations


class ScenarioError(ValueError):
    """Invalid input: the message names the field and the value it got.

    Raised before any work by every constructor and loader of a scenario, by
    [`simulate`][armnav.run.driver.simulate] for invalid options, and by the command line
    (which prints it in one line and exits with 2). A ``ValueError``.

    Examples
    --------
    >>> import armnav
    >>> try:
    ...     armnav.paper_example(t_final=-1.0)
    ... except armnav.ScenarioError as exc:
    ...     print(exc)
    `simulation.t_final` must be > 0, got -1.0
    """


class DomainError(RuntimeError):
    """A fixed-step integrator would leave the domain D (some S_k <= 0).

    The paper's RK4 raises it rather than return a trajectory that crossed a joint limit.

    Parameters
    ----------
    message : str
        What happened and what to change.
    t : float
        The time at which the step would have left D.
    joint : int
        The joint (1-based) whose limit the step would break.
    constraint : str
        The margin it would break, e.g. ``"S_4 = phimax_3 - |phi_3|"``.

    Examples
    --------
    >>> import armnav
    >>> try:
    ...     armnav.simulate(armnav.paper_example(), method="rk4", dt=0.01)
    ... except armnav.DomainError as exc:
    ...     print(exc.t, exc.joint, exc.constraint)
    0.01 3 S_4 = phimax_3 - |phi_3|
    """

    def __init__(self, message: str, *, t: float, joint: int, constraint: str):
        super().__init__(message)
        self.t = t
        self.joint = joint
        self.constraint = constraint


class OrderingWarning(UserWarning):
    """The landmarks break Def. 3's ordering delta_1 < ... < delta_{h+1}.

    A warning with rule ``reach``, which does not need the ordering (with rule ``paper`` the
    same is a [`ScenarioError`][armnav.support.errors.ScenarioError]).

    Examples
    --------
    >>> import armnav, warnings
    >>> sc = armnav.paper_example()
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     _ = sc.replace(landmarks=sc.landmarks[::-1])
    >>> caught[0].category is armnav.OrderingWarning
    True
    """


class OutputError(OSError):
    """An output that cannot be written (a folder that is a file, no permission, a name too
    long, a full disk...): the message names the path and the reason, in one line."""

    @classmethod
    def from_os(cls, exc: OSError, path) -> "OutputError":
        if isinstance(exc, OutputError):
            return exc
        import re
        from .text import path as show
        reason = exc.strerror or type(exc).__name__
        where = exc.filename if exc.filename is not None else path
        where = re.sub(r"/\.armnav-stage-[^/]+/", "/", str(where))   # the file's final place, not its staging
        return cls(exc.errno, f"cannot write {show(where)}: {reason}")

    def __str__(self) -> str:
        return self.strerror or super().__str__()


# -- repeated warnings, folded --------------------------------------------------------------
# Each OrderingWarning names its own landmarks, so Python's once-per-place filter shows them all
# (loading 400 scenarios printed 400). Shown warnings of these categories are folded: the first
# of each category in a process is printed, the rest counted, and one line at exit says how many
# were not shown. Recording (warnings.catch_warnings(record=True), pytest) still sees every one;
# the command line folds its own record the same way (cli._flush).
FOLDED = (OrderingWarning,)
_counts: dict[type, int] = {}


def warning_counts() -> dict[str, int]:
    """How many warnings of each folded category this process has shown or folded, by name."""
    return {c.__name__: n for c, n in _counts.items()}


def folded_line(category: type, more: int) -> str:
    """The one line that stands for ``more`` warnings of ``category`` not shown."""
    return f"{more} more {category.__name__}{'s' * (more != 1)} like it not shown"


def _install_folding() -> None:
    import atexit
    import sys
    import warnings
    shown = warnings.showwarning

    def showwarning(message, category, filename, lineno, file=None, line=None):
        if isinstance(category, type) and issubclass(category, FOLDED):
            _counts[category] = _counts.get(category, 0) + 1
            if _counts[category] > 1:
                return
        shown(message, category, filename, lineno, file, line)

    def report():
        for category, n in _counts.items():
            if n > 1:
                print(f"armnav: {folded_line(category, n - 1)} (the first is above)", file=sys.stderr)

    warnings.showwarning = showwarning
    atexit.register(report)


_install_folding()
