"""The wheel a newcomer installs: ``pip install kneecosim-*.whl`` into a new
venv, then from an empty folder ``kneecosim run fes_step``, ``kneecosim report``, ``kneecosim
info KneeJoint`` and the Python API work, finding FMU sources and scenarios as package data.

The venv sees the system's site-packages so that the test downloads nothing big (the build
backend only); ``bench/wheel_acceptance.py`` repeats it in an empty venv with every dependency
from PyPI and the full report.
"""

from __future__ import annotations

import ast
import json
import zipfile

import pytest
from wheel_install import build_wheel, clean_env, make_venv, run

pytestmark = pytest.mark.slow  # every test shares the wheel build and venv install


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("wheel")
    wheel = build_wheel(root / "dist")
    bin_dir = make_venv(root / "venv", system_site_packages=True)
    env = clean_env(bin_dir, root / "fmus")
    run([str(bin_dir / "python"), "-m", "pip", "install", "-q", str(wheel)], root, env).check()
    empty = root / "empty"
    empty.mkdir()
    return {"wheel": wheel, "bin": bin_dir, "env": env, "cwd": empty, "root": root}


def _kneecosim(installed, *args: str):
    return run([str(installed["bin"] / "kneecosim"), *args], installed["cwd"], installed["env"])


def test_the_wheel_carries_its_package_data(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    assert "kneecosim/data/scenarios/fes_step.toml" in names
    assert "kneecosim/data/sweeps/fes_patients.toml" in names
    assert "kneecosim/fmus/native/knee_joint.c" in names
    assert any(n.endswith("licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "bench/")) for n in names)


def test_the_installed_package_is_the_wheel_not_the_checkout(installed):
    step = run(
        [str(installed["bin"] / "python"), "-c", "import kneecosim; print(kneecosim.__file__)"],
        installed["cwd"],
        installed["env"],
    ).check()
    assert str(installed["root"] / "venv") in step.stdout


def test_run_by_name_from_an_empty_folder(installed):
    _kneecosim(installed, "run", "fes_step", "--out", "x", "--stop-time", "3").check()
    out = installed["cwd"] / "x"
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert list(out.rglob("results.csv")) and (out / "figure.png").is_file()  # per case


def test_info_and_list_from_an_empty_folder(installed):
    info = _kneecosim(installed, "info", "KneeJoint").check().stdout
    assert any(line.split()[:4] == ["phi", "output", "Real", "rad"] for line in info.splitlines())
    assert "fes_step" in _kneecosim(installed, "list").check().stdout


def test_report_from_an_empty_folder(installed):
    _kneecosim(installed, "report", "--out", "r", "--only", "fes_step", "--bench-repeat", "1",
               "--quiet").check()  # fmt: skip
    assert (installed["cwd"] / "r" / "index.html").stat().st_size > 10_000


def test_python_api_from_an_empty_folder(installed):
    code = "import kneecosim; print(kneecosim.run('fes_step', stop_time=3).to_pandas().shape)"
    step = run([str(installed["bin"] / "python"), "-c", code], installed["cwd"], installed["env"])
    rows, columns = ast.literal_eval(step.check().stdout.strip().splitlines()[-1])
    # 0..3 s at the 1 ms base step: 3001 rows per case of fes_step, one table of all cases
    assert rows % 3001 == 0 and rows >= 3001 and columns >= 2


def test_nothing_is_written_beside_the_outputs(installed):
    # runs in file order, after the commands above
    assert {p.name for p in installed["cwd"].iterdir()} <= {"r", "x"}
