"""Tuning: an Optuna search over the controller's gains, robust over several initial poses.

Each trial suggests xi, gain, tau and one eta per landmark and for the target (log-uniform
in the ranges of the ``[tune]`` table) and runs the scenario from K initial poses, fixed for
the whole study by its seed: the scenario's own pose and K-1 random valid ones. A pose
*succeeds* when the run reaches the target through every landmark in order and its smallest
joint-limit margin min_k S_k stays >= ``min_margin``. The objective is lexicographic, folded
into one number so that TPE can use it:

    objective = (failed poses) * t_final + mean time_to_target of the poses that succeeded

(``t_final`` when none did). A time to target is always below ``t_final``, so a trial with
fewer failures always beats one with more, and among equally reliable trials the faster one
wins. (A penalty rather than Optuna's ``constraints_func``: the constraint is a count, and a
single objective keeps ``study.best_trial`` meaningful on every storage and Optuna version.)

The study lives in an Optuna storage (default ``sqlite:///OUT/study.db``; any SQLAlchemy URL
lets workers on many machines share it); ``resume`` continues it. After the search, ``best.toml``
holds the best scenario, and ``report.json``/``report.md`` compare it with the starting scenario
on M fresh poses drawn with another seed.

Note: with one gain for all joints, scaling the gain by s scales time by 1/s along the same
path (eq. 12), so the best gain is the top of its range: the range is the real limit (a joint
speed limit would be the honest one). Fix it (``gain = 0.05``) to tune the path alone.
"""

from __future__ import annotations

import json
import signal
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import executor
from ..support import interrupts
from ..scenario import sampling
from ..support.text import short
from ..support.errors import ScenarioError
from ..support.files import write_json, write_text
from ..present.output_folders import OutputFolder, check_folder
from ..scenario.schema import Scenario, expand
from ..support.stats import quantiles, wilson_interval
from ..scenario.tune_table import DEFAULT_RANGES, MAX_POSES, TuneSpec  # noqa: F401 (re-exported)
from .sweep import Outcome, open_executor, progress_bar, refuse_unrunnable_highs

def start_params(scenario: Scenario, space=()) -> dict:
    """The scenario's own values of the tuned parameters (gain, tau: only when scalar; a joint's
    ``gain_i`` only when it is in ``space``; of several arms, xi and tau shared and every arm's
    own as ``arm<a>_gain``, ...)."""
    if scenario.n_arms > 1:
        out = {k: v for k, v in start_params(scenario.arms[0]).items() if k in sampling.SHARED}
        for a, arm in enumerate(scenario.arms):
            p = sampling.arm_prefix(a)
            mine = [k[len(p):] for k in space if k.startswith(p)]
            out.update((p + k, v) for k, v in start_params(arm, mine).items() if k not in sampling.SHARED)
        return out
    out = {k: getattr(scenario.control, k) for k in ("xi", "gain", "tau")
           if not isinstance(getattr(scenario.control, k), tuple)}
    out.update({f"eta_{p + 1}": lm.eta for p, lm in enumerate(scenario.landmarks)})
    out["eta_target"] = scenario.target.eta
    out.update((k, g) for k, g in zip(sampling.joint_gains(scenario), expand(scenario.control.gain, scenario.arm.n))
               if k in space)
    return {k: float(v) for k, v in out.items()}


def tune_length_inset(scenario: Scenario, angle_inset: float) -> float:
    """The fraction of every prismatic joint's range its random lengths keep clear: the sweep's
    default, or more, so that each also starts at least ``angle_inset`` (in length units) from
    its limits, as ``min_margin < angle_inset`` promises (at most 0.45 of a short stroke)."""
    widths = [hi - lo for sc in scenario.arms for lo, hi in sc.arm.length_limits or ()]
    if not widths:
        return sampling.DEFAULT_LENGTH_INSET
    return min(0.45, max(sampling.DEFAULT_LENGTH_INSET, angle_inset / min(widths)))


def success(o: Outcome, h: int, min_margin: float) -> bool:
    """Reached the target through all h landmarks, keeping min_k S_k >= min_margin."""
    return o.reached and o.landmarks_visited == h and o.min_margin is not None and o.min_margin >= min_margin


