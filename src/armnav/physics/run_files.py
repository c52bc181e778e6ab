"""The files a closed-loop run writes (summary.json, trajectory.csv, figures, animation), for
one arm's :class:`~armnav.physics.loop.PhysicsRun` and several arms'
:class:`~armnav.physics.arms_run.ArmsPhysicsRun` alike."""

from __future__ import annotations

from pathlib import Path

from ..support.files import write_text


class RunFiles:
    """What a closed-loop run writes, from its ``summary()`` and ``to_csv()`` (one arm's run and
    several arms')."""

    def summary_json(self) -> str:
        """summary.json's text: strict JSON (a non-finite number is null)."""
        from ..support.strict_json import dumps
        return dumps(self.summary(), indent=2) + "\n"

    def write_summary(self, path) -> None:
        write_text(path, self.summary_json())

    def write_csv(self, path) -> None:
        write_text(path, self.to_csv())

    def save_figures(self, out_dir) -> list[Path]:
        from . import figures
        return figures.save_all(self, out_dir)

    def animate(self, path, *, fps=None, duration=None, **kw):
        from ..present import animation
        return animation.animate(self, path, fps=animation.FPS if fps is None else fps,
                                 duration=animation.DURATION if duration is None else duration, **kw)
