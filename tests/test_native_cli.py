"""``--native`` on the command line: build the twins, run a scenario with them,
package them in an SSP."""

from __future__ import annotations

import csv
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from kneecosim.app.native import native_names
from kneecosim.cli import main
from kneecosim.fmus.build import PACKAGE_ROOT
from kneecosim.fmus.native_fmu import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

FES_STEP = PACKAGE_ROOT / "scenarios" / "fes_step.toml"


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


def column(path: Path, name: str) -> np.ndarray:
    with path.open() as f:
        rows = list(csv.reader(row for row in f if not row.startswith("#")))
    index = rows[0].index(name)
    return np.array([float(r[index]) for r in rows[1:]])


def test_build_native_builds_every_twin(build_dir, capsys):
    assert main(["build", "--native", "--build-dir", str(build_dir)]) == 0
    built = [Path(line).stem for line in capsys.readouterr().out.split()]
    assert built == native_names() and len(built) >= 7
    assert main(["build", "--native", "Stimulator", "--build-dir", str(build_dir)]) == 0
    assert Path(capsys.readouterr().out.strip()).name == "StimulatorC.fmu"


def test_run_native_gives_the_python_result(build_dir, tmp_path, capsys):
    common = [str(FES_STEP), "--stop-time", "6.0", "--build-dir", str(build_dir), "--quiet"]
    assert main(["run", *common, "--out", str(tmp_path / "py")]) == 0
    assert main(["run", *common, "--native", "--out", str(tmp_path / "c")]) == 0
    err = capsys.readouterr().err
    assert "native: " in err and "knee -> KneeJointC" in err and "muscle -> DemarQuadricepsC" in err
    py_files = sorted((tmp_path / "py").glob("**/results.csv"))  # one per case
    c_files = sorted((tmp_path / "c").glob("**/results.csv"))
    assert py_files and [f.relative_to(tmp_path / "py") for f in py_files] == [
        f.relative_to(tmp_path / "c") for f in c_files
    ]
    for py_file, c_file in zip(py_files, c_files):
        py, c = column(py_file, "knee.phi"), column(c_file, "knee.phi")
        assert len(py) == len(c) > 100 and np.max(np.abs(py - c)) <= 1e-6


def test_export_ssp_native_packages_the_twins(build_dir, tmp_path):
    out = tmp_path / "fes_step.ssp"
    assert (
        main(
            [
                "export-ssp",
                str(FES_STEP),
                "--native",
                "--out",
                str(out),
                "--build-dir",
                str(build_dir),
            ]
        )
        == 0
    )
    with zipfile.ZipFile(out) as zf:
        names = zf.namelist()
    assert any(n.endswith("KneeJointC.fmu") for n in names)
    assert any(n.endswith("DemarQuadricepsC.fmu") for n in names)
    assert not any(n.endswith("/KneeJoint.fmu") or n == "resources/KneeJoint.fmu" for n in names)


def test_build_native_fmi3_builds_every_twin_as_fmi3(build_dir, capsys):
    assert main(["build", "--native", "--fmi", "3", "--build-dir", str(build_dir)]) == 0
    built = [Path(line) for line in capsys.readouterr().out.split()]
    assert [p.stem for p in built] == native_names() and len(built) >= 10
    assert {p.parent.name for p in built} == {"fmi3"}
    assert {fmpy.read_model_description(str(p)).fmiVersion for p in built} == {"3.0"}


def test_run_native_fmi3_gives_the_python_result(build_dir, tmp_path, capsys):
    common = [str(FES_STEP), "--stop-time", "3.0", "--build-dir", str(build_dir), "--quiet"]
    assert main(["run", *common, "--out", str(tmp_path / "py")]) == 0
    assert main(["run", *common, "--native", "--fmi", "3", "--out", str(tmp_path / "c3")]) == 0
    py_files = sorted((tmp_path / "py").glob("**/results.csv"))
    c_files = sorted((tmp_path / "c3").glob("**/results.csv"))
    assert py_files and len(py_files) == len(c_files)
    for py_file, c_file in zip(py_files, c_files):
        py, c = column(py_file, "knee.phi"), column(c_file, "knee.phi")
        assert len(py) == len(c) > 100 and np.max(np.abs(py - c)) <= 1e-6


def test_export_ssp_native_fmi3_packages_fmi3_twins(build_dir, tmp_path):
    out = tmp_path / "aan_assist.ssp"
    scenario = PACKAGE_ROOT / "scenarios" / "aan_assist.toml"
    args = ["export-ssp", str(scenario), "--native", "--fmi", "3", "--out", str(out)]
    assert main([*args, "--build-dir", str(build_dir)]) == 0
    with zipfile.ZipFile(out) as zf:
        fmus = [n for n in zf.namelist() if n.endswith(".fmu")]
        assert sorted(Path(n).stem for n in fmus) == sorted(
            ["ReferenceC", "WearerC", "EmgTorqueEstimatorC", "OrthosisControllerC"]
            + ["OrthosisEncoderC", "OrthosisMotorC", "KneeJointC"]
        )
        zf.extractall(tmp_path / "ssp")
    for name in fmus:
        assert fmpy.read_model_description(str(tmp_path / "ssp" / name)).fmiVersion == "3.0"