def score(outcomes: list[Outcome], h: int, min_margin: float, t_final: float) -> dict:
    ok = [success(o, h, min_margin) for o in outcomes]
    times = [o.time_to_target for o, s in zip(outcomes, ok) if s]
    fails = len(ok) - sum(ok)
    mean = float(np.mean(times)) if times else t_final
    return {"failed": fails, "mean_time": mean, "objective": fails * t_final + mean,
            "times": [float(t) for t in times]}


class _Tuning:
    """The fixed parts of a study: base scenario for trials, poses, the parameter space."""

    def __init__(self, scenario: Scenario, spec: TuneSpec):
        self.file = scenario   # what best.toml is written as
        if scenario.n_arms == 1:
            scenario = scenario.arms[0]   # K = 1 is that arm's own scenario: the same study, the same best
        self.scenario = scenario
        self.spec = spec
        self.space = spec.space(scenario)
        self.attractors = spec.attractors(scenario)
        sim = scenario.simulation
        self.t_final = spec.t_final or sim.t_final
        self.trial_base = scenario.replace(simulation=replace(sim, t_final=self.t_final, stop_on_stall=True))
        self.h = sum(len(sc.landmarks) for sc in scenario.arms)   # of several arms: summed (Outcome's count)
        own = sampling.initial_pose(scenario)
        fraction = tune_length_inset(scenario, spec.angle_inset)
        self.poses = [own] + sampling.random_poses(scenario, spec.poses - 1, (spec.seed, 0),
                                                   spec.angle_inset, "tune.angle_inset", fraction)
        self.eval_poses = sampling.random_poses(scenario, spec.eval_poses, (spec.seed, 1),
                                                spec.angle_inset, "tune.angle_inset", fraction)

    def with_params(self, base: Scenario, params: dict) -> Scenario:
        return sampling.with_values(base, params)

    def written(self, best: Scenario):
        """The tuned scenario in the file's form: a one-arm [[arms]] file stays one."""
        return best if self.file is self.scenario else self.file.replace_arm(0, best)

    def runs(self, params: dict, poses) -> list[Scenario]:
        sc = self.with_params(self.trial_base, params)
        return [sampling.with_values(sc, sampling.pose_values(p, sc)) for p in poses]

    def fixed(self) -> dict:
        out = {k: v for k, v in self.space.items() if not isinstance(v, tuple)}
        if len(self.attractors) == 1:
            out["attractor"] = self.attractors[0]
        return out

    def suggest(self, trial) -> dict:
        params = self.fixed()
        for name, r in self.space.items():
            if isinstance(r, tuple):
                params[name] = trial.suggest_float(name, r[0], r[1], log=True)
        if len(self.attractors) > 1:
            params["attractor"] = trial.suggest_categorical("attractor", list(self.attractors))
        return params

    def study_attrs(self) -> dict:
        out = {"poses": [list(p) for p in self.poses], "seed": self.spec.seed, "t_final": self.t_final,
               "min_margin": self.spec.min_margin,
               "space": {k: list(v) if isinstance(v, tuple) else v for k, v in self.space.items()}}
        if self.spec.attractor is not None:   # studies made before the choice existed still resume
            out["attractors"] = list(self.attractors)
        return out


