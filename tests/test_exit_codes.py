"""Bad input is one line and exit 2, never exit 3.

Malformed SSP packages, malformed sweep files, an ``export-ssp`` into a folder, under a file or
into an unwritable place (leaving no temporary package), a ``--build-dir`` that is a file, an
``export-ssp --set`` on an unknown variable (refused before anything is written), an FMI 1.0
FMU, and a huge value quoted in an error (cut to a sane length).
"""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import pytest
from test_crash_guard import crash_fmu  # noqa: F401 - the fixture: its library runs Big.fmu
from test_faults import run_cli

from kneecosim.errors import MAX_MESSAGE
from kneecosim.orchestration.master import fmu_file


@pytest.fixture()
def knee_scenario(resolve, tmp_path) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(
        f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.knee]\nfmu = "'
        f'{resolve("KneeJoint")}"\nparameters = {{ phi0 = 0.3 }}\n'
    )
    return path


def _expect_usage_error(argv: list[str], folder: Path, *needles: str):
    outcome = run_cli(argv, folder / "unused", add_out=False)
    assert outcome.code == 2, (outcome.code, outcome.stderr)
    assert outcome.stderr.count("\n") == 1 and outcome.stderr.startswith("kneecosim: error: ")
    for needle in needles:
        assert needle in outcome.stderr, outcome.stderr
    assert "Traceback" not in outcome.stderr
    return outcome


def _mutated_ssp(source: Path, dest: Path, pattern: bytes, replacement: bytes) -> Path:
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(dest, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "SystemStructure.ssd":
                changed = re.sub(pattern, replacement, data, count=1)
                assert changed != data, pattern
                data = changed
            dst.writestr(info, data)
    return dest


@pytest.mark.parametrize(
    "pattern, replacement, needle",
    [
        (rb'startTime="[^"]*"', b'startTime="abc"', "startTime"),
        (rb'"simulation"', b'"simulation" oops', "not valid JSON"),
        (rb'(<ssv:Real value=")[^"]*"', rb'\1abc"', "'abc' is not a number"),
    ],
    ids=["startTime-abc", "annotation-json", "ssv-value-abc"],
)
def test_malformed_ssp_packages(knee_scenario, tmp_path, pattern, replacement, needle):
    good = tmp_path / "good.ssp"
    assert run_cli(["export-ssp", str(knee_scenario), "--out", str(good)], good, False).code == 0
    bad = _mutated_ssp(good, tmp_path / "bad.ssp", pattern, replacement)
    _expect_usage_error(
        ["run", str(bad), "--out", str(tmp_path / "o"), "--quiet"], tmp_path, needle
    )


def test_a_folder_named_like_a_package(tmp_path):
    (tmp_path / "x.ssp").mkdir()
    _expect_usage_error(["run", str(tmp_path / "x.ssp"), "--out", str(tmp_path / "o")], tmp_path)


def _sweep_files(folder: Path, scenario: Path) -> Path:
    (folder / "base.toml").write_text(scenario.read_text())
    path = folder / "sw.toml"
    path.write_text(
        '[sweep]\nname = "x"\nbase = "base.toml"\n[[parameters]]\nname = "knee.phi0"\n'
        "values = [0.1, 0.2]\n"
    )
    return path


def test_malformed_sweep_invocations(knee_scenario, tmp_path):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 4)
    _expect_usage_error(["sweep", str(binary), "--out", str(tmp_path / "o")], tmp_path, "binary")
    (tmp_path / "folder.toml").mkdir()
    _expect_usage_error(["sweep", str(tmp_path / "folder.toml")], tmp_path, "folder.toml")
    sweep = _sweep_files(tmp_path, knee_scenario)
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    _expect_usage_error(
        ["sweep", str(sweep), "--out", str(a_file), "--workers", "0"], tmp_path, f"--out {a_file}"
    )


@pytest.mark.parametrize("where", ["folder", "under-a-file", "unwritable"])
def test_export_ssp_into_a_bad_out_leaves_nothing(knee_scenario, tmp_path, where):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    out = {
        "folder": tmp_path / "pkg.ssp",
        "under-a-file": a_file / "pkg.ssp",
        "unwritable": Path("/sys/kneecosim_i13_pkg.ssp"),  # sysfs: refused even to root
    }[where]
    if where == "folder":
        out.mkdir()
    _expect_usage_error(["export-ssp", str(knee_scenario), "--out", str(out)], tmp_path, str(out))
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize("command", ["run", "export-ssp", "build"])
def test_a_build_dir_that_is_a_file(tmp_path, command):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    scenario = tmp_path / "k.toml"
    scenario.write_text(
        '[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.knee]\nfmu = "KneeJoint"\n'
    )
    argv = {
        "run": ["run", str(scenario), "--out", str(tmp_path / "o")],
        "export-ssp": ["export-ssp", str(scenario), "--out", str(tmp_path / "k.ssp")],
        "build": ["build", "KneeJoint"],
    }[command]
    _expect_usage_error([*argv, "--build-dir", str(a_file)], tmp_path, "is a file, not a folder")


