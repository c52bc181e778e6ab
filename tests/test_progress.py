"""The progress helper: a bar on a terminal, silence elsewhere; the driver reports time."""

import io

import pytest

import armnav
from armnav.support import progress
from armnav.support.progress import progress_bar, time_progress


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_off_when_not_a_terminal(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    out = io.StringIO()
    assert not progress.enabled(out)
    with progress_bar(10, "work", file=out) as bar:
        for _ in range(10):
            bar.update()
        bar.advance_to(10)
        bar.set_postfix_str("x")
    assert out.getvalue() == ""
    assert bar.n == 10


def test_off_in_ci_even_on_a_terminal(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert not progress.enabled(_Tty())


def test_on_a_terminal(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    out = _Tty()
    assert progress.enabled(out)
    with progress_bar(4, "work", unit="run", file=out, delay=0) as bar:
        for _ in range(4):
            bar.update()
    assert "work:" in out.getvalue() and "/4" in out.getvalue()   # drawn (then cleared: leave=False)


def test_time_bar_is_throttled_and_ends_full(monkeypatch):
    out = _Tty()
    with time_progress(10.0, enable=True, file=out) as report:
        report.interval = 0.0
        for k in range(10_000):
            report(k * 1e-4)        # steps below total/500: mostly ignored
        assert report.bar.n < 1.0
        bar = report.bar
    assert bar.n == pytest.approx(10.0)


def test_simulate_reports_time_up_to_the_end():
    seen = []
    res = armnav.simulate(armnav.paper_example(t_final=2.0), progress=seen.append)
    assert seen and max(seen) == pytest.approx(2.0)
    assert min(seen) >= 0.0
    quiet = armnav.simulate(armnav.paper_example(t_final=2.0))
    assert quiet.switch_times == pytest.approx(res.switch_times)   # reporting changes nothing


def test_simulate_progress_true_is_quiet_off_a_terminal(capsys):
    armnav.simulate(armnav.paper_example(t_final=1.0), progress=True)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""
