import ast
import math
import multiprocessing.util
import os
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation


# -- the tiers (pyproject's markers) --------------------------------------------------------------
# A fresh Python interpreter costs ~0.5 s of CPU and about a second here just to import numpy,
# scipy and numba: a test that starts one (the `armnav` command, a `python -c` importing armnav,
# the viewer's worker, mkdocs, a spawned pool's workers), in its body or its fixtures, is `slow`
# and `process`. Checked on every run of every tier, without timing anything: the quick tier
# (`-m "not slow"`) cannot grow such a test.
_PYTHONS: list = []   # the interpreters started since the current test began
_popen_init = subprocess.Popen.__init__


def _is_python(args) -> bool:
    """Whether ``args`` starts a Python that imports what a test's process has: ``-m`` a module,
    a script, or ``-c`` code that imports armnav or is a spawned worker (multiprocessing's
    spawn_main re-imports the parent's modules). A library's own probe in ``-c`` (pyGLFW's, on
    mujoco's first import) and multiprocessing's resource tracker import next to nothing, and
    start once per process, whichever test comes first: they do not count."""
    argv = args.split() if isinstance(args, str) else [os.fsdecode(a) if isinstance(a, (bytes, os.PathLike)) else str(a)
                                                          for a in args]
    if not argv or not (argv[0] == sys.executable or os.path.basename(argv[0]).startswith("python")):
        return False
    if "-c" in argv[1:-1]:
        code = argv[argv.index("-c") + 1]
        return "armnav" in code or "spawn_main" in code
    return True


def _counting_init(self, args, *a, **k):
    if _is_python(args):
        _PYTHONS.append(args)
    _popen_init(self, args, *a, **k)


def _counting_spawn(path, args, passfds):   # multiprocessing's spawn and forkserver (Dask's workers)
    if _is_python(args):
        _PYTHONS.append(list(args))
    return _spawnv_passfds(path, args, passfds)


subprocess.Popen.__init__ = _counting_init
_spawnv_passfds = multiprocessing.util.spawnv_passfds
multiprocessing.util.spawnv_passfds = _counting_spawn


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _PYTHONS.clear()
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    marks = {m.name for m in item.iter_markers()}
    if call.when == "teardown" and _PYTHONS and not {"slow", "process"} <= marks and report.passed:
        report.outcome = "failed"
        report.longrepr = (f"{item.nodeid} started {len(_PYTHONS)} Python process(es) (first: "
                           f"{' '.join(map(str, list(_PYTHONS[0])[:4]))} ...): mark it slow and process "
                           f"(tests/conftest.py, pyproject's markers)")


@pytest.fixture(scope="session")
def paper():
    return armnav.paper_example()


@pytest.fixture(scope="session")
def paper_reach(paper):
    return armnav.simulate(paper)


@pytest.fixture(scope="session")
def paper_rule(paper):
    sc = paper.replace(control=Control(xi=0.001, gain=0.05, tau=1e-5, switching="paper"))
    return armnav.simulate(sc)


@lru_cache(maxsize=None)
def parsed(path: Path) -> ast.Module:
    """A source file's tree, parsed once per session: the static checks (tests/test_layering.py,
    tests/test_one_owner.py) only read the trees."""
    return ast.parse(path.read_text(), str(path))


_WALKED: dict[int, tuple] = {}


def walk(node) -> tuple:
    """ast.walk(node) as a tuple, walked once per node of a tree from parsed() (which keeps the
    trees, hence their ids, for the session)."""
    key = id(node)
    if key not in _WALKED:
        _WALKED[key] = tuple(ast.walk(node))
    return _WALKED[key]


