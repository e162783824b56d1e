"""Algebraic loops through foreign FMUs with direct feedthrough.

Two tiny FMI 2.0 FMUs compiled here from C, ``y = k * u`` (direct feedthrough, no units, like
many foreign FMUs), one declaring
it in ModelStructure and one that leaves ``dependencies`` out (as many tools do). Connected in
a loop:
- declared feedthrough -> the master refuses with a one-line error naming the loop;
- undeclared -> the master assumes feedthrough but only warns (AlgebraicLoopWarning) and runs,
  with a one-step delay where it cuts the loop (documented choice: many tools omit the
  attribute while their outputs are states, and refusing them all would refuse valid systems);
- a loop closed through a state (the knee) is no algebraic loop, whatever the gains declare.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from kneecosim.cli import main
from kneecosim.fmus.build import build_fmu
from kneecosim.fmus.native_fmu import build_c_fmu, find_compiler
from kneecosim.orchestration.master.graph import AlgebraicLoopWarning
from kneecosim.orchestration.master.system import System
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import ScenarioError, scenario_from_dict

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

GUID = "{6f1d3c2a-6a43-4d0e-9f65-1b2c3d4e5f60}"


def gain_xml(identifier: str, declared: bool) -> str:
    deps = ' dependencies="2" dependenciesKind="dependent"' if declared else ""
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{GUID}"
  description="Test FMU (C): y = k u, direct feedthrough" generationTool="kneecosim tests">
  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="k" valueReference="0" causality="parameter" variability="fixed"
      description="gain"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" description="input">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" initial="calculated"
      description="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3"{deps}/></Outputs>
    <InitialUnknowns><Unknown index="3"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


GAIN_C = r"""
#include <stdlib.h>
#include "fmi2Functions.h"
typedef struct { double v[3]; } Gain;
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[]) {
    (void)c; (void)on; (void)n; (void)k; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
    const fmi2CallbackFunctions *f, fmi2Boolean visible, fmi2Boolean logging) {
    Gain *g = (Gain *)calloc(1, sizeof(Gain));
    (void)name; (void)type; (void)guid; (void)res; (void)f; (void)visible; (void)logging;
    g->v[0] = 0.5;
    return g;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0,
    fmi2Boolean d, fmi2Real t1) { (void)c; (void)a; (void)b; (void)t0; (void)d; (void)t1;
    return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Gain *g = (Gain *)c;
    g->v[2] = g->v[0] * g->v[1];  /* feedthrough: y follows u at once */
    for (size_t i = 0; i < n; i++) { if (vr[i] > 2) return fmi2Error; v[i] = g->v[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Real v[]) {
    Gain *g = (Gain *)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] > 1) return fmi2Error; g->v[vr[i]] = v[i]; }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no) {
    (void)c; (void)t; (void)h; (void)no; return fmi2OK;
}
"""

IMPLEMENTED = {
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2SetReal",
    "fmi2DoStep",
}


@pytest.fixture(scope="module")
def gains(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("gains")
    stubs = {n for n in dir(FMU2Slave) if n.startswith("fmi2")} - IMPLEMENTED
    out = {}
    for kind, declared in (("declared", True), ("undeclared", False)):
        ident = f"Gain_{kind}"
        out[kind] = build_c_fmu(
            folder / f"{ident}.fmu",
            ident,
            gain_xml(ident, declared),
            {"gain.c": GAIN_C},
            stubs=stubs,
        )
    return out


def loop_scenario(fmu_a: Path, fmu_b: Path, path: Path | None = None):
    return scenario_from_dict(
        {
            "simulation": {"stop_time": 0.01, "step": 1e-3},
            "components": {"a": {"fmu": str(fmu_a)}, "b": {"fmu": str(fmu_b)}},
            "connections": ["a.y -> b.u", "b.y -> a.u"],
        },
        path,
    )


def test_the_test_fmus_are_valid(gains):
    for path in gains.values():
        assert validate_fmu(str(path)) == []


def test_declared_feedthrough_loop_is_an_error(gains):
    with pytest.raises(ScenarioError) as err:
        System(loop_scenario(gains["declared"], gains["declared"]), build_fmu)
    message = str(err.value)
    assert "algebraic loop" in message and "\n" not in message
    assert "a.y" in message and "b.u" in message and "b.y" in message and "a.u" in message


def test_cli_reports_the_loop_in_one_line(gains, tmp_path, capsys):
    scenario = tmp_path / "loop.toml"
    scenario.write_text(
        f'connections = ["a.y -> b.u", "b.y -> a.u"]\n[simulation]\nstop_time = 0.01\n'
        f'[components.a]\nfmu = "{gains["declared"]}"\n[components.b]\n'
        f'fmu = "{gains["declared"]}"\n'
    )
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "algebraic loop" in err and err.startswith("kneecosim: error")


def test_a_loop_closed_only_by_an_assumption_is_a_warning(gains):
    """a declares y(u), b says nothing: the loop closes only through b's assumed feedthrough."""
    with pytest.warns(AlgebraicLoopWarning, match="possible algebraic loop"):
        system = System(loop_scenario(gains["declared"], gains["undeclared"]), build_fmu)
    system.free()


def test_undeclared_feedthrough_loop_warns_and_runs(gains):
    scenario = loop_scenario(gains["undeclared"], gains["undeclared"])
    with pytest.warns(AlgebraicLoopWarning, match="does not declare"):
        summary, data = run_single(scenario, None, build_fmu)
    assert summary["status"] == "ok"
    assert len(data["a.y"]) == 11 and np.all(np.isfinite(data["b.y"]))


def test_loop_through_a_state_is_not_algebraic(gains, tmp_path_factory):
    """gain (declared feedthrough) -> knee torque, knee angle -> gain: phi is a state."""
    knee = build_fmu("KneeJoint", tmp_path_factory.mktemp("fmus"))
    scenario = scenario_from_dict(
        {
            "simulation": {"stop_time": 0.05, "step": 1e-3},
            "components": {"g": {"fmu": str(gains["declared"])}, "knee": {"fmu": str(knee)}},
            "connections": ["g.y -> knee.tau_disturbance", "knee.phi -> g.u"],
        }
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", AlgebraicLoopWarning)
        summary, _ = run_single(scenario, None, build_fmu)
    assert summary["status"] == "ok"
