"""pyproject's promises: the Python floor, the extras, package data found through
importlib.resources, and .ci/run running exactly the README's test command."""

from __future__ import annotations

import fnmatch
import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from kneecosim.resources import scenarios_dir, shipped_scenarios, shipped_sweeps, sweeps_dir

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_FOLDERS = ("kneecosim", "models", "fmus", "orchestration")


def readme_commands() -> tuple[str, str]:
    """The README's two set-up commands: (install and first run, tests)."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"\n\n    (pip install [^\n]+)\n", text)
    assert len(blocks) >= 2, "the README's set-up section lost its two commands"
    return blocks[0], blocks[1]


def _names(requirements: list[str]) -> set[str]:
    return {Requirement(r).name.lower() for r in requirements}


def test_python_floor_matches_the_code():
    floor = SpecifierSet(PYPROJECT["project"]["requires-python"])
    unconditional = [
        p
        for folder in PACKAGE_FOLDERS
        for p in (ROOT / folder).rglob("*.py")
        if re.search(r"^import tomllib$", p.read_text(), flags=re.M)
    ]
    assert unconditional, "no module imports tomllib: revisit the floor"
    assert "3.10" not in floor and "3.11" in floor  # tomllib is new in 3.11


def test_extras_test_with_opensim_dev_with_ruff():
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert "kneecosim[opensim]" in extras["test"] and "ruff" not in _names(extras["test"])
    assert "opensim" in _names(extras["opensim"])
    dev = _names(extras["dev"])
    assert "ruff" in dev and any(r.startswith("kneecosim[test]") for r in extras["dev"])
    assert {"pydantic", "jinja2", "pandas"} <= _names(PYPROJECT["project"]["dependencies"])


def test_no_skip_is_silent():
    assert "-rs" in PYPROJECT["tool"]["pytest"]["ini_options"]["addopts"].split()


def test_ci_runs_ruff_installs_chromium_and_runs_the_readme_test_command():
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    code = [ln for ln in lines if ln and not ln.startswith("#")]
    assert "ruff check ." in code and "ruff format --check ." in code
    assert any("apt-get install" in ln for ln in code)
    assert "command -v chromium >/dev/null 2>&1 || apt_install chromium" in code
    assert any(ln.startswith("command -v octave-cli") and "apt_install octave" in ln for ln in code)
    assert code[-1] == readme_commands()[1]


def test_readme_test_command_installs_the_test_extra():
    install, tests = readme_commands()
    assert tests.endswith("&& pytest") and "[test]" in tests
    assert "kneecosim run" in install


def test_scenarios_and_sweeps_are_package_data():
    setuptools = PYPROJECT["tool"]["setuptools"]
    assert setuptools["package-dir"]["kneecosim.data.scenarios"] == "scenarios"
    assert setuptools["package-dir"]["kneecosim.data.sweeps"] == "sweeps"
    for package, folder in (
        ("kneecosim.data.scenarios", "scenarios"),
        ("kneecosim.data.sweeps", "sweeps"),
    ):
        assert package in setuptools["packages"]
        patterns = setuptools["package-data"][package]
        for f in (ROOT / folder).iterdir():
            if f.is_file() and f.suffix != ".py" and f.name != ".gitignore":
                assert any(fnmatch.fnmatch(f.name, pat) for pat in patterns), f


def test_shipped_files_are_found_through_importlib_resources():
    assert set(shipped_scenarios()) == {p.stem for p in (ROOT / "scenarios").glob("*.toml")}
    assert set(shipped_sweeps()) == {p.stem for p in (ROOT / "sweeps").glob("*.toml")}
    assert "fes_step" in shipped_scenarios() and "fes_patients" in shipped_sweeps()
    # siblings in the installed package as in the repository: a sweep's relative base resolves
    assert scenarios_dir().parent == sweeps_dir().parent
    for sweep in shipped_sweeps().values():
        base = tomllib.loads(sweep.read_text()).get("base")
        if isinstance(base, str) and base.endswith(".toml"):
            assert (sweep.parent / base).resolve().is_file(), (sweep.name, base)
