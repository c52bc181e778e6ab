"""Sweeps: many seeded variations of one scenario, on this machine or a Dask cluster.

:func:`run_sweep` draws the variations (:mod:`armnav.scenario.sampling`) as it hands them out, runs
them in chunks on an executor (a bounded number in flight), and writes ``sweep.csv`` (one row per run, in run order),
``summary.json`` (success rate with a 95% Wilson interval, time-to-target quantiles) and two
figures. Rows are appended as soon as they and every row before them are done, so a sweep
stopped by Ctrl-C or SIGTERM keeps its finished prefix in ``sweep.csv``. Nothing written depends
on the executor or on wall-clock time: the same seed gives the same files.

Executors (:func:`open_executor`, over :mod:`armnav.studies.executor`, which owns every process pool):
``None`` runs on this machine's cores in worker processes (in this process when
``workers == 1``); ``"local"`` starts a Dask ``LocalCluster``; any other string is the address
of a Dask scheduler. Each task is a chunk of runs, simulated by :func:`simulate_chunk`, which
uses ``armnav.simulate_many`` (the batch path).
"""

from __future__ import annotations

import csv
import itertools
import signal
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from ..support import checks, interrupts
from . import executor
from ..scenario import sampling
from ..support.errors import ScenarioError
from ..support.text import short
from .executor import MAX_CHUNK, MAX_WALL_S, RunTimeout, wall_budget  # noqa: F401  (RunTimeout re-exported)
from ..support.files import write_json
from ..present.output_folders import OutputFolder, check_folder
from ..support.status import STATUSES
from ..scenario.schema import Scenario, expand
from ..support.stats import QUANTILES, Z95, quantiles, wilson_interval  # noqa: F401  (re-exported)

OUTCOME_COLUMNS = ["status", "time_to_target", "min_margin", "landmarks_visited", "n_evaluations", "error"]


# -- one run's outcome, and running chunks of runs ----------------------------------------

@dataclass(frozen=True)
class Outcome:
    """What a sweep keeps of a run (a Result without its arrays: cheap to send back).

    ``error`` is set (and ``status`` is "failed") when the simulation raised instead of
    returning: one broken run must not end a sweep of thousands.
    """

    status: str
    time_to_target: float | None
    min_margin: float | None
    landmarks_visited: int
    n_evaluations: int
    error: str | None = None
    arms: tuple = ()   # of several arms: each arm's own outcome (its evaluations: 0, the run's are shared)

    @classmethod
    def from_result(cls, r) -> "Outcome":
        """Of several arms: reached when every arm reached, the time the last one entered its
        target, the smallest margin of any arm, the landmarks passed summed over the arms; and
        each arm's outcome in ``arms`` (its record's: a one-arm result, evaluations 0)."""
        arms = tuple(cls.from_result(rec) for rec in r.arms) if r.n_arms > 1 else ()
        return cls(r.status, None if r.time_to_target is None else float(r.time_to_target),
                   float(r.min_margin), r.landmarks_visited, int(r.nfev), getattr(r, "error", None), arms)

    @classmethod
    def from_error(cls, exc: BaseException) -> "Outcome":
        return cls("failed", None, None, 0, 0, f"{type(exc).__name__}: {exc}".replace("\n", " "))

    @property
    def reached(self) -> bool:
        return self.status == "reached"


RUN_TIMEOUT = 120.0   # seconds of wall clock per run (its max_wall_s) before it is recorded as failed
MAX_RUN_TIMEOUT = MAX_WALL_S
_budget = wall_budget   # the backstop behind each run's max_wall_s (a test turns it off)


def _simulate_one(scenario, timeout: float | None = RUN_TIMEOUT) -> Outcome:
    from ..run.driver import simulate
    try:
        with _budget(timeout):
            return Outcome.from_result(simulate(scenario, max_wall_s=timeout or None))
    except Exception as exc:  # noqa: BLE001 - recorded in the row, the sweep goes on
        return Outcome.from_error(exc)


_WARM: set = set()   # the kinds of run this process has compiled (or loaded) the code of


def _warm_up(scenario) -> None:
    """Compile (or load from numba's cache) what a run of this kind calls, once per process,
    before the first run's wall clock starts: a cold cache's compile (the composite's kernel
    takes ~80 s of CPU, twice that on a loaded machine) is no part of any run's ``max_wall_s``
    (a fresh installation's first sweep of two arms had its first run in each worker `failed`).
    A run of 1e-9 of time takes the same code; its errors are the real run's to report."""
    from dataclasses import replace
    from ..run.driver import simulate
    kind = (sampling.several(scenario), scenario.simulation.method)
    if kind in _WARM:
        return
    _WARM.add(kind)
    try:
        simulate(scenario.replace(simulation=replace(scenario.simulation, t_final=1e-9)))
    except Exception:  # noqa: BLE001 - the run itself reports it
        pass


