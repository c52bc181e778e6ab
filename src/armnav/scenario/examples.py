"""The paper's example of Sec. VI (MATH.md section 7) as a scenario."""

from __future__ import annotations

import math

from .schema import Arm, Control, Landmark, Scenario, Simulation


def paper_example(**simulation) -> Scenario:
    """The example of Sec. VI (MATH.md section 7), with all disk radii 0.5 (the paper gives none).

    Parameters
    ----------
    **simulation
        Fields of [`Simulation`][armnav.scenario.schema.Simulation] to set (e.g. ``t_final=50``);
        by default ``t_final = 500`` and the defaults of the others.

    Returns
    -------
    Scenario
        Six links of 4.2 based at (5, 5), four landmarks, the target (4, 28.5), rule
        ``reach``; the same as ``examples/paper.toml``.

    Raises
    ------
    ScenarioError
        An invalid simulation setting.

    Examples
    --------
    >>> import armnav
    >>> sc = armnav.paper_example(t_final=50.0)
    >>> sc.target.center, sc.simulation.t_final
    ((4.0, 28.5), 50.0)
    """
    pi = math.pi
    lm = [((26.0, 10.0), 0.05), ((24.0, 17.0), 0.05), ((19.0, 23.0), 0.5), ((11.0, 27.0), 0.06)]
    return Scenario(
        arm=Arm(base=(5.0, 5.0), lengths=(4.2,) * 6,
                initial_angles=(pi / 2, -5 * pi / 6, 7 * pi / 9, -7 * pi / 9, 7 * pi / 9, -7 * pi / 9),
                link1_limit=pi / 7, joint_max=8 * pi / 9),
        landmarks=tuple(Landmark(c, 0.5, e, name=f"LM{i + 1}") for i, (c, e) in enumerate(lm)),
        target=Landmark((4.0, 28.5), 0.5, 0.06, name="target"),
        control=Control(xi=0.001, gain=0.05, tau=1e-5, switching="reach"),
        simulation=Simulation(**{"t_final": 500.0, **simulation}),
    )
