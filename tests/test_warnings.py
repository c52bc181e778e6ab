"""A warning repeated in one process is shown once, with a count of the rest, in Python and on
the command line; recording warnings still sees each one."""

import re
import subprocess
import sys
import warnings

import pytest

import armnav
from armnav.support.errors import OrderingWarning


def _reversed(sc, k):
    lms = sc.landmarks[::-1]
    c = (lms[0].center[0] + 0.01 * k, lms[0].center[1])
    return sc.replace(landmarks=(armnav.Landmark(c, 0.5, lms[0].eta),) + lms[1:])


@pytest.mark.slow   # a fresh process: Python's once-per-place filter starts empty there
@pytest.mark.process
def test_400_scenarios_print_one_warning_and_a_count():
    code = ("import armnav\nsc = armnav.paper_example()\n"
            "for k in range(400):\n"
            "    lms = sc.landmarks[::-1]\n"
            "    c = (lms[0].center[0] + 0.01 * k, lms[0].center[1])   # each message differs\n"
            "    sc.replace(landmarks=(armnav.Landmark(c, 0.5, lms[0].eta),) + lms[1:])\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert sum("OrderingWarning: landmarks break" in line for line in lines) == 1, p.stderr
    # Python shows each distinct message once (some of the 400 repeat a text): the rest are counted
    m = re.fullmatch(r"armnav: (\d+) more OrderingWarnings like it not shown \(the first is above\)", lines[-1])
    assert m and 300 <= int(m.group(1)) <= 399, lines[-1]
    assert len(lines) <= 3   # the warning, its source line, the count


def test_recording_still_sees_every_warning(paper):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for k in range(3):
            _reversed(paper, k)
    assert sum(issubclass(w.category, OrderingWarning) for w in caught) == 3


def test_the_command_line_folds_its_warnings_too(capsys):
    from armnav.cli.commands import _flush
    caught = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for k in range(5):
            warnings.warn(f"landmarks break Def. 3's ordering: variation {k}", OrderingWarning)
        warnings.warn("something else", UserWarning)
        _flush(caught)
    err = capsys.readouterr().err.splitlines()
    assert err == ["armnav: warning: landmarks break Def. 3's ordering: variation 0",
                   "armnav: warning: something else",
                   "armnav: warning: ... and 4 more OrderingWarnings like it not shown"]
