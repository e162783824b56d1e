"""Faults during a run: every way an FMU can fail stops the run cleanly.

Each case runs a small scenario through the CLI with a fault-injection FMU built here: the run
must stop at the failing step, free every instance, keep whole rows in results.csv up to that
step and say in summary.json what failed, where and when; exit status 1. Ctrl-C does the same
(status "interrupted"). The fault FMUs (pythonfmu adapters, a plain pythonfmu slave and a tiny
C FMU for the Error/Fatal statuses pythonfmu cannot return) are built once per session.

:data:`FAULTS` is also what ``bench/reliability_table.py`` runs to write docs/reliability.md.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from c_fmu_parts import FMI2_NO_OP_LIFECYCLE
from waiting import rows_written, wait_for

from kneecosim import cli

# -- fault-injection FMUs -----------------------------------------------------------------------
# Module names are distinctive: pythonfmu FMUs share this interpreter's sys.modules.

FAULT_ADAPTER = '''
"""RelFault: a counter FMU that fails on request at a given time (kneecosim's fault tests)."""
import math
import os
import time
from pathlib import Path

from kneecosim.fmus.base import BlockAdapter, Var


class RelFault(BlockAdapter):
    MODEL_DESCRIPTION = "Fault injection: y = t; fails as `fault` says from t >= at."
    VARIABLES = (
        Var("fault", "parameter", "none", description="none|raise|nan|inf|sleep|spin|setup|"
            "getter|slow|native_hang"),
        Var("at", "parameter", 0.0, "s", "Time from which the fault happens"),
        Var("seconds", "parameter", 0.0, "s", "Duration of sleep/spin/slow/native_hang"),
        Var("marker", "parameter", "", description="File written at terminate (if given)"),
        Var("u", "input", 0.0, "1", "An input; a negative value makes its setter raise"),
        Var("y", "output", 0.0, "s", "The time reached"),
    )

    @property
    def u(self):
        return self._u

    @u.setter
    def u(self, value):
        if value < 0:
            raise ValueError(f"u must not be negative, got {value}")
        self._u = value

    def setup(self):
        if self.fault == "setup":
            raise ValueError("injected fault in setup()")

    def initial_outputs(self):
        self.y = 0.0

    def advance(self, t, h):
        fault = self.fault if t >= self.at - 1e-12 else "none"
        if self.fault == "slow":
            time.sleep(self.seconds)
        elif fault == "raise":
            raise RuntimeError(f"injected fault at t={t:g}")
        elif fault == "sleep":
            time.sleep(self.seconds)
        elif fault == "spin":
            end = time.perf_counter() + self.seconds
            while time.perf_counter() < end:
                pass
        elif fault == "native_hang":
            os.system(f"sleep {self.seconds}")  # not interruptible: waits in C
        self.y = t + h
        if fault == "nan":
            self.y = math.nan
        elif fault == "inf":
            self.y = -math.inf
        elif fault == "getter":
            self.y = "not a number"

    def terminate(self):
        if self.marker:
            Path(self.marker).write_text("terminated\\n")
'''

PLAIN_SLAVE = '''
"""RelPlain: a bare pythonfmu slave (no kneecosim guard) that fails on request."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String


class RelPlain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mode = "none"
        self.at = 0.0
        self.y = 0.0
        self.register_variable(String("mode", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed))
        self.register_variable(Real("at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, t, h):
        if t >= self.at - 1e-12:
            if self.mode == "raise":
                raise ZeroDivisionError("injected fault in a bare pythonfmu slave")
            if self.mode == "false":
                return False
        self.y = t + h
        return True
'''

PROBE_ADAPTER = '''
"""RelProbe: ports of every type, with units and bounds, for the bad-input tests."""
import math

from kneecosim.fmus.base import BlockAdapter, Var


class RelProbe(BlockAdapter):
    MODEL_DESCRIPTION = "Bad-input probe: angle (rad) and torque (N.m) ports, typed ports."
    VARIABLES = (
        Var("gain", "parameter", 1.0, "1", "A bounded parameter", 0.0, 10.0),
        Var("level", "parameter", 2, description="A bounded integer", min=0, max=5),
        Var("label", "parameter", "probe", description="A string parameter"),
        Var("angle_in", "input", 0.0, "rad", "An angle input"),
        Var("torque_in", "input", 0.0, "N.m", "A torque input"),
        Var("count_in", "input", 0, description="An integer input"),
        Var("needed", "input", math.nan, "rad", "An input with no usable default"),
        Var("angle", "output", 0.0, "rad", "An angle output"),
        Var("torque", "output", 0.0, "N.m", "A torque output"),
        Var("count", "output", 0, description="An integer output"),
        Var("flag", "output", False, description="A boolean output"),
    )

    def advance(self, t, h):
        self.angle = self.gain * (self.angle_in + (0.0 if math.isnan(self.needed) else 0.0))
        self.torque = self.torque_in
        self.count += 1
'''

NATIVE_SOURCE = (
    r"""
/* RelNative: a C FMU that returns a chosen FMI status from doStep (kneecosim's fault tests). */
#define _POSIX_C_SOURCE 199309L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double r[5]; /* 0 y, 1 u, 3 fail_at, 4 hang_seconds */
    int fail_status; /* vr 2 */
} Inst;

