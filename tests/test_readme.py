"""The README's two set-up commands stay true: CI runs the test one exactly as written."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci == 'pip install -e ".[test]" && python -m pytest -q'
    assert f"```sh\n{ci}\n```" in readme
    assert "```sh\npip install . && armnav run\n```" in readme
