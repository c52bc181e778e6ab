"""Issue 8, classes 1, 2, 6 and 8: every run ends, Ctrl-C is clean, no non-finite result or
false alarm, and the API's edges are input errors or ``failed`` results."""

import json
import os
import signal
import subprocess
import sys
from importlib import import_module   # armnav.simulate is the function, not its module
import time
import warnings
from dataclasses import replace

import numpy as np
import pytest

import armnav
from armnav import ScenarioError
from armnav.integrators import Domain
from armnav.integrators import compiled
from armnav.core.closed_loop import ModeDynamics
from armnav.run.model import Model
from armnav.run.outcome import _lyapunov_check, _tolerance_noise
from armnav.support.strict_json import dumps, finite_or_none

pytestmark = pytest.mark.filterwarnings("ignore::armnav.OrderingWarning", "ignore::RuntimeWarning")


def scaled(sc, s):
    """The scenario with every length, position and radius times s."""
    arm = sc.arm
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sc.replace(
            arm=replace(arm, base=tuple(b * s for b in arm.base), lengths=tuple(v * s for v in arm.lengths)),
            landmarks=tuple(replace(lm, center=tuple(c * s for c in lm.center), radius=lm.radius * s)
                            for lm in sc.landmarks),
            target=replace(sc.target, center=tuple(c * s for c in sc.target.center), radius=sc.target.radius * s))


def shifted(sc, d):
    arm = sc.arm
    return sc.replace(arm=replace(arm, base=tuple(b + d for b in arm.base)),
                      landmarks=tuple(replace(lm, center=tuple(c + d for c in lm.center)) for lm in sc.landmarks),
                      target=replace(sc.target, center=tuple(c + d for c in sc.target.center)))


def strict_load(text):
    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")
    return json.loads(text, parse_constant=refuse)


# -- 1. hangs ---------------------------------------------------------------------------------

@pytest.mark.parametrize("kw, name", [({"rtol": 1e-160, "atol": 1e-160}, "rtol"), ({"rtol": 1e-15}, "rtol"),
                                      ({"rtol": float("nan")}, "rtol"), ({"atol": 0.0}, "atol"),
                                      ({"atol": float("inf")}, "atol"), ({"rtol": 1.5}, "rtol")])
def test_tolerances_float64_cannot_honour_are_input_errors(kw, name):
    with pytest.raises(ScenarioError, match=f"`{name}`"):
        armnav.simulate(armnav.paper_example(), **kw)