"""
    + FMI2_NO_OP_LIFECYCLE
    + r"""
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type t, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
    Inst *c = calloc(1, sizeof(Inst));
    c->cb = *f;
    strncpy(c->name, name, sizeof(c->name) - 1);
    return c;
}
#define KIND fmi2Component c, const fmi2StatusKind s
fmi2Status fmi2GetReal(fmi2Component c, VRS, fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > 4 || vr[i] == 2) return fmi2Error;
        v[i] = ((Inst *)c)->r[vr[i]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, VRS, const fmi2Real v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > 4 || vr[i] == 2) return fmi2Error;
        ((Inst *)c)->r[vr[i]] = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, VRS, fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 2) return fmi2Error;
        v[i] = ((Inst *)c)->fail_status;
    }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, VRS, const fmi2Integer v[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 2) return fmi2Error;
        ((Inst *)c)->fail_status = v[i];
    }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, VRS, fmi2Boolean v[]) { return fmi2Error; }
fmi2Status fmi2SetBoolean(fmi2Component c, VRS, const fmi2Boolean v[]) { return fmi2Error; }
fmi2Status fmi2GetString(fmi2Component c, VRS, fmi2String v[]) { return fmi2Error; }
fmi2Status fmi2SetString(fmi2Component c, VRS, const fmi2String v[]) { return fmi2Error; }
fmi2Status fmi2DoStep(fmi2Component cc, fmi2Real t, fmi2Real h, fmi2Boolean x) {
    Inst *c = cc;
    if (t >= c->r[3] - 1e-12) {
        if (c->r[4] > 0) { /* stuck in native code: sleep through any signal */
            struct timespec left = { (time_t)c->r[4], 0 };
            while (nanosleep(&left, &left) == -1 && errno == EINTR) {}
        }
        if (c->fail_status > 0) {
            char msg[128];
            snprintf(msg, sizeof msg, "injected status %d at t=%g", c->fail_status, t);
            say(c, (fmi2Status)c->fail_status, msg);
            return (fmi2Status)c->fail_status;
        }
    }
    c->r[0] = t + h;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(KIND, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(KIND, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(KIND, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(KIND, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(KIND, fmi2String *v) { return fmi2Error; }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
    const fmi2ValueReference b[], size_t nb, const fmi2Real d[], fmi2Real e[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, VRS, const fmi2Integer o[],
                                       const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, VRS, const fmi2Integer o[],
                                        fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) { return fmi2Error; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean *b,
                                       fmi2Boolean *d) { return fmi2Error; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { return fmi2Error; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    return fmi2Error;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) { return fmi2Error; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { return fmi2Error; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { return fmi2Error; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    return fmi2Error;
}
"""
)

NATIVE_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="RelNative"
  guid="{b0c1f9a2-4e6d-4f5e-9a10-0e1000000001}" generationTool="kneecosim tests"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="RelNative" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous"
      initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="fail_status" valueReference="2" causality="parameter"
      variability="fixed"><Integer start="0" min="0" max="4"/></ScalarVariable>
    <ScalarVariable name="fail_at" valueReference="3" causality="parameter"
      variability="fixed"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="hang_seconds" valueReference="4" causality="parameter"
      variability="fixed"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/></Outputs></ModelStructure>
</fmiModelDescription>
"""

PYTHON_FMUS = {  # FMU name -> (module name, source)
    "RelFault": ("kneecosim_rel_fault", FAULT_ADAPTER),
    "RelPlain": ("kneecosim_rel_plain", PLAIN_SLAVE),
    "RelProbe": ("kneecosim_rel_probe", PROBE_ADAPTER),
}


def _build_python_fmu(name: str, module: str, source: str, dest: Path) -> Path:
    from kneecosim.fmus.build import BUILD_OPTIONS, build_script_fmu

    work = dest / f"_{name}"
    work.mkdir(parents=True, exist_ok=True)
    script = work / f"{module}.py"
    script.write_text(source)
    options = dict(BUILD_OPTIONS)
    if "BlockAdapter" not in source:  # a bare slave has no state functions
        options.update(canGetAndSetFMUstate=False, canSerializeFMUstate=False)
    return build_script_fmu(script, name, dest / f"{name}.fmu", options=options)


def _build_native_fmu(dest: Path) -> Path:
    from kneecosim.fmus.native_fmu import compile_shared, package_fmu, shared_library_suffix

    work = dest / "_RelNative"
    work.mkdir(parents=True, exist_ok=True)
    src = work / "rel_native.c"
    src.write_text(NATIVE_SOURCE)
    lib = compile_shared([src], work / f"RelNative{shared_library_suffix()}")
    return package_fmu(dest / "RelNative.fmu", NATIVE_DESCRIPTION.encode(), lib, "RelNative")


def build_test_fmus(dest: Path) -> dict[str, Path]:
    """Build every fault-injection FMU into dest; name -> path."""
    dest.mkdir(parents=True, exist_ok=True)
    fmus = {n: _build_python_fmu(n, m, src, dest) for n, (m, src) in PYTHON_FMUS.items()}
    fmus["RelNative"] = _build_native_fmu(dest)
    return fmus


# -- running scenarios through the CLI ---------------------------------------------------------
#: The ``kneecosim`` command in a new process (this interpreter, whatever PATH holds).
CLI = [
    sys.executable,
    "-c",
    "import sys; from kneecosim.cli import main; sys.exit(main())",
]


@dataclass
class Outcome:
    code: int
    stdout: str
    stderr: str
    out: Path

    @property
    def summary(self) -> dict[str, Any]:
        return json.loads((self.out / "summary.json").read_text())

    def rows(self) -> tuple[list[str], list[list[float]]]:
        """Header and rows of results.csv, asserting it holds whole rows only."""
        text = (self.out / "results.csv").read_text()
        assert text.endswith("\n"), "results.csv ends in a partial row"
        lines = text.splitlines()
        header = lines[0].split(",")
        rows = [[float(x) for x in line.split(",")] for line in lines[1:]]
        assert all(len(r) == len(header) for r in rows), "results.csv has a partial row"
        return header, rows


def run_cli(argv: list[str], out: Path, add_out: bool = True) -> Outcome:
    """``kneecosim <argv> --out out --quiet`` in this process: exit status, stdout, stderr.

    ``add_out=False``: argv says --out itself (or has no run command); ``out`` is where.
    """
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main([*argv, "--out", str(out), "--quiet"] if add_out else list(argv))
    return Outcome(code, stdout.getvalue(), stderr.getvalue(), out)


def scenario_text(components: dict[str, dict[str, Any]], **simulation: Any) -> str:
    """A scenario file: [simulation] keys, then one table per component (fmu, parameters)."""
    sim = {"stop_time": 0.1, "step": 0.01, **simulation}
    lines = ["[simulation]"] + [f"{k} = {_toml(v)}" for k, v in sim.items()]
    for name, spec in components.items():
        lines.append(f"[components.{name}]")
        for key, value in spec.items():
            lines.append(f"{key} = {_toml(value)}")
    return "\n".join(lines) + "\n"


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (Path, str)):
        return json.dumps(str(value))
    raise TypeError(value)


# -- the faults ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fault:
    """One injected fault: the failing component, what the summary must say, and how to run."""

    name: str
    what: str  # for the table
    fmu: str
    parameters: dict[str, Any]
    fault: str  # expected summary["fault"]
    message: tuple[str, ...]  # substrings of summary["message"]
    failed_time: float | None = 0.05  # expected summary["failed_time"]
    simulation: dict[str, Any] = field(default_factory=dict)
    subprocess: bool = False  # the run ends the process (stuck native step)


FAULTS = [
    Fault(
        "adapter raises in doStep",
        "a kneecosim adapter's advance() raises RuntimeError at t = 0.05 s",
        "RelFault",
        {"fault": "raise", "at": 0.05},
        "error",
        ("fmi2DoStep returned Error", "RuntimeError: injected fault at t=0.05"),
    ),
    Fault(
        "adapter raises in setup",
        "setup() raises at exitInitializationMode",
        "RelFault",
        {"fault": "setup"},
        "error",
        (
            "exitInitializationMode returned Error",
            "exitInitializationMode failed: ValueError: injected fault in setup()",
        ),
        failed_time=0.0,
    ),
    Fault(
        "setter raises",
        "the input's setter raises (u = -1 set by an event at t = 0.05 s)",
        "RelFault",
        {},
        "error",
        ("SetReal returned Error", "setReal raised ValueError: u must not be negative"),
    ),
    Fault(
        "getter fails",
        "an output holds a string, so fmi2GetReal cannot convert it",
        "RelFault",
        {"fault": "getter", "at": 0.05},
        "error",
        ("fmi2GetReal returned Error", "getReal raised TypeError: must be real number, not str"),
    ),
    Fault(
        "NaN output",
        "an output becomes NaN at t = 0.06 s",
        "RelFault",
        {"fault": "nan", "at": 0.05},
        "non-finite",
        ("non-finite output y = nan",),
        failed_time=0.06,
    ),
    Fault(
        "infinite output",
        "an output becomes -inf at t = 0.06 s",
        "RelFault",
        {"fault": "inf", "at": 0.05},
        "non-finite",
        ("non-finite output y = -inf",),
        failed_time=0.06,
    ),
    Fault(
        "bare slave returns False",
        "a bare pythonfmu slave's do_step returns False (no message)",
        "RelPlain",
        {"mode": "false", "at": 0.05},
        "discard",
        ("fmi2DoStep returned Discard", "doStep at t=0.05 s (step 0.01 s) was refused"),
    ),
    Fault(
        "bare slave raises",
        "a bare pythonfmu slave's do_step raises (the loader answers fmi2Error)",
        "RelPlain",
        {"mode": "raise", "at": 0.05},
        "error",
        ("fmi2DoStep returned Error", "doStep raised ZeroDivisionError: injected fault"),
    ),
    Fault(
        "C FMU returns Discard",
        "a C FMU's doStep returns fmi2Discard at t = 0.05 s",
        "RelNative",
        {"fail_status": 2, "fail_at": 0.05},
        "discard",
        ("fmi2DoStep returned Discard: [Discard] injected status 2 at t=0.05",),
    ),
    Fault(
        "C FMU returns Error",
        "a C FMU's doStep returns fmi2Error at t = 0.05 s",
        "RelNative",
        {"fail_status": 3, "fail_at": 0.05},
        "error",
        ("fmi2DoStep returned Error: [Error] injected status 3 at t=0.05",),
    ),
    Fault(
        "C FMU returns Fatal",
        "a C FMU's doStep returns fmi2Fatal at t = 0.05 s",
        "RelNative",
        {"fail_status": 4, "fail_at": 0.05},
        "fatal",
        ("fmi2DoStep returned Fatal: [Fatal] injected status 4 at t=0.05",),
    ),
    Fault(
        "slow step (sleep)",
        "doStep sleeps 5 s in Python; step_timeout = 0.2 s",
        "RelFault",
        {"fault": "sleep", "at": 0.05, "seconds": 5.0},
        "timeout",
        ("did not return within simulation.step_timeout = 0.2 s",),
        simulation={"step_timeout": 0.2},
    ),
    Fault(
        "slow step (busy loop)",
        "doStep spins 5 s in Python; step_timeout = 0.2 s",
        "RelFault",
        {"fault": "spin", "at": 0.05, "seconds": 5.0},
        "timeout",
        ("did not return within simulation.step_timeout = 0.2 s",),
        simulation={"step_timeout": 0.2},
    ),
    Fault(
        "step over the limit",
        "every doStep takes 0.05 s; step_timeout = 0.02 s",
        "RelFault",
        {"fault": "slow", "seconds": 0.05},
        "timeout",
        ("simulation.step_timeout = 0.02 s",),
        failed_time=0.0,
        simulation={"step_timeout": 0.02},
    ),
    Fault(
        "step stuck in native code",
        "doStep blocks 30 s in C (ignores signals); step_timeout = 0.2 s",
        "RelNative",
        {"hang_seconds": 30.0, "fail_at": 0.05},
        "timeout",
        ("doStep has not returned after", "cannot be interrupted"),
        simulation={"step_timeout": 0.2},
        subprocess=True,
    ),
]


def fault_scenario(fault: Fault, fmus: dict[str, Path], folder: Path) -> Path:
    """The scenario of a fault: the faulty component plus a healthy RelFault that leaves a
    marker file when it is terminated (so the test sees every instance freed)."""
    folder.mkdir(parents=True, exist_ok=True)
    components = {
        "good": {"fmu": fmus["RelFault"], "parameters": {"marker": folder / "good.terminated"}},
        "bad": {"fmu": fmus[fault.fmu], "parameters": fault.parameters},
    }
    text = scenario_text(components, **fault.simulation)
    text = 'record = ["good.y", "bad.y"]\n' + text
    if fault.name == "setter raises":
        text += '[[events]]\ntime = 0.05\nset = { "bad.u" = -1.0 }\n'
    path = folder / "scenario.toml"
    path.write_text(text)
    return path


def run_fault(fault: Fault, fmus: dict[str, Path], folder: Path) -> Outcome:
    """Run a fault's scenario (in a subprocess when the run must end the process)."""
    scenario = fault_scenario(fault, fmus, folder)
    out = folder / "out"
    if not fault.subprocess:
        return run_cli(["run", str(scenario)], out)
    proc = subprocess.run(
        [*CLI, "run", str(scenario)] + ["--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return Outcome(proc.returncode, proc.stdout, proc.stderr, out)


@pytest.fixture(scope="session")
def fault_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return build_test_fmus(tmp_path_factory.mktemp("fault_fmus"))


@pytest.mark.parametrize("fault", FAULTS, ids=[f.name for f in FAULTS])
def test_fault_stops_the_run_cleanly(
    fault: Fault, fault_fmus: dict[str, Path], tmp_path: Path
) -> None:
    outcome = run_fault(fault, fault_fmus, tmp_path)
    summary = outcome.summary
    assert outcome.code == 1, outcome.stderr
    assert summary["status"] == "failed"
    assert summary["fault"] == fault.fault
    assert summary["failed_instance"] == "bad"
    for text in fault.message:
        assert text in summary["message"], summary["message"]
    assert "Traceback" not in outcome.stderr
    first, *logged = outcome.stderr.strip().splitlines()  # the one failure line, then the
    assert summary["message"] in first  # failing instance's own log lines
    if logged:
        assert logged[0] == f"  bad logged (last {len(summary['fmu_log'])}):"
        shown = [" ".join(m.split()) for m in summary["fmu_log"]]  # one line each
        assert [line.strip() for line in logged[1:]] == shown
    if fault.failed_time is not None:
        assert summary["failed_time"] == pytest.approx(fault.failed_time, abs=1e-9)
    # results.csv: whole rows, the grid up to the failing step, nothing after it
    header, rows = outcome.rows()
    assert header == ["time", "good.y", "bad.y"]
    times = [r[0] for r in rows]
    expected = [round(0.01 * i, 9) for i in range(len(rows))]
    assert [round(t, 9) for t in times] == expected
    assert summary["rows"] == len(rows)
    assert rows or summary["failed_time"] == 0.0  # no row only when initialisation failed
    if rows:
        assert times[-1] <= summary["failed_time"] + 1e-9
        assert times[-1] >= summary["failed_time"] - 0.01 - 1e-9  # ... and nothing is lost
    assert all(math.isfinite(v) for r in rows for v in r)
    if not fault.subprocess:  # the healthy instance was terminated (then freed)
        assert (tmp_path / "good.terminated").read_text() == "terminated\n"


def test_fault_messages_carry_the_fmu_log(fault_fmus: dict[str, Path], tmp_path: Path) -> None:
    """The FMU's own logged cause reaches summary.json (pythonfmu forwards it only when the
    master instantiates with loggingOn)."""
    fault = FAULTS[0]
    summary = run_fault(fault, fault_fmus, tmp_path).summary
    assert any("RuntimeError: injected fault" in m for m in summary["fmu_log"])


def run_ctrl_c(fmus: dict[str, Path], folder: Path) -> Outcome:
    """Start a slow run in a new process, send it SIGINT once it has written 100 rows, wait."""
    components = {
        "good": {"fmu": fmus["RelFault"], "parameters": {"marker": folder / "good.terminated"}},
        "bad": {"fmu": fmus["RelFault"], "parameters": {"fault": "slow", "seconds": 0.002}},
    }
    folder.mkdir(parents=True, exist_ok=True)
    scenario = folder / "slow.toml"
    scenario.write_text(
        'record = ["good.y", "bad.y"]\n' + scenario_text(components, stop_time=60.0, step=0.01)
    )
    out = folder / "out"
    proc = subprocess.Popen(
        [*CLI, "run", str(scenario), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    results = out / "results.csv"
    wait_for(lambda: rows_written(results) > 100, "more than 100 rows", proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=30)
    return Outcome(proc.returncode, stdout, stderr, out)


def test_ctrl_c_stops_cleanly(fault_fmus: dict[str, Path], tmp_path: Path) -> None:
    """SIGINT to a running `kneecosim run`: status interrupted, exit 1, whole rows kept."""
    outcome = run_ctrl_c(fault_fmus, tmp_path)
    summary = outcome.summary
    assert outcome.code == 1, outcome.stderr
    assert "Traceback" not in outcome.stderr
    assert summary["status"] == "interrupted"
    assert summary["fault"] == "interrupted"
    assert summary["message"].startswith("interrupted by the user (Ctrl-C) at t=")
    assert 0.0 < summary["end_time"] < 60.0
    header, rows = outcome.rows()
    assert len(rows) == summary["rows"] > 100
    assert rows[-1][0] == pytest.approx(summary["end_time"])
    assert rows[-1][0] == pytest.approx(summary["steps"] * 0.01)
    assert (tmp_path / "good.terminated").exists()  # every instance terminated and freed


def test_a_wrong_type_is_an_error_status_with_the_reason(fault_fmus: dict[str, Path]) -> None:
    """fmi2SetReal on a String variable: the loader's value-reference table knows the type, so
    the call itself returns fmi2Error and says why; the instance can still be freed."""
    from kneecosim.orchestration.master.fmi import FMI_ERROR, FmiError, FmuFile, Slave

    fmu = FmuFile(fault_fmus["RelFault"])
    slave = Slave(fmu, "typed")
    real = fmu.variables["at"]
    try:
        slave.setup(0.0, 1.0)
        slave.exit_initialization()
        with pytest.raises(FmiError) as failure:
            slave.set_value(
                real.__class__(**{**real.__dict__, "vr": fmu.variables["fault"].vr}), 1.0
            )
        assert failure.value.status == FMI_ERROR
        assert f"value reference {fmu.variables['fault'].vr} is a variable of type S" in str(
            failure.value
        )
    finally:
        slave.free()
        fmu.cleanup()