def _optuna():
    try:
        import optuna
    except ImportError:
        from ..support.extras import install_hint
        raise ScenarioError(f"`armnav tune` needs Optuna (the `tune` extra): {install_hint('tune')}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _shown(url: str) -> str:
    try:
        from sqlalchemy.engine import make_url
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - only for display
        return url


def check_storage(storage: str) -> None:
    """A storage URL SQLAlchemy cannot parse, or whose dialect or database driver is not
    installed, is one line before any worker starts (nothing is connected or created here;
    an unreachable server is found when the study opens)."""
    from sqlalchemy.engine import make_url
    try:
        dialect = make_url(storage).get_dialect()
        (getattr(dialect, "import_dbapi", None) or dialect.dbapi)()
    except Exception as exc:  # noqa: BLE001 - bad URL, unknown dialect, missing driver
        raise ScenarioError(f"`--storage` {short(_shown(storage))}: {type(exc).__name__}: {exc}".split("\n")[0]) from None


def open_study(tuning: _Tuning, storage: str, resume: bool, own: bool = False):
    """Create the study (or, with ``resume``, load it or create it if missing). ``own``: the
    storage is the output folder's own study.db, where a study of the same name is replaced
    (with a warning) unless ``resume``, as every output of a rerun is; in a storage the user
    named it is an error."""
    optuna = _optuna()
    spec = tuning.spec
    try:
        storage_obj = optuna.storages.RDBStorage(storage)
    except Exception as exc:  # noqa: BLE001 - bad URL, missing driver, unreachable server
        raise ScenarioError(f"`--storage` {short(_shown(storage))}: {type(exc).__name__}: {exc}".split("\n")[0]) from None
    existing = {s.study_name: s for s in optuna.get_all_study_summaries(storage_obj)}
    if spec.study in existing and not resume and own:
        optuna.delete_study(study_name=spec.study, storage=storage_obj)
        warnings.warn(f"replaced study {short(spec.study)} ({existing[spec.study].n_trials} trials) in "
                      f"{short(_shown(storage))} with a new one; --resume continues a study", UserWarning)
        del existing[spec.study]
    if spec.study in existing and not resume:
        raise ScenarioError(f"study {short(spec.study)} already exists in {short(_shown(storage))}: add --resume to "
                            f"continue it, or name another with --study")
    done = existing[spec.study].n_trials if spec.study in existing else 0
    # a fresh study samples from the seed; a resumed one from (seed, trials so far), so that a
    # second worker or a second session does not repeat the first one's trials
    seed = int(np.random.SeedSequence([spec.seed, done]).generate_state(1)[0]) if done else spec.seed
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=8)
    study = optuna.create_study(study_name=spec.study, storage=storage_obj, sampler=sampler,
                                direction="minimize", load_if_exists=True)
    attrs = tuning.study_attrs()
    if done or study.user_attrs:
        stored = {k: study.user_attrs.get(k) for k in attrs}
        if stored != json.loads(json.dumps(attrs)):
            diff = next(k for k in attrs if stored[k] != json.loads(json.dumps(attrs[k])))
            raise ScenarioError(f"study {short(spec.study)} was made with other settings ({short(diff)} differs): "
                                f"resume it with the same scenario and [tune] table, or use another --study")
    else:
        for k, v in attrs.items():
            study.set_user_attr(k, v)
        start = start_params(tuning.scenario, tuning.space)
        inside = {k: v for k, v in start.items()
                  if isinstance(tuning.space.get(k), tuple) and tuning.space[k][0] <= v <= tuning.space[k][1]}
        own = getattr(tuning.scenario.control, "attractor", "target")
        if len(tuning.attractors) > 1 and own in tuning.attractors:
            inside["attractor"] = own
        if inside:
            study.enqueue_trial(inside, user_attrs={"start": True})
    return study, done


@dataclass
class TuneRun:
    """What :func:`run_tune` returns."""

    study: Any
    best: Scenario | None
    best_params: dict | None
    report: dict | None
    failed_runs: int = 0     # runs of this session (trials and report) whose status was "failed"


def _evaluate(ex, tuning: _Tuning, params: dict, poses) -> dict:
    outcomes = ex.run_all(tuning.runs(params, poses), chunk_size=1)
    s = score(outcomes, tuning.h, tuning.spec.min_margin, tuning.t_final)
    n, k = len(outcomes), len(s["times"])
    lo, hi = wilson_interval(k, n)
    q = quantiles(s["times"])
    return {"poses": n, "successes": k, "success_rate": k / n, "success_ci95": [lo, hi],
            "median_time_to_target": None if q is None else q["median"],
            "mean_time_to_target": None if q is None else q["mean"],
            "statuses": {st: sum(o.status == st for o in outcomes) for st in ("reached", "stalled", "timeout", "failed")}}


