"""Loading a scenario: its own tables (:mod:`armnav.scenario.schema`) and every other table the
file carries ([physics], [sweep], [tune]), each checked by the reader of the command that uses
it, so that every command gives a file the same verdict (``armnav run`` refuses the
[physics] that ``armnav physics`` would). This sits above those readers, which look at a
scenario: the scenario module itself never imports them.
"""

from __future__ import annotations

from pathlib import Path

from .schema import Scenario
from .parser import parse
from ..support.tomlfile import read_tables


def from_dict(data: dict) -> Scenario:
    """Build and validate a scenario from the nested tables of a scenario file.

    Parameters
    ----------
    data : dict
        The parsed TOML (``tomllib.loads``): tables ``arm``, ``target``, ``control``,
        ``simulation`` and optionally ``landmarks`` and ``obstacles`` (lists of tables);
        ``physics``, ``sweep`` and ``tune`` are checked by their own readers and kept in
        ``Scenario.tables``. The keys are on the *Scenario files* page.

    Returns
    -------
    Scenario
        The validated scenario; angles in radians whatever ``angle_unit`` said.

    Raises
    ------
    ScenarioError
        An unknown or missing key or table, a wrong type, or any check of the scenario.

    Examples
    --------
    >>> import armnav
    >>> data = armnav.paper_example().to_dict()
    >>> armnav.from_dict(data).arm.n
    6
    >>> data["control"]["gian"] = 0.1
    >>> armnav.from_dict(data)
    Traceback (most recent call last):
    ...
    armnav.support.errors.ScenarioError: unknown key `control.gian` (known: ...)
    """
    from .arms import is_arms_table, parse_arms
    if is_arms_table(data):   # several arms (MATH.md section 11)
        sc = parse_arms(data)
        if "sweep" in sc.tables:   # as check_tables: every command gives the file the same verdict
            from .sampling import SweepSpec
            SweepSpec.from_table(sc.tables["sweep"]).check(sc)
        # [physics] is of one arm (its command refuses [[arms]]), but a bad value in it is bad
        # input here too, as in a one-arm file: the table's own checks
        if "physics" in sc.tables:
            from .physics_table import PhysicsSpec
            PhysicsSpec.from_table(sc.tables["physics"])
        if "tune" in sc.tables:   # its ranges name every arm's parameters (arm<a>_gain, ...)
            from .tune_table import TuneSpec
            TuneSpec.from_table(sc.tables["tune"]).space(sc)
        return sc
    sc = parse(data)
    check_tables(sc)
    return sc


RESOLVE_MAX_LINKS = 2000   # past this, [physics]'s derived numbers are checked by `armnav physics` alone


def check_tables(sc: Scenario) -> None:
    """The scenario's other tables, each checked by the reader of the command that uses it, so
    that every command gives a file the same verdict (``armnav run`` refuses the [physics]
    that ``armnav physics`` would)."""
    if "physics" in sc.tables:
        from .physics_table import PhysicsSpec, resolve
        spec = PhysicsSpec.from_table(sc.tables["physics"])
        spec.check(sc.arm.n)            # list lengths against the arm
        if sc.arm.n <= RESOLVE_MAX_LINKS:   # the derived masses, inertia and torques (O(n^2) memory)
            resolve(spec, sc)
    if "sweep" in sc.tables:
        from .sampling import SweepSpec
        SweepSpec.from_table(sc.tables["sweep"]).check(sc)
    if "tune" in sc.tables:
        from .tune_table import TuneSpec
        TuneSpec.from_table(sc.tables["tune"]).space(sc)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file; its keys are on the *Scenario files* page.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        The file cannot be read, is not valid TOML, or fails a check (the message names the
        key and the value).

    Examples
    --------
    >>> import armnav, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "paper.toml"
    >>> _ = path.write_text(armnav.paper_example().to_toml())
    >>> armnav.load_scenario(path) == armnav.paper_example()
    True
    """
    return from_dict(read_tables(path))


