"""The install hint of an optional extra works where armnav came from: PyPI or a clone."""

import json
from pathlib import Path

import pytest

from armnav.support import extras

ROOT = Path(__file__).resolve().parents[1]


class _Dist:
    def __init__(self, direct_url):
        self.direct_url = direct_url

    def read_text(self, name):
        return None if self.direct_url is None else json.dumps(self.direct_url)


@pytest.fixture
def installed(monkeypatch):
    """Pretend armnav was installed by pip with this direct_url.json (None: from an index)."""
    from importlib import metadata

    def use(direct_url, *, from_src=False):
        monkeypatch.setattr(metadata, "distribution", lambda name: _Dist(direct_url))
        if not from_src:   # not a clone's src/ on PYTHONPATH either
            monkeypatch.setattr(extras, "__file__", "/usr/lib/python3/site-packages/armnav/extras.py")
    return use


def test_an_index_install_gets_the_package_name(installed):
    installed(None)
    assert extras.install_hint("tune") == 'pip install "armnav[tune]"'


def test_a_clone_gets_its_folder(installed, monkeypatch, tmp_path):
    installed({"url": f"file://{tmp_path}", "dir_info": {}})
    monkeypatch.chdir(tmp_path)
    assert extras.install_hint("tune") == 'pip install ".[tune]"'      # `pip install .` from the clone
    installed({"url": f"file://{tmp_path}", "dir_info": {"editable": True}})
    assert extras.install_hint("view") == 'pip install -e ".[view]"'   # the README's test set-up
    monkeypatch.chdir("/")
    assert extras.install_hint("view") == f'pip install -e "{tmp_path}[view]"'


def test_a_clone_on_pythonpath_gets_its_root(installed, monkeypatch):
    from importlib import metadata
    monkeypatch.setattr(metadata, "distribution", lambda name: (_ for _ in ()).throw(metadata.PackageNotFoundError))
    monkeypatch.chdir(ROOT)
    assert extras.install_hint("physics") == 'pip install -e ".[physics]"'


def test_the_tune_message_uses_it(installed, monkeypatch):
    import sys
    from armnav.studies import tune
    from armnav.support.errors import ScenarioError
    installed(None)
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(ScenarioError, match=r'needs Optuna \(the `tune` extra\): pip install "armnav\[tune\]"'):
        tune._optuna()