def run_tune(scenario: Scenario, spec: TuneSpec, out, *, storage: str | None = None, resume: bool = False,
             scheduler: str | None = None, workers: int | None = None, on_trial=None,
             timeout: float | None = 60.0, inputs=(), on_start=None, force: bool = False) -> TuneRun:
    """Search, then write best.toml, report.json and report.md to ``out``.

    ``on_trial(study, trial)`` is called after each trial, ``on_start()`` once the input is
    checked, before the first trial (the CLI's compile notice). Invalid input raises ScenarioError
    before any trial, and leaves no study behind that this call created (the corrected command
    then works as is). On SIGINT, SIGTERM or KeyboardInterrupt the study keeps its finished
    trials (the trial in progress is recorded as pruned, without Optuna's traceback), best.toml
    is written from the best of them, and :class:`~armnav.support.interrupts.Interrupted` is raised with
    ``kept = (finished trials, out)``. ``inputs``: files the caller read (the scenario file),
    which the outputs may never replace or remove (:mod:`armnav.present.output_folders`); ``force``: replace
    output files armnav did not write (else they are refused up front).
    """
    tuning = _Tuning(scenario, spec)
    refuse_unrunnable_highs(tuning.trial_base, {n: r[1] for n, r in tuning.space.items() if isinstance(r, tuple)},
                            lambda names: " and ".join(f"`tune.ranges.{n}`" for n in names))
    outputs = ("best.toml", "report.json", "report.md")
    out = check_folder(out, names=outputs, inputs=inputs, force=force)   # before workers start for nothing
    if storage is not None and storage.startswith("sqlite:///"):
        from ..present.output_folders import LOCK, MANIFEST, same_file
        db_path = storage[len("sqlite:///"):]
        if any(same_file(db_path, out / n) for n in outputs + (LOCK, MANIFEST)):
            raise ScenarioError(f"`--storage` {storage!r} is one of tune's own outputs in {str(out)!r}; "
                                f"name another database file")
        if any(same_file(db_path, source) for source in inputs if source is not None):
            raise ScenarioError(f"`--storage` {storage!r} is the scenario file this command reads; name "
                                f"another database file")
    optuna = _optuna()
    if storage is not None:
        check_storage(storage)
    executor.check_workers(workers, scheduler)   # input errors before the compile notice
    if on_start is not None:
        on_start()
    with interrupts.catching(immediate=False), open_executor(scheduler, workers, timeout) as ex, \
            OutputFolder(out, "tune", names=outputs, inputs=inputs, force=force) as folder:
        db = None
        if storage is None:   # the default storage lives in `out`
            db = (out / "study.db").resolve()
            storage = f"sqlite:///{db}"
        fresh_db = db is not None and not db.exists()
        try:
            study, _ = open_study(tuning, storage, resume, own=db is not None)
        except BaseException:
            if fresh_db:      # a study.db this call made and could not use must not block the next one
                _remove_sqlite(db)
            raise
        session = {"failed_runs": 0, "stopped": None}

        def objective(trial):
            params = tuning.suggest(trial)
            try:
                outcomes = ex.run_all(tuning.runs(params, tuning.poses), chunk_size=1)
                interrupts.check()
            except KeyboardInterrupt as exc:
                # not an exception for Optuna (it would print its traceback): prune, then stop
                session["stopped"] = exc
                study.stop()
                raise optuna.TrialPruned("interrupted") from None
            s = score(outcomes, tuning.h, spec.min_margin, tuning.t_final)
            failed_runs = sum(o.status == "failed" for o in outcomes)
            session["failed_runs"] += failed_runs
            trial.set_user_attr("failed", s["failed"])
            trial.set_user_attr("mean_time", s["mean_time"])
            trial.set_user_attr("failed_runs", failed_runs)
            return s["objective"]

        bar = progress_bar(spec.trials, "tune")

        def callback(st, trial):
            bar.update(1)
            try:
                if on_trial is not None:
                    on_trial(st, trial)
                interrupts.check()
            except KeyboardInterrupt as exc:
                session["stopped"] = exc
                st.stop()

        try:
            if spec.trials:
                study.optimize(objective, n_trials=spec.trials, callbacks=[callback])
            interrupts.check()
        except KeyboardInterrupt as exc:   # between trials, inside Optuna's own code
            session["stopped"] = exc
        bar.close()
        stopped = session["stopped"]
        if stopped is not None:
            _write_best(folder, tuning, study, optuna)
            folder.commit()
            done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
            raise interrupts.Interrupted(getattr(stopped, "signum", signal.SIGINT), kept=(done, out)) from None
        best = _write_best(folder, tuning, study, optuna)
        if best is None:
            folder.commit()
            return TuneRun(study, None, None, None, failed_runs=session["failed_runs"])
        best_sc, params = best
        start = {**start_params(tuning.scenario, tuning.space),
                 "attractor": getattr(tuning.scenario.control, "attractor", "target")}
        evaluated = []

        def evaluate(p, poses):
            e = _evaluate(ex, tuning, p, poses)
            evaluated.append(e)
            return e

        try:
            report = {
                "study": spec.study, "storage": _shown(storage),
                "trials": sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials),
                "best_trial": study.best_trial.number, "best_objective": study.best_value,
                "objective": "failed poses * t_final + mean time_to_target of the poses that succeeded",
                "success": f"reached the target through all {tuning.h} landmarks with min margin >= {spec.min_margin:g}",
                "t_final": tuning.t_final, "tuning_poses": len(tuning.poses),
                "tuning_failed_poses": study.best_trial.user_attrs.get("failed"),
                "params": {"start": start, "best": params},
                "evaluation": {"poses": len(tuning.eval_poses), "seed": [spec.seed, 1],
                               "start": evaluate(start, tuning.eval_poses),
                               "best": evaluate(params, tuning.eval_poses)},
                "own_pose": {"start": evaluate(start, tuning.poses[:1]),
                             "best": evaluate(params, tuning.poses[:1])},
            }
            interrupts.check()
        except KeyboardInterrupt as exc:   # while evaluating: the study and best.toml are kept
            folder.commit()
            done = sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
            raise interrupts.Interrupted(getattr(exc, "signum", signal.SIGINT), kept=(done, out)) from None
        write_json(folder.path("report.json"), report)
        write_text(folder.path("report.md"), report_markdown(report))
        folder.commit()
    failed = session["failed_runs"] + sum(e["statuses"]["failed"] for e in evaluated)
    return TuneRun(study, best_sc, params, report, failed_runs=failed)