def test_tolerances_in_the_scenario_file_are_checked_when_loading(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(armnav.paper_example().to_toml().replace("rtol = 1e-08", "rtol = 1e-160"))
    with pytest.raises(ScenarioError, match=r"`simulation.rtol`.*1e-160"):
        armnav.load_scenario(path)


def _segment(sc, rtol, atol):
    """One mode of the compiled kernel with the given tolerances, no input checks."""
    model = Model.from_scenario(sc)
    dyn = ModeDynamics(model, 1)
    events = [Domain()]
    return compiled.integrate(dyn, 0.0, model.phi0, sc.simulation.t_final, events, {"rtol": rtol, "atol": atol})


def test_kernel_ends_on_a_vanishing_step():
    """rtol = atol = 1e-160 used to loop forever in the kernel (a NaN step size)."""
    seg = _segment(armnav.paper_example(), 1e-160, 1e-160)
    assert not seg.success and "vanished" in seg.message
    assert seg.nfev < 100_000


def test_kernel_ends_on_a_non_finite_state():
    seg = _segment(scaled(armnav.paper_example(), 1e40), 1e-8, 1e-10)
    assert not seg.success and "not finite" in seg.message
    assert np.all(np.isfinite(seg.y))


def test_chunked_kernel_is_bit_identical(monkeypatch):
    """The kernel returns every few steps (for signals and deadlines) and resumes exactly."""
    sc = armnav.paper_example()
    whole = armnav.simulate(sc)
    monkeypatch.setattr(compiled, "FIRST_CHUNK", 0)
    monkeypatch.setattr(compiled, "MIN_CHUNK", 7)
    monkeypatch.setattr(compiled, "CHUNK_SECONDS", 0.0)
    parts = armnav.simulate(sc)
    assert parts.nfev > whole.nfev   # it did resume (each resume evaluates the start again)
    for name in ("t", "angles", "lyapunov", "mode"):
        assert np.array_equal(getattr(whole, name), getattr(parts, name)), name
    assert whole.switch_times == parts.switch_times and whole.status == parts.status


@pytest.mark.parametrize("method", ["auto", "scipy", "rk4"])
def test_max_wall_s_stops_every_integrator(method):
    kw = {"dt": 1e-3} if method == "rk4" else {}
    r = armnav.simulate(armnav.long_arm(60), method=method, max_wall_s=1e-9, **kw)
    assert r.status == "failed" and "`max_wall_s`" in r.message and "out of wall-clock time" in r.message


@pytest.mark.parametrize("scale", [1e40, 1e80, 1e100, 1e200, 1e300])
def test_huge_lengths_are_input_errors(scale):
    with pytest.raises(ScenarioError, match="overflow"):
        armnav.simulate(scaled(armnav.paper_example(), scale))


@pytest.mark.parametrize("length", [1e80, 1e200, 1e308])
def test_huge_links_with_the_paper_landmarks_are_input_errors(length):
    sc = armnav.paper_example()
    with pytest.raises(ScenarioError, match="arm.lengths|radius"):
        armnav.simulate(sc.replace(arm=replace(sc.arm, lengths=(length,) * 6)))


@pytest.mark.parametrize("field, value", [("gain", 1e300), ("xi", 1e200), ("tau", 1e300)])
def test_overflowing_controller_parameters_are_input_errors(field, value):
    sc = armnav.paper_example()
    with pytest.raises(ScenarioError, match="overflows float64 at the start"):
        armnav.simulate(sc.replace(control=replace(sc.control, **{field: value})))


def overflowing_late():
    """The paper's example with a target eta so large that L_p overflows in the last mode."""
    sc = armnav.paper_example()
    return sc.replace(target=replace(sc.target, eta=1e300))


def test_overflow_during_a_run_is_failed_with_strict_json(tmp_path):
    r = armnav.simulate(overflowing_late())
    assert r.status == "failed" and "not finite" in r.message and r.t[-1] > 0
    assert np.all(np.isfinite(r.angles)) and len(r.switch_times) == 4
    r.write_summary(tmp_path / "summary.json")
    summary = strict_load((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed"


def test_rk4_step_counts_that_cannot_finish_are_input_errors():
    with pytest.raises(ScenarioError, match=r"`dt` = 1e-300 needs 5e\+302 RK4 steps"):
        armnav.simulate(armnav.paper_example(), method="rk4", dt=1e-300)


# -- 6. non-finite results and false alarms ---------------------------------------------------

def test_scaled_paper_example_runs():
    """x1000 in all lengths, positions and radii used to fail at t = 0 (step below 1e-14)."""
    r = armnav.simulate(scaled(armnav.paper_example(), 1000.0))
    assert r.status == "reached", r.message
    assert len(r.switch_times) == 4 and r.proof_ok


def test_huge_coordinates_are_refused_not_reached():
    with pytest.raises(ScenarioError, match="arm.lengths.*float64 resolves"):
        armnav.simulate(shifted(armnav.paper_example(), 1e200))


def test_a_radius_float64_cannot_resolve_names_the_threshold():
    sc = armnav.paper_example()
    tiny = sc.replace(target=armnav.Landmark(sc.target.center, 1e-12, sc.target.eta, name="target"))
    with pytest.raises(ScenarioError) as exc:
        armnav.simulate(tiny)
    msg = str(exc.value)
    # rounding eps * 54.2 = 1.2e-14: the radius must be 1000 times that, 1.2e-11
    assert "`target.radius` = 1e-12" in msg and "at least 1.2e-11" in msg and "rounding 1.2e-14" in msg


def test_large_but_resolvable_coordinates_run_as_at_the_origin(paper_reach):
    base = paper_reach
    far = armnav.simulate(shifted(armnav.paper_example(), 1e5))
    assert far.status == base.status == "reached"
    np.testing.assert_allclose(far.switch_times, base.switch_times, rtol=1e-4)
    np.testing.assert_allclose(far.final_end_effector - 1e5, base.final_end_effector, atol=1e-4)


@pytest.mark.parametrize("change", [{"t_final": 1e9}, {"gain": 1e6}, {"xi": 1e6}])
def test_round_off_near_the_target_is_no_false_alarm(change):
    sc = armnav.paper_example()
    if "t_final" in change:
        r = armnav.simulate(sc, t_final=change["t_final"])
    else:
        r = armnav.simulate(sc.replace(control=replace(sc.control, **change)))
    assert r.lyapunov_nonincreasing and "BUG" not in r.message, r.message
    # without the tolerance floor the relative check alone would flag these runs
    assert _lyapunov_check(r.lyapunov, r.mode, 1e-6) > 1e-6


def test_lyapunov_floor_still_catches_a_real_rise():
    r = armnav.simulate(armnav.paper_example(), t_final=1e9)
    model = Model.from_scenario(r.scenario)
    noise = _tolerance_noise(model, r.angles, r.mode, 1e-8, 1e-10)
    assert _lyapunov_check(r.lyapunov, r.mode, 1e-6, noise) == 0.0
    k = len(r.t) // 2
    assert r.mode[k] == r.mode[k + 1]
    for bump in (1e-3 * abs(r.lyapunov[k]), 100 * noise(np.array([k]))[0]):
        lyap = r.lyapunov.copy()
        lyap[k + 1] = lyap[k] + bump
        assert _lyapunov_check(lyap, r.mode, 1e-6, noise) > 0, bump
    lyap = r.lyapunov.copy()
    lyap[k] = np.nan
    assert np.isnan(_lyapunov_check(lyap, r.mode, 1e-6, noise))


def test_an_ascending_controller_is_reported(monkeypatch):
    from armnav.core import closed_loop as dynamics
    real = dynamics.ModeDynamics.fun
    monkeypatch.setattr(dynamics.ModeDynamics, "fun", lambda self, t, y: -0.05 * real(self, t, y))
    r = armnav.simulate(armnav.paper_example(t_final=0.02), method="scipy")
    assert not r.lyapunov_nonincreasing and "BUG: L_p rose" in r.message


def test_strict_json_helpers():
    data = {"a": float("nan"), "b": [np.float64("inf"), 1.5, np.int64(3)], "c": (np.bool_(True),)}
    assert finite_or_none(data) == {"a": None, "b": [None, 1.5, 3], "c": [True]}
    assert strict_load(dumps(data)) == {"a": None, "b": [None, 1.5, 3], "c": [True]}


def test_trajectory_json_is_strict(tmp_path):
    r = armnav.simulate(overflowing_late())
    json_path, _ = r.write_trajectory(tmp_path / "traj.json", 1.0)
    strict_load(json_path.read_text())


# -- 8. API edges -----------------------------------------------------------------------------

def test_result_at_refuses_times_outside_the_run():
    r = armnav.simulate(armnav.paper_example(t_final=5.0))
    assert r.at([0.0, 2.5, 5.0]).shape == (3, 6)
    for t in (-1e-9, 5.000001, float("nan")):
        with pytest.raises(ValueError, match=r"t = .* outside the run, which covers \[0, 5\]"):
            r.at([1.0, t])


@pytest.mark.parametrize("t_eval, what", [([], "non-empty"), ([2.0, 1.0], "increase"), ([1.0, 1.0], "increase"),
                                          ([600.0], "within"), ([-1.0], "within"), ([np.nan], "finite"),
                                          ([[1.0, 2.0]], "1-D"), (["a"], "numbers")])
def test_bad_t_eval_is_an_input_error_before_any_work(t_eval, what, monkeypatch):
    monkeypatch.setattr(import_module("armnav.run.driver"), "_run", lambda *a, **k: pytest.fail("it ran"))
    with pytest.raises(ScenarioError, match=f"`t_eval`.*{what}"):
        armnav.simulate(armnav.paper_example(), t_eval=t_eval)


def test_simulate_many_checks_every_item_first_and_names_it(monkeypatch):
    good = armnav.paper_example(t_final=1.0)
    bad = scaled(armnav.paper_example(), 1e80)
    monkeypatch.setattr(import_module("armnav.studies.batch"), "simulate", lambda *a, **k: pytest.fail("it ran"))
    with pytest.raises(ScenarioError, match=r"^scenarios\[2\]: .*overflow"):
        armnav.simulate_many([good, good, bad], workers=1)
    with pytest.raises(TypeError, match=r"^scenarios\[1\]: "):
        armnav.simulate_many([good, "not a scenario"], workers=1)
    with pytest.raises(ScenarioError, match=r"^scenarios\[0\]: `t_eval`"):
        armnav.simulate_many([good], workers=1, t_eval=[])


@pytest.mark.parametrize("workers", [1, 2])
def test_simulate_many_keeps_the_batch_when_a_run_fails(workers, monkeypatch):
    real = import_module("armnav.run.driver").simulate
    scs = [armnav.paper_example(t_final=float(t)) for t in (1, 2, 3, 4)]

    def flaky(sc, **kw):
        if sc.simulation.t_final == 3.0:
            raise RuntimeError("boom")
        return real(sc, **kw)
    monkeypatch.setattr(import_module("armnav.studies.batch"), "simulate", flaky)
    out = armnav.simulate_many(scs, workers=workers)
    assert [r.status for r in out] == ["timeout", "timeout", "failed", "timeout"]
    assert out[2].message == "the run raised RuntimeError: boom" and out[2].error == "RuntimeError: boom"
    assert [r.t[-1] for r in out] == [1.0, 2.0, 0.0, 4.0]
    strict_load(dumps(out[2].summary()))


# -- 2. Ctrl-C on a real process --------------------------------------------------------------

def _default_sigint():  # a child started from a shell's background job would ignore SIGINT
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.join(os.path.dirname(__file__), "..", "src"),
                                                         os.environ.get("PYTHONPATH", "")])}


