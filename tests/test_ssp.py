"""SSP 1.0 packages: `kneecosim export-ssp` and `kneecosim run X.ssp`.

A scenario exported and run again gives byte-identical results.csv; the SSD is valid against the
SSP 1.0 schema (fmpy's copy) and fmpy's SSP reader sees the system; a package written by hand (no
kneecosim annotation, parameters in a separate .ssv) loads and runs; bad packages are refused in
one line.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from fmpy.ssp.ssd import read_ssd

from kneecosim.cli import main
from kneecosim.fmus.build import PACKAGE_ROOT, build_fmu
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import ScenarioError, load_scenario
from kneecosim.orchestration.ssp.read import export_ssp, load_ssp

SCENARIO = """
connections = ["knee.phi -> muscle.phi", "knee.dphi -> muscle.dphi",
               "muscle.torque -> knee.tau_muscle"]
record = ["knee.phi", "knee.dphi", "muscle.torque", "muscle.Fc"]

[simulation]
name = "knee_muscle"
description = "constant stimulation lifts the shank; a disturbance at 0.6 s"
stop_time = 1.2
step = 0.001
output_interval = 0.002
algorithm = "gauss-seidel"

[components.muscle]
fmu = "DemarQuadriceps"
step = 0.002
parameters = { model = "simplified", pulse_width = 0.0003 }

[components.knee]
fmu = "KneeJoint"
parameters = { phi0 = 1.4, J = 0.1682 }

[[events]]
time = 0.6
set = { "knee.tau_disturbance" = -2.5 }