def simulate_chunk(scenarios: list[Scenario], timeout: float | None = RUN_TIMEOUT) -> list[Outcome]:
    """Simulate a chunk of runs in this process, in order (the executor's task), through the
    batch path (falling back run by run if it raises: an invalid variation, say).

    ``timeout`` is each run's ``max_wall_s``: a run still going after it is recorded as
    "failed" (a guard against pathological runs; the only thing here that depends on the
    machine's speed, so keep it generous). A run that does not stop by itself is interrupted
    by the backstop (:func:`armnav.studies.executor.wall_budget`) with a RunTimeout error.
    """
    from .batch import run_here
    if scenarios:
        _warm_up(scenarios[0])
    if any(sampling.several(sc) for sc in scenarios):   # several arms: their own driver, run by run
        return [_simulate_one(sc, timeout) for sc in scenarios]
    try:
        return [Outcome.from_result(r)
                for r in run_here(list(scenarios), budget=_budget, max_wall_s=timeout or None)]
    except Exception:  # noqa: BLE001 - find which run it was, one at a time
        pass
    return [_simulate_one(sc, timeout) for sc in scenarios]


@contextmanager
def open_executor(scheduler: str | None = None, workers: int | None = None, timeout: float | None = RUN_TIMEOUT):
    """An executor for chunks of runs (:func:`armnav.studies.executor.open_executor` with
    :func:`simulate_chunk` as its task): this machine (``None``), a Dask ``LocalCluster``
    (``"local"``) or the Dask scheduler at an address (``"tcp://host:8786"``). ``timeout``:
    each run's ``max_wall_s`` in seconds (None: no limit)."""
    with executor.open_executor(simulate_chunk, scheduler, workers, timeout, budget_name="timeout") as ex:
        yield ex


def progress_bar(total: int, desc: str):
    """armnav.support.progress's bar (shown only on a terminal), as an object with ``update``/``close``."""
    from contextlib import ExitStack
    from ..support.progress import progress_bar as _bar
    return _OpenBar(total, desc, ExitStack(), _bar)


class _OpenBar:
    def __init__(self, total, desc, stack, make):
        self._stack = stack
        self._bar = stack.enter_context(make(total, desc, unit="run"))

    def update(self, n=1):
        self._bar.update(n)

    def close(self):
        self._stack.close()


# -- statistics ---------------------------------------------------------------------------

def summarize(outcomes: list[Outcome]) -> dict:
    """Success rate (95% Wilson interval), status counts, time-to-target and margin quantiles;
    of several arms also ``arms``, the same for each arm alone (a run that raised counts as
    failed for every arm)."""
    out = _summary(outcomes)
    k = max((len(o.arms) for o in outcomes), default=0)
    if k:
        fail = Outcome("failed", None, None, 0, 0)
        out["arms"] = [{k_: v for k_, v in _summary([o.arms[a] if o.arms else fail for o in outcomes]).items()
                        if k_ != "errors"} for a in range(k)]
    return out


def _summary(outcomes: list[Outcome]) -> dict:
    n = len(outcomes)
    reached = sum(o.reached for o in outcomes)
    lo, hi = wilson_interval(reached, n)
    visited: dict[str, int] = {}
    for o in outcomes:
        visited[str(o.landmarks_visited)] = visited.get(str(o.landmarks_visited), 0) + 1
    return {
        "runs": n,
        "status_counts": {s: sum(o.status == s for o in outcomes) for s in STATUSES},
        "success_rate": reached / n if n else None,
        "success_ci95": [lo, hi],
        "ci_method": "Wilson score interval, 95%",
        "time_to_target": quantiles(o.time_to_target for o in outcomes if o.reached),
        "min_margin": quantiles(o.min_margin for o in outcomes if o.min_margin is not None),
        "errors": sum(o.error is not None for o in outcomes),
        "landmarks_visited": dict(sorted(visited.items(), key=lambda kv: int(kv[0]))),
    }


# -- the sweep ----------------------------------------------------------------------------

def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