def _remove_sqlite(db: Path) -> None:
    for suffix in ("", "-journal", "-wal", "-shm"):
        try:
            Path(str(db) + suffix).unlink()
        except OSError:
            pass


def _write_best(folder, tuning: _Tuning, study, optuna):
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        return None
    params = {**tuning.fixed(), **study.best_trial.params}
    best = tuning.written(tuning.with_params(tuning.scenario, params))
    head = (f"# Tuned by `armnav tune` (study {short(tuning.spec.study)}, trial {study.best_trial.number}, "
            f"objective {study.best_value:.6g}).\n")
    write_text(folder.path("best.toml"), head + best.to_toml())
    return best, params


def report_markdown(r: dict) -> str:
    def fmt(v):
        return "never" if v is None else v if isinstance(v, str) else f"{v:.4g}"

    ev = r["evaluation"]
    lines = [f"# Tuning report: study `{r['study']}`", "",
             f"{r['trials']} trials; best trial {r['best_trial']} (objective {r['best_objective']:.6g}, "
             f"{r['tuning_failed_poses']} of {r['tuning_poses']} tuning poses failed).",
             f"Success: {r['success']}; t_final = {r['t_final']:g}.", "",
             f"## On {ev['poses']} fresh poses (seed {ev['seed']})", "",
             "| scenario | success rate | 95% interval | median time to target | mean time to target |",
             "|---|---|---|---|---|"]
    for who in ("start", "best"):
        e = ev[who]
        lines.append(f"| {who} | {e['successes']}/{e['poses']} = {e['success_rate']:.0%} | "
                     f"{e['success_ci95'][0]:.0%} to {e['success_ci95'][1]:.0%} | "
                     f"{fmt(e['median_time_to_target'])} | {fmt(e['mean_time_to_target'])} |")
    lines += ["", "## From the scenario's own initial pose", "", "| scenario | succeeded | time to target |",
              "|---|---|---|"]
    for who in ("start", "best"):
        e = r["own_pose"][who]
        lines.append(f"| {who} | {'yes' if e['successes'] else 'no'} | {fmt(e['median_time_to_target'])} |")
    lines += ["", "## Parameters", "", "| parameter | start | best |", "|---|---|---|"]
    for k in r["params"]["best"]:
        lines.append(f"| {k} | {fmt(r['params']['start'].get(k))} | {fmt(r['params']['best'][k])} |")
    return "\n".join(lines) + "\n"