[[metrics]]
name = "final_angle"
kind = "final_value"
signal = "knee.phi"
"""


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture()
def scenario_file(tmp_path) -> Path:
    path = tmp_path / "knee_muscle.toml"
    path.write_text(SCENARIO)
    return path


def test_round_trip_gives_identical_results(scenario_file, tmp_path, build_dir):
    bd = ["--build-dir", str(build_dir), "--quiet"]
    assert main(["run", str(scenario_file), "--out", str(tmp_path / "toml"), *bd]) == 0
    ssp = tmp_path / "knee_muscle.ssp"
    assert (
        main(["export-ssp", str(scenario_file), "--out", str(ssp), "--build-dir", str(build_dir)])
        == 0
    )
    assert main(["run", str(ssp), "--out", str(tmp_path / "ssp"), *bd]) == 0
    # and once more: an SSP exported from the SSP
    ssp2 = tmp_path / "again.ssp"
    assert main(["export-ssp", str(ssp), "--out", str(ssp2)]) == 0
    assert main(["run", str(ssp2), "--out", str(tmp_path / "ssp2"), *bd]) == 0
    reference = (tmp_path / "toml" / "results.csv").read_bytes()
    assert len(reference.splitlines()) == 602  # header + 0..1.2 s every 2 ms
    assert (tmp_path / "ssp" / "results.csv").read_bytes() == reference
    assert (tmp_path / "ssp2" / "results.csv").read_bytes() == reference
    summaries = [json.loads((tmp_path / d / "summary.json").read_text()) for d in ("toml", "ssp")]
    assert summaries[0]["metrics"] == summaries[1]["metrics"]
    assert summaries[1]["order"] == summaries[0]["order"]


def test_the_package_is_valid_ssp(scenario_file, tmp_path, build_dir):
    ssp = export_ssp(
        load_scenario(scenario_file), tmp_path / "x.ssp", lambda n: build_fmu(n, build_dir)
    )
    with zipfile.ZipFile(ssp) as zf:
        names = sorted(zf.namelist())
    assert names == [
        "SystemStructure.ssd",
        "resources/DemarQuadriceps.fmu",
        "resources/KneeJoint.fmu",
    ]
    ssd = read_ssd(str(ssp), validate=True)  # raises on a schema violation
    assert ssd.version == "1.0" and ssd.name == "knee_muscle"
    elements = {e.name: e for e in ssd.system.elements}
    assert set(elements) == {"muscle", "knee"}
    assert elements["knee"].source == "resources/KneeJoint.fmu"
    assert {c.name for c in elements["knee"].connectors} >= {"phi", "dphi", "tau_muscle"}
    pairs = {
        (c.startElement, c.startConnector, c.endElement, c.endConnector)
        for c in ssd.system.connections
    }
    assert ("muscle", "torque", "knee", "tau_muscle") in pairs and len(pairs) == 3
    assert {u.name for u in ssd.units} >= {"rad", "N.m"}


def test_loaded_scenario_equals_the_exported_one(tmp_path, build_dir):
    path = PACKAGE_ROOT / "scenarios" / "fes_step.toml"
    if not path.exists():
        pytest.skip("scenarios/fes_step.toml not written yet")
    original = load_scenario(path)
    ssp = export_ssp(original, tmp_path / "fes_step.ssp", lambda n: build_fmu(n, build_dir))
    loaded = load_ssp(ssp)
    for field in (
        "name",
        "description",
        "start_time",
        "stop_time",
        "step",
        "algorithm",
        "output_interval",
        "connections",
        "events",
        "record",
        "metrics",
        "criteria",
        "plot",
        "order",
    ):
        assert getattr(loaded, field) == getattr(original, field), field
    assert list(loaded.components) == list(original.components)
    for name, comp in original.components.items():
        got = loaded.components[name]
        assert got.step == comp.step and got.parameters == comp.parameters, name
        assert Path(got.fmu).is_file() and Path(got.fmu).suffix == ".fmu"


def test_a_hand_written_package_loads_and_runs(tmp_path, build_dir):
    """No kneecosim annotation, parameters in an .ssv file: an SSP from another tool."""
    ssd = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="pendulum"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
  xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssd:System name="pendulum">
    <ssd:Elements>
      <ssd:Component name="leg" source="resources/plant.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/leg.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.5"/>
</ssd:SystemStructureDescription>
"""
    ssv = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="leg"
  xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssv:Parameters>
    <ssv:Parameter name="phi0"><ssv:Real value="0.25"/></ssv:Parameter>
    <ssv:Parameter name="tau_disturbance"><ssv:Real value="-1.5"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""
    package = tmp_path / "hand.ssp"
    with zipfile.ZipFile(package, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.writestr("resources/leg.ssv", ssv)
        zf.write(build_fmu("KneeJoint", build_dir), "resources/plant.fmu")
    read_ssd(str(package), validate=True)  # it is valid SSP, not just readable by us
    scenario = load_ssp(package)
    assert scenario.algorithm == "jacobi" and scenario.record is None
    assert scenario.components["leg"].parameters == {"phi0": 0.25, "tau_disturbance": -1.5}
    summary, data = run_single(scenario, None, lambda n: build_fmu(n, build_dir))
    assert summary["status"] == "ok"
    assert data["leg.phi"][0] == 0.25 and data["leg.phi"][-1] > 0.25  # flexion torque lifts it
    assert set(data) == {"time", "leg.phi", "leg.dphi"}  # every Real output by default


@pytest.mark.parametrize(
    "content, message",
    [
        (None, "not an SSP package"),
        ({"readme.txt": "x"}, "has no SystemStructure.ssd"),
        (
            {
                "SystemStructure.ssd": '<ssd:SystemStructureDescription version="1.0" name="n" '
                'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">'
                '<ssd:System name="s"><ssd:Elements><ssd:System name="inner"/>'
                "</ssd:Elements></ssd:System></ssd:SystemStructureDescription>"
            },
            "only FMU components",
        ),
        (
            {
                "SystemStructure.ssd": '<ssd:SystemStructureDescription version="1.0" name="n" '
                'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">'
                '<ssd:System name="s"><ssd:Elements><ssd:Component name="c" '
                'source="resources/missing.fmu"/></ssd:Elements></ssd:System>'
                "</ssd:SystemStructureDescription>"
            },
            "not an FMU in the package",
        ),
    ],
    ids=["not-zip", "no-ssd", "nested-system", "missing-fmu"],
)
def test_bad_packages_are_refused_in_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "bad.ssp"
    if content is None:
        path.write_text("this is not a zip file")
    else:
        with zipfile.ZipFile(path, "w") as zf:
            for name, text in content.items():
                zf.writestr(name, text)
    with pytest.raises(ScenarioError, match=message):
        load_ssp(path)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err