class _RowWriter:
    """Appends rows in run order to ``path`` (a staged file), flushed as they come; ``count``
    is always the number of rows in the file (rows are added inside ``interrupts.deferred``)."""

    def __init__(self, path: Path, header: list[str]):
        self._file = open(path, "w", encoding="utf-8", newline="")
        self._csv = csv.writer(self._file, lineterminator="\n")
        self._csv.writerow(header)
        self._pending: dict[int, list] = {}
        self.count = 0

    def add(self, run: int, row: list) -> list[int]:
        """Add run ``run``'s row; returns the runs written now (this one and any it unblocked)."""
        self._pending[run] = row
        wrote = []
        while self.count in self._pending:
            self._csv.writerow([_cell(v) for v in self._pending.pop(self.count)])
            wrote.append(self.count)
            self.count += 1
        if wrote:
            self._file.flush()
        return wrote

    def close(self):
        self._file.close()


@dataclass
class SweepRun:
    """What :func:`run_sweep` returns: the columns, the values and outcomes of the finished
    prefix of runs (in run order) and the summary written."""

    columns: list[str]
    values: list[dict]
    outcomes: list[Outcome]
    summary: dict


def refuse_unrunnable_highs(scenario, highs: dict, label) -> None:
    """Refuse, before any run, a parameter range whose high end float64 cannot run (a run there
    would be recorded as failed, where the same scenario given as a file is refused). The scale
    check's bound of L_p and the joint speeds at the start (:mod:`armnav.run.scale`) grows with
    xi, every gain, tau and every eta, so their high ends are where a range overflows: each
    alone, then all together. ``highs``: parameter -> the high end of its range; ``label(names)``:
    how the message names those parameters' ranges."""
    from ..run.driver import check
    groups = [(n,) for n in highs] + ([tuple(highs)] if len(highs) > 1 else [])
    for group in groups:
        try:
            sc = sampling.with_values(scenario, {n: highs[n] for n in group})
        except ScenarioError:
            continue   # a variation the draws skip as invalid: not this check's to refuse
        try:
            check(sc)
        except ScenarioError as exc:
            ends = ", ".join(short(highs[n]) for n in group)
            raise ScenarioError(f"{label(group)}: at the high end ({ends}) {exc}") from None


def run_sweep(scenario: Scenario, spec: sampling.SweepSpec, out, *, scheduler: str | None = None,
              workers: int | None = None, chunk_size: int | None = None, plots: bool = True,
              on_result=None, timeout: float | None = RUN_TIMEOUT, inputs=(), on_start=None,
              force: bool = False) -> SweepRun:
    """Run ``spec.samples`` variations of ``scenario``; write sweep.csv, summary.json and figures
    to ``out``. ``on_result(run, outcome)`` is called as each run comes back (any order);
    ``on_start()`` once the input is checked, before the first run (the CLI's compile notice).

    Invalid input raises ScenarioError, and an unusable ``out`` OutputError, before anything is
    written. The variations are drawn as the runs are handed out (the same seed gives the same
    rows). On SIGINT, SIGTERM or KeyboardInterrupt the finished prefix of runs is written (CSV,
    summary with ``"complete": false``, figures unless a second signal came) and
    :class:`~armnav.support.interrupts.Interrupted` is raised, whose ``kept`` is (rows kept, runs
    planned, out). ``inputs``: files the caller read (the scenario file), which the outputs
    may never replace or remove (:mod:`armnav.present.output_folders`); ``force``: replace output files armnav
    did not write (else they are refused up front).
    """
    if chunk_size is not None:
        checks.integer_between("chunk_size", chunk_size, 1, MAX_CHUNK, " (a chunk's scenarios are drawn and held at once)")
    executor.check_workers(workers, scheduler)   # input errors before the compile notice
    names = ("sweep.csv", "summary.json") + (FIGURES if plots else ())
    check_folder(out, names=names, inputs=inputs, force=force)   # before workers start for nothing
    cols = sampling.columns(scenario, spec.vary)
    draws = sampling.iter_draws(scenario, spec)   # checks the spec
    refuse_unrunnable_highs(scenario, {n: spec.ranges[n].high for n in spec.vary if n in spec.ranges},
                            lambda names: " and ".join(f"`sweep.ranges.{n}`" for n in names))
    first = [next(draws)]              # the first variation is valid: found before any work
    values: dict[int, dict] = {}       # runs handed out and not yet written
    if on_start is not None:
        on_start()

    def scenarios():
        for run, (v, sc) in enumerate(itertools.chain(first, draws)):
            values[run] = v
            yield sc

    out = Path(out)
    kept_values: list[dict] = []
    kept: list[Outcome] = []
    stopped: BaseException | None = None
    # signals are acted on between runs, never inside one: a run would record an exception raised
    # in it as its own failure (the compiled calls also hold signals, see integrators.signal_guard)
    with interrupts.catching(immediate=False), open_executor(scheduler, workers, timeout) as ex, \
            OutputFolder(out, "sweep", names=names, inputs=inputs, force=force) as folder:
        writer = _RowWriter(folder.path("sweep.csv"), ["run"] + cols + OUTCOME_COLUMNS)
        bar = progress_bar(spec.samples, "sweep")
        outcomes: dict[int, Outcome] = {}
        try:
            for run, outcome in ex.run(scenarios(), chunk_size, total=spec.samples):
                with interrupts.deferred():   # the row, its count and what the summary keeps agree
                    outcomes[run] = outcome
                    for k in writer.add(run, [run] + [values[run][c] for c in cols] + [getattr(outcome, c) for c in OUTCOME_COLUMNS]):
                        kept_values.append(values.pop(k))
                        kept.append(outcomes.pop(k))
                bar.update(1)
                if on_result is not None:
                    on_result(run, outcome)
                interrupts.check()
        except (KeyboardInterrupt, ScenarioError) as exc:   # a signal, or a run with no valid variation
            stopped = exc
        finally:
            bar.close()
            writer.close()
        complete = writer.count == spec.samples
        signum = getattr(stopped, "signum", None)
        summary = {"runs_planned": spec.samples, "complete": complete,
                   "stopped_by": None if complete else (signal_name(signum) if stopped is not None else "error"),
                   "seed": spec.seed, "vary": list(spec.vary), "columns": cols,
                   # what the times to target are measured under (MATH.md section 8)
                   "timing": getattr(scenario.control, "timing", None) or "gradient", **summarize(kept)}
        if "attractor" in cols:
            summary["by_attractor"] = by_category(kept_values, kept, "attractor")
        write_json(folder.path("summary.json"), summary)
        if plots and kept and interrupts.repeats() == 0:
            from ..present.figures import save_sweep_figures
            save_sweep_figures(folder.stage_dir(FIGURES), figure_columns(scenario, cols), kept_values, kept,
                               base_values(scenario, cols))
        folder.commit()
    if isinstance(stopped, ScenarioError):
        raise ScenarioError(f"{stopped} (the {writer.count} finished runs are kept in {out / 'sweep.csv'})")
    if stopped is not None:
        raise interrupts.Interrupted(signum or signal.SIGINT, kept=(writer.count, spec.samples, out)) from None
    return SweepRun(cols, kept_values, kept, summary)


