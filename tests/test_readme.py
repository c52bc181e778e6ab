"""The README's two set-up commands stay true: CI runs the test one exactly as written."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci == 'pip install -e ".[test]" && python -m pytest -q'
    assert f"```sh\n{ci}\n```" in readme
    assert "```sh\npip install . && armnav run\n```" in readme


def _toml_blocks(text):
    import re
    return re.findall(r"```toml\n(.*?)```", text, flags=re.S)


def test_readme_toml_examples_are_valid():
    import tomllib

    import armnav
    from armnav.sampling import SweepSpec
    from armnav.tune import TuneSpec
    blocks = _toml_blocks((ROOT / "README.md").read_text())
    scenario = armnav.from_dict(tomllib.loads(blocks[0]))
    assert scenario.arm.n == 6
    tables = tomllib.loads(blocks[1])
    SweepSpec.from_table(tables["sweep"]).check(scenario)
    TuneSpec.from_table(tables["tune"])
    from armnav.physics.spec import PhysicsSpec, resolve
    physics = [b for b in blocks if b.startswith("[physics]")]
    assert len(physics) == 1
    resolve(PhysicsSpec.from_table(tomllib.loads(physics[0])["physics"]), scenario)