@pytest.mark.process
@pytest.mark.slow
def test_ctrl_c_during_armnav_run_is_one_line_and_exit_130(tmp_path):
    """SIGINT at many moments (start-up imports, the kernel's load and run, the writing): used
    to end in a segfault (139) or a SystemError traceback from numba's dispatcher."""
    scenario = tmp_path / "long.toml"
    scenario.write_text(armnav.long_arm(2000).to_toml())
    interrupted = 0
    for delay in (0.4, 0.8, 1.2, 1.6, 2.0, 2.6):
        p = subprocess.Popen([sys.executable, "-m", "armnav", "run", str(scenario), "--no-plots", "--out",
                              str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(),
                             preexec_fn=_default_sigint)
        time.sleep(delay)
        if p.poll() is not None:   # a fast machine: already done
            p.communicate()
            continue
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
        if p.returncode == 1 and not err and b"wrote summary.json" in out:
            continue   # the signal came as it exited, after its work: it keeps its own code
        lines = err.decode().strip().splitlines()
        assert (p.returncode, lines) == (130, ["armnav: interrupted"]), (delay, p.returncode, err.decode()[-800:])
        interrupted += 1
    assert interrupted >= 2


API_SCRIPT = """
import sys, armnav
sc = armnav.long_arm(2000)
print("go", flush=True)
try:
    armnav.simulate(sc)
    armnav.simulate(sc)
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(42)
print("finished", flush=True)
"""


def _an_import_that_sigint_breaks(*args):
    """What numpy's C extension does when SIGINT's KeyboardInterrupt comes inside its import:
    it raises an ImportError in its place (seen as a traceback and exit 1 from `armnav run`
    interrupted 0.4 s after it started, on a loaded machine)."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(5)   # the handler raises here
    except KeyboardInterrupt:
        raise ImportError('PyCapsule_Import could not import module "datetime"') from None
    raise AssertionError("no SIGINT came")


def test_ctrl_c_that_a_c_extension_turns_into_another_error_is_one_line_and_exit_130(monkeypatch, capsys):
    from armnav.cli import commands
    monkeypatch.setattr(commands, "cmd_example", _an_import_that_sigint_breaks)
    assert commands.main(["example"]) == 130
    assert capsys.readouterr().err == "armnav: interrupted\n"


def test_an_error_with_no_signal_is_still_a_traceback(monkeypatch):
    from armnav.cli import commands
    monkeypatch.setattr(commands, "cmd_example", lambda args: {}["no such key"])
    with pytest.raises(KeyError):
        commands.main(["example"])


STARTUP_SCRIPT = """
import os, signal, sys, time
sys.argv[0] = "armnav"   # the command's process, as the console script starts it
import armnav            # its start-up hook
try:
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(5)
except KeyboardInterrupt:   # as numpy's C extension does, before cli.main has the signals
    raise ImportError('PyCapsule_Import could not import module "datetime"') from None
"""


@pytest.mark.process
@pytest.mark.slow
def test_ctrl_c_during_the_commands_imports_is_one_line_and_exit_130_whatever_error_it_became():
    p = subprocess.run([sys.executable, "-c", STARTUP_SCRIPT], capture_output=True, env=_env(),
                       preexec_fn=_default_sigint, timeout=120)
    assert (p.returncode, p.stderr) == (130, b"armnav: interrupted\n"), p.stderr.decode()[-800:]


@pytest.mark.process
@pytest.mark.slow
def test_ctrl_c_in_the_python_api_raises_keyboard_interrupt_cleanly():
    for delay in (0.0, 0.05, 0.15, 0.3, 0.6):
        p = subprocess.Popen([sys.executable, "-c", API_SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             env=_env(), preexec_fn=_default_sigint)
        assert p.stdout.readline().strip() == b"go"
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
        if out.strip() == b"finished":
            continue
        assert (p.returncode, out.strip(), err) == (42, b"KeyboardInterrupt", b""), (delay, err.decode()[-800:])


def test_sweep_run_timeout_stops_compiled_runs(tmp_path, monkeypatch):
    """--run-timeout used to be a SIGALRM that compiled code could not see; now it is each
    run's max_wall_s (here so small that every run must stop at its first check; the SIGALRM
    backstop is turned off to show it)."""
    import contextlib
    from armnav.studies import sweep
    from armnav.scenario.sampling import SweepSpec
    monkeypatch.setattr(sweep, "_budget", lambda seconds: contextlib.nullcontext())
    run = sweep.run_sweep(armnav.long_arm(60), SweepSpec(samples=3, seed=0), tmp_path, workers=1,
                          plots=False, timeout=1e-9)
    assert [o.status for o in run.outcomes] == ["failed"] * 3
    strict_load((tmp_path / "summary.json").read_text())


def test_simulate_many_refuses_unknown_options():
    with pytest.raises(TypeError, match="simulate_many: simulate\\(\\) has no option 'max_wall'"):
        armnav.simulate_many([armnav.paper_example()], workers=1, max_wall=1.0)


def test_held_signals_hands_on_what_came_in_order():
    from armnav.support.signal_guard import guarded, held_signals
    came = []
    old = signal.signal(signal.SIGUSR1, lambda s, f: came.append("usr1"))
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with held_signals():
            os.kill(os.getpid(), signal.SIGUSR1)
            time.sleep(0.01)
            assert came == []           # held
        assert came == ["usr1"]          # handed on at the end
        with pytest.raises(KeyboardInterrupt):
            guarded(lambda: os.kill(os.getpid(), signal.SIGINT) or time.sleep(0.01))()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGUSR1, old)
        signal.signal(signal.SIGINT, old_int)