def test_export_ssp_set_on_an_unknown_variable_writes_nothing(knee_scenario, tmp_path):
    out = tmp_path / "set.ssp"
    _expect_usage_error(
        ["export-ssp", str(knee_scenario), "--out", str(out), "--set", "knee.gain=99"],
        tmp_path,
        "knee.gain",
        "no variable 'gain'",
    )
    assert not out.exists() and not list(tmp_path.glob("*.tmp"))


FMI1 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="Old" modelIdentifier="Old"
  guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}" numberOfContinuousStates="0"
  numberOfEventIndicators="0">
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <Implementation><CoSimulation_StandAlone><Capabilities/></CoSimulation_StandAlone>
  </Implementation>
</fmiModelDescription>
"""


def test_an_fmi_1_fmu_is_named_as_unsupported(tmp_path):
    fmu = tmp_path / "Old.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", FMI1)
        zf.writestr("binaries/linux64/Old.so", b"\x7fELF not really")
    scenario = tmp_path / "old.toml"
    scenario.write_text(
        f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.old]\nfmu = "{fmu}"\n'
    )
    outcome = _expect_usage_error(
        ["run", str(scenario), "--out", str(tmp_path / "o")], tmp_path, "FMI 1.0 is not supported"
    )
    assert "fmi2" not in outcome.stderr


def test_a_huge_value_in_an_error_is_cut(knee_scenario, tmp_path):
    huge = "x" * 5_000_000  # a 5 MB value quoted back in the message
    outcome = _expect_usage_error(
        ["run", str(knee_scenario), "--out", str(tmp_path / "o"), "--set", f"knee.phi0={huge}"],
        tmp_path,
        "characters cut",
        "knee.phi0",
    )
    assert len(outcome.stderr) < MAX_MESSAGE + 200


def test_a_huge_model_description_error_is_cut(crash_fmu, tmp_path):  # noqa: F811
    """A plot signal misspelt against an FMU of 50000 outputs: the error lists the recorded
    columns (all of them by default), a 0.6 MB line before it was cut. (50000, not the issue's
    200000, to keep the suite fast: the cut does not depend on the length.)"""
    n = 50_000
    variables = "".join(
        f'<ScalarVariable name="v{i}" valueReference="{i}" causality="output" '
        f'variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>'
        for i in range(n)
    )
    description = (
        '<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" '
        'modelName="Big" guid="{0}" variableNamingConvention="flat"><CoSimulation '
        f'modelIdentifier="Big"/><ModelVariables>{variables}</ModelVariables><ModelStructure>'
        '<Outputs><Unknown index="1"/></Outputs></ModelStructure></fmiModelDescription>'
    )
    fmu = tmp_path / "Big.fmu"
    with zipfile.ZipFile(crash_fmu) as src, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as dst:
        library = next(n for n in src.namelist() if n.startswith("binaries/"))
        dst.writestr(library.replace("RelCrash", "Big"), src.read(library))
        dst.writestr("modelDescription.xml", description)
    scenario = tmp_path / "big.toml"
    scenario.write_text(
        f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.big]\nfmu = "{fmu}"\n'
        '[plot]\n[[plot.panels]]\nsignals = ["big.nosuch"]\n'
    )
    outcome = _expect_usage_error(
        ["run", str(scenario), "--out", str(tmp_path / "o")], tmp_path, "'big.nosuch'", "cut"
    )
    assert len(outcome.stderr) < MAX_MESSAGE + 200
    assert f"big.v{n - 1}" in outcome.stderr  # the head and the tail of the list are both there


@pytest.mark.parametrize(
    "raised, code",
    [(TypeError("a bug of the master"), 3), (Exception("Unsupported FMI version: 9.0"), 2)],
    ids=["bug", "fmpy-refusal"],
)
def test_only_an_unreadable_fmu_is_bad_input(resolve, tmp_path, monkeypatch, raised, code):
    """Reading an FMU: fmpy's own refusal (a bare Exception) is bad input, exit 2, naming the
    component; any other exception there is a bug of the master, exit 3, never exit 2."""
    fmu = tmp_path / "Knee.fmu"
    shutil.copyfile(resolve("KneeJoint"), fmu)  # a new file: not in the parsed-FMU cache
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.knee]\nfmu = "{fmu}"\n'
    )

    def read_model_description(*args, **kwargs):
        raise raised

    monkeypatch.setattr(fmu_file.fmpy, "read_model_description", read_model_description)
    monkeypatch.setenv("KNEECOSIM_CRASH_GUARD", "0")
    outcome = run_cli(["run", str(scenario)], tmp_path / "out")
    assert outcome.code == code, outcome.stderr
    if code == 2:
        assert "component 'knee': cannot read FMU" in outcome.stderr
    else:
        assert "a bug of the master" in outcome.stderr and "cannot read FMU" not in outcome.stderr