def signal_name(signum) -> str:
    return signal.Signals(signum).name if signum else "SIGINT"


FIGURES = ("success_rate.png", "basin.png")


def by_category(values: list[dict], outcomes: list[Outcome], column: str) -> dict:
    """Runs, successes and the success rate (Wilson 95%) for each value of a categorical column."""
    out = {}
    for name in sorted({v[column] for v in values}):
        sel = [o for v, o in zip(values, outcomes) if v[column] == name]
        k = sum(o.reached for o in sel)
        out[name] = {"runs": len(sel), "reached": k, "success_rate": k / len(sel),
                     "success_ci95": list(wilson_interval(k, len(sel)))}
    return out


def figure_columns(scenario, cols: list[str]) -> list[str]:
    """The columns in the figures' order: of several arms, every arm's first joint first, so that
    basin.png plots arm 1's first joint against arm 2's."""
    if not sampling.several(scenario):
        return cols
    first = []
    for a in range(scenario.n_arms):
        first += [c for c in cols if c.startswith(sampling.arm_prefix(a))][:1]
    return first + [c for c in cols if c not in first]


def base_values(scenario: Scenario, cols: list[str]) -> dict:
    """The unvaried scenario's value of each column (to mark it on the figures), where it has one."""
    out = {}
    from ..core.chain import state_names
    if sampling.several(scenario):
        for a, arm in enumerate(scenario.arms):
            p = sampling.arm_prefix(a)
            out.update({p + k: v for k, v in zip(state_names(arm.arm.chain.types), arm.arm.initial_state)})
        return {c: float(out[c]) for c in cols if c in out}
    out.update(zip(state_names(scenario.arm.chain.types), scenario.arm.initial_state))
    for p, lm in enumerate(scenario.landmarks):
        out[f"lm{p + 1}_x"], out[f"lm{p + 1}_y"] = lm.center
        out[f"eta_{p + 1}"] = lm.eta
    out["target_x"], out["target_y"] = scenario.target.center
    out["eta_target"] = scenario.target.eta
    out.update(zip(sampling.joint_gains(scenario), expand(scenario.control.gain, scenario.arm.n)))
    for k in ("xi", "gain", "tau"):
        v = getattr(scenario.control, k)
        if not isinstance(v, tuple):
            out[k] = v
    return {c: float(out[c]) for c in cols if c in out}
