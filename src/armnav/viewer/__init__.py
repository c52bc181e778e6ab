"""The player of a run in a browser: `armnav view` (a local server with an editable page) and
`armnav run --html` (one self-contained report.html).

- :mod:`~armnav.viewer.payload`: a run as the frames the player draws (no math of its own);
- :mod:`~armnav.viewer.form`: the scenario's editable keys, read from :mod:`armnav.scenario.schema`;
- :mod:`~armnav.viewer.page`: the page (``static/``), inlined; ``write_report``;
- :mod:`~armnav.viewer.server`: the Starlette app, ``serve`` and ``Running`` (a background server);
- :mod:`~armnav.viewer.worker`: the child process that runs simulations under a wall-clock budget.

Only ``server`` and ``worker`` need the `view` extra (Starlette, uvicorn); reports need neither.
"""