def random_arm_model(rng, n):
    """A random valid arm (as a Model) with random landmarks, for math checks."""
    from armnav.run.model import Model
    theta = rng.uniform(0.1, 0.6)
    jm = rng.uniform(1.5, 3.0, n - 1)
    phi = np.empty(n)
    phi[0] = rng.uniform(theta + 0.1, math.pi - theta - 0.1)
    phi[1:] = rng.uniform(-0.9, 0.9, n - 1) * jm
    h = int(rng.integers(0, 4))
    return Model(base=rng.uniform(-5, 5, 2), lengths=rng.uniform(0.5, 3.0, n), theta=theta, joint_max=jm,
                 tau=rng.uniform(1e-5, 1e-2, n + 1), gain=rng.uniform(0.01, 0.2, n), xi=rng.uniform(1e-3, 1),
                 centers=rng.uniform(-8, 8, (h + 1, 2)), radii=rng.uniform(0.1, 1, h + 1),
                 eta=rng.uniform(0.01, 1, h + 1), phi0=phi)


def obstacles_near(rng, pts, m):
    """m obstacle disks near the arm's joints pts (k, 2), so that the terms matter, but clear of
    every link: (centres, radii) as lists."""
    from armnav.core.clearance import distances
    centers, radii = [], []
    while len(centers) < m:
        c = pts[rng.integers(0, len(pts))] + rng.uniform(-3, 3, 2)
        d = float(np.min(distances(pts, c[None])))
        if d > 0.2:
            centers.append(c)
            radii.append(rng.uniform(0.1, 0.9) * d)
    return centers, radii


def random_scenario(rng, n=None, t_final=3.0, switching="reach"):
    """A random valid scenario: landmarks placed where the arm can reach, at increasing distance."""
    n = int(rng.integers(2, 7)) if n is None else n
    lengths = rng.uniform(1.0, 3.0, n)
    theta = rng.uniform(0.2, 0.5)
    jm = rng.uniform(2.0, 3.0)
    phi = [rng.uniform(theta + 0.2, math.pi - theta - 0.2)] + list(rng.uniform(-0.8, 0.8, n - 1) * jm)
    arm = Arm(base=(0.0, 0.0), lengths=tuple(lengths), initial_angles=tuple(phi), link1_limit=theta, joint_max=jm)
    total = float(np.sum(lengths))
    x0 = np.array(Scenario.start_point.__get__(_Stub(arm))())
    centers = []
    h = int(rng.integers(0, 3))
    for _ in range(h + 1):
        inner = max(0.0, 2 * float(np.max(lengths)) - total)
        r = rng.uniform(max(0.3 * total, 1.1 * inner), 0.85 * total)
        a = rng.uniform(0.25 * math.pi, 0.75 * math.pi)
        centers.append(np.array([r * math.cos(a), r * math.sin(a)]))
    centers.sort(key=lambda c: float(np.hypot(*(c - x0))))
    disks = [Landmark(tuple(c), 0.3, float(rng.uniform(0.05, 0.5))) for c in centers]
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return Scenario(arm=arm, landmarks=tuple(disks[:-1]), target=disks[-1],
                            control=Control(xi=0.01, gain=float(rng.uniform(0.01, 0.1)), tau=1e-4,
                                            switching=switching),
                            simulation=Simulation(t_final=t_final))


class _Stub:
    def __init__(self, arm):
        self.arm = arm


def run_cli(argv, capsys):
    """`armnav argv` in this process: (exit code, stdout, stderr). argparse's own errors exit
    from parse_args (SystemExit), as the command would; the real entry point is tests/test_cli.py's."""
    from armnav.cli.commands import main
    capsys.readouterr()
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def second_run_raises(monkeypatch):
    """Patch simulate (in the driver and the batch path) so that the second scenario it sees
    always raises ValueError(message), whichever path runs it; call it with the message."""
    from importlib import import_module   # not armnav.simulate, which is the function

    def patch(message):
        real = import_module("armnav.run.driver").simulate
        seen = []

        def flaky(sc, **kw):
            if sc not in seen:
                seen.append(sc)
            if seen.index(sc) == 1:
                raise ValueError(message)
            return real(sc, **kw)
        monkeypatch.setattr(import_module("armnav.run.driver"), "simulate", flaky)
        monkeypatch.setattr(import_module("armnav.studies.batch"), "simulate", flaky)
    return patch
