"""Our FMUs in fmpy's own simulator, and a foreign FMI 3.0 FMU in our master.

- Each FMU in the build registry runs alone in ``fmpy.simulate_fmu`` with its defaults.
- An FMI 3.0 co-simulation FMU, compiled here from C against fmpy's FMI 3 headers (a PD torque
  controller with declared direct feedthrough), drives the knee in the kneecosim master; the
  result equals a direct integration of the same closed loop with kneecosim.models.knee.
"""

from __future__ import annotations

import math
import uuid
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from kneecosim.fmus.build import ADAPTERS, LIVE_FMUS, NATIVE_SOURCES, build_fmu
from kneecosim.fmus.native_fmu import build_c_fmu, find_compiler
from kneecosim.models import knee
from kneecosim.models.parameters import FES_HEALTHY
from kneecosim.orchestration.master.fmi import FmuFile, Slave
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import scenario_from_dict

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.mark.parametrize("name", sorted(set(ADAPTERS) - set(LIVE_FMUS)))
def test_each_fmu_runs_alone_in_fmpy_simulate_fmu(name, build_dir):
    if name in NATIVE_SOURCES and find_compiler() is None:
        pytest.skip("no C compiler on this machine: the native FMU cannot be built")
    path = build_fmu(name, build_dir)
    unzipdir = fmpy.extract(str(path))
    md = fmpy.read_model_description(str(path))
    result = fmpy.simulate_fmu(unzipdir, model_description=md)  # defaults: 0..1 s, its step
    assert len(result) >= 2 and result["time"][-1] == pytest.approx(1.0)
    step = md.defaultExperiment.stepSize
    assert np.allclose(np.diff(result["time"]), float(step))
    for column in result.dtype.names[1:]:
        assert np.all(np.isfinite(result[column].astype(float))), f"{name}.{column}"
    if name.startswith("KneeJoint"):  # hanging at rest (phi = phi_r = pi/2) it stays there
        assert np.max(np.abs(result["phi"] - math.pi / 2)) < 1e-12


# -- a foreign FMI 3.0 FMU ----------------------------------------------------------------------
PD3_TOKEN = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "kneecosim-test-pd3")) + "}"

PD3_XML = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Pd3" instantiationToken="{PD3_TOKEN}"
  description="Test FMU (FMI 3.0, C): PD torque tau = kp (phi - phi_ref) + kd dphi"
  generationTool="kneecosim tests" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Pd3" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true" canSerializeFMUState="false"/>
  <UnitDefinitions>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="N.m/rad"><BaseUnit kg="1" m="2" s="-2" rad="-1"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"
      description="Simulation time"/>
    <Float64 name="kp" valueReference="1" causality="parameter" variability="fixed" start="20"
      unit="N.m/rad" description="Proportional gain"/>
    <Float64 name="kd" valueReference="2" causality="parameter" variability="fixed" start="1.5"
      unit="N.m.s/rad" description="Derivative gain"/>
    <Float64 name="phi_ref" valueReference="3" causality="parameter" variability="fixed"
      start="1.0" unit="rad" description="Set point"/>
    <Float64 name="phi" valueReference="4" causality="input" start="0" unit="rad"
      description="Measured angle"/>
    <Float64 name="dphi" valueReference="5" causality="input" start="0" unit="rad/s"
      description="Measured velocity"/>
    <Float64 name="tau" valueReference="6" causality="output" variability="continuous"
      unit="N.m" description="Extension torque"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies="4 5" dependenciesKind="dependent dependent"/>
    <InitialUnknown valueReference="6" dependencies="4 5" dependenciesKind="dependent dependent"/>
  </ModelStructure>
</fmiModelDescription>
"""

PD3_C = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define N 7
typedef struct { double v[N]; } State;
typedef struct { State s; fmi3InstanceEnvironment env; fmi3LogMessageCallback log; } Pd;

static void update(State *s) { s->v[6] = s->v[1] * (s->v[4] - s->v[3]) + s->v[2] * s->v[5]; }

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String k[]) {
    (void)c; (void)on; (void)n; (void)k; return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    Pd *p;
    (void)name; (void)res; (void)visible; (void)logging; (void)early; (void)req; (void)nreq;
    (void)upd;
    if (strcmp(token, "TOKEN") != 0 || eventMode) return NULL;
    p = (Pd *)calloc(1, sizeof(Pd));
    p->s.v[1] = 20.0; p->s.v[2] = 1.5; p->s.v[3] = 1.0;
    p->env = env; p->log = log;
    update(&p->s);
    return p;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol,
    fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 t1) {
    (void)td; (void)tol; (void)sd; (void)t1; ((Pd *)c)->s.v[0] = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { update(&((Pd *)c)->s); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Float64 v[], size_t nv) {
    Pd *p = (Pd *)c; (void)nv;
    update(&p->s);  /* direct feedthrough: tau follows the inputs at once */
    for (size_t i = 0; i < n; i++) { if (vr[i] >= N) return fmi3Error; v[i] = p->s.v[vr[i]]; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 v[], size_t nv) {
    Pd *p = (Pd *)c; (void)nv;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == 0 || vr[i] == 6 || vr[i] >= N) return fmi3Error;
        p->s.v[vr[i]] = v[i];
    }
    return fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
    fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    Pd *p = (Pd *)c; (void)noSet;
    p->s.v[0] = t + h; update(&p->s);
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = t + h;
    return fmi3OK;
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    State *s = (State *)malloc(sizeof(State)); *s = ((Pd *)c)->s; *state = s; return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    ((Pd *)c)->s = *(State *)state; return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c; free(*state); *state = NULL; return fmi3OK;
}
""".replace("TOKEN", PD3_TOKEN)

PD3_FUNCTIONS = {
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat64",
    "fmi3SetFloat64",
    "fmi3DoStep",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
}


@pytest.fixture(scope="module")
def pd3(tmp_path_factory) -> Path:
    if find_compiler() is None:
        pytest.skip("no C compiler on this machine")
    stubs = {n for n in dir(FMU3Slave) if n.startswith("fmi3")} - PD3_FUNCTIONS
    out = tmp_path_factory.mktemp("fmi3") / "Pd3.fmu"
    return build_c_fmu(out, "Pd3", PD3_XML, {"pd3.c": PD3_C}, fmi_version="3.0", stubs=stubs)


@needs_cc
def test_the_fmi3_test_fmu_is_valid(pd3):
    assert validate_fmu(str(pd3)) == []
    fmu = FmuFile(pd3)
    assert fmu.fmi_version == "3.0"
    assert fmu.feedthrough("tau") == ["phi", "dphi"]


@needs_cc
def test_master_runs_an_fmi3_fmu_in_a_closed_loop(pd3, build_dir):
    h, stop, phi0 = 1e-3, 1.5, math.pi / 2
    scenario = scenario_from_dict(
        {
            "simulation": {"stop_time": stop, "step": h, "algorithm": "gauss-seidel"},
            "components": {
                "pd": {"fmu": str(pd3), "parameters": {"kp": 20.0, "kd": 1.5, "phi_ref": 1.0}},
                "knee": {"fmu": "KneeJoint", "parameters": {"phi0": phi0}},
            },
            "connections": [
                "knee.phi -> pd.phi",
                "knee.dphi -> pd.dphi",
                "pd.tau -> knee.tau_orthosis",
            ],
            "record": ["knee.phi", "pd.tau"],
        }
    )
    summary, data = run_single(scenario, None, lambda n: build_fmu(n, build_dir))
    assert summary["status"] == "ok", summary["message"]
    # the same closed loop, integrated directly: the knee steps with the torque the PD computes
    # from the angle at the start of the step (pd feeds through, so either order gives this)
    phi, dphi = phi0, 0.0
    expected, torques = [phi], []
    for _ in range(round(stop / h)):
        tau = 20.0 * (phi - 1.0) + 1.5 * dphi
        phi, dphi = knee.integrate(FES_HEALTHY, phi, dphi, tau, h)
        expected.append(phi)
        torques.append(tau)
    assert np.array_equal(data["knee.phi"], np.array(expected))
    assert np.array_equal(data["pd.tau"][1:], np.array(torques))  # the torque of each step
    # and it is a real loop: the PD pulls the knee from 90 deg towards its 1 rad set point
    assert abs(data["knee.phi"][-1] - 1.0) < abs(phi0 - 1.0) / 2


@needs_cc
def test_fmi3_state_save_and_restore_through_the_master_layer(pd3):
    fmu = FmuFile(pd3)
    slave = Slave(fmu, "pd")
    try:
        slave.setup(0.0, 1.0)
        slave.exit_initialization()
        phi, tau = fmu.variables["phi"], fmu.variables["tau"]
        slave.set_value(phi, 0.5)
        slave.do_step(0.0, 0.1)
        state = slave.get_state()
        before = slave.get_value(tau)
        slave.set_value(phi, 2.0)
        slave.do_step(0.1, 0.1)
        assert slave.get_value(tau) != before
        slave.set_state(state)
        assert slave.get_value(tau) == before == 20.0 * (0.5 - 1.0)
        slave.free_state(state)
    finally:
        slave.free()
        fmu.cleanup()


# -- kneecosim doctor ----------------------------------------------------------------------------
def test_doctor_prints_settings_that_work(capsys):
    from kneecosim.cli import main
    from kneecosim.fmus.host_check import runtime_settings

    assert main(["doctor", "--no-host"]) == 0
    out = capsys.readouterr().out
    settings = runtime_settings()
    assert settings.libpython and Path(settings.libpython).is_file()
    assert f"export KNEECOSIM_LIBPYTHON={settings.libpython}" in out
    assert "export KNEECOSIM_PYTHONHOME=" in out and "export KNEECOSIM_PYTHONPATH=" in out
    assert "a host needs no setting" in out
    assert "[ok] run-time packages import with these settings: numpy" in out
    assert "FAIL" not in out
