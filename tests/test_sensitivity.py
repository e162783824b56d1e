"""Global sensitivity sweeps (SALib): Sobol' indices of the Ishigami function through a C FMU
run by the sweep machinery, Morris screening, the file checks, and a small Sobol sweep of the
shipped FES FMUs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from c_fmu_parts import FMI2_NO_OP_LIFECYCLE
from fmpy.fmi2 import FMU2Slave
from SALib.analyze import sobol as salib_sobol
from SALib.sample import sobol as salib_sample
from SALib.test_functions import Ishigami

from kneecosim.api import sweep as run_sweep
from kneecosim.fmus.native_fmu import build_c_fmu
from kneecosim.orchestration.scenario.schema import ScenarioError
from kneecosim.orchestration.sweep.run import load_sweep

A, B = 7.0, 0.1  # the Ishigami function's usual constants (SALib's Ishigami.evaluate defaults)

ISHIGAMI_C = (
    r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double r[4]; /* 0 y, 1 x1, 2 x2, 3 x3 */
} Inst;

"""
    + FMI2_NO_OP_LIFECYCLE
    + r"""
static void ishigami(Inst *c) {
    double s2 = sin(c->r[2]);
    c->r[0] = sin(c->r[1]) + 7.0 * s2 * s2 + 0.1 * pow(c->r[3], 4) * sin(c->r[1]);
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type t, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
    Inst *c = calloc(1, sizeof(Inst));
    c->cb = *f;
    strncpy(c->name, name, sizeof(c->name) - 1);
    return c;
}
fmi2Status fmi2GetReal(fmi2Component cc, VRS, fmi2Real v[]) {
    Inst *c = cc;
    ishigami(c);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] > 3) return fmi2Error;
        v[k] = c->r[vr[k]];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component cc, VRS, const fmi2Real v[]) {
    Inst *c = cc;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] > 3) return fmi2Error;
        c->r[vr[k]] = v[k];
    }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component cc, fmi2Real t, fmi2Real h, fmi2Boolean x) {
    ishigami((Inst *)cc);
    return fmi2OK;
}
"""
)

DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Ishigami"
  guid="{1e5a6b2c-7d3f-4c1a-9b2e-0151a1a1a1a1}" generationTool="kneecosim tests"
  variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Ishigami" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous"
      initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="x1" valueReference="1" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="x2" valueReference="2" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="x3" valueReference="3" causality="parameter" variability="fixed">
      <Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="1" dependencies=""/></InitialUnknowns></ModelStructure>
</fmiModelDescription>
"""

IMPLEMENTED = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2SetReal",
    "fmi2DoStep",
}  # fmt: skip

SCENARIO = """
record = ["f.y"]

[simulation]
name = "ishigami"
stop_time = 0.01
step = 0.01

[components.f]
fmu = "{fmu}"

[[metrics]]
name = "y"
kind = "final_value"
signal = "f.y"
"""

PI = math.pi
SWEEP = """
[sweep]
name = "ishigami"
base = "ishigami.toml"
method = "{method}"
samples = {samples}
seed = 11
{extra}

[[parameters]]
name = "f.x1"
uniform = {{ low = -{pi!r}, high = {pi!r} }}

[[parameters]]
name = "f.x2"
uniform = {{ low = -{pi!r}, high = {pi!r} }}

[[parameters]]
name = "f.x3"
uniform = {{ low = -{pi!r}, high = {pi!r} }}
"""

# Analytical indices of the Ishigami function with a = 7, b = 0.1 (Ishigami & Homma 1990;
# Sobol' & Levitan 1999): V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2.
_V1 = 0.5 * (1 + B * PI**4 / 5) ** 2
_V2 = A**2 / 8
_V13 = B**2 * PI**8 * (1 / 18 - 1 / 50)
_V = _V1 + _V2 + _V13
S1_EXACT = {"f.x1": _V1 / _V, "f.x2": _V2 / _V, "f.x3": 0.0}
ST_EXACT = {"f.x1": (_V1 + _V13) / _V, "f.x2": _V2 / _V, "f.x3": _V13 / _V}


@pytest.fixture(scope="module")
def ishigami_fmu(tmp_path_factory) -> Path:
    stubs = {n for n in dir(FMU2Slave) if n.startswith("fmi2")} - IMPLEMENTED
    folder = tmp_path_factory.mktemp("ishigami")
    return build_c_fmu(
        folder / "Ishigami.fmu", "Ishigami", DESCRIPTION, {"ishigami.c": ISHIGAMI_C}, stubs=stubs
    )


def write(folder: Path, fmu: Path, method="sobol", samples=256, extra="") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ishigami.toml").write_text(SCENARIO.format(fmu=fmu))
    path = folder / "sweep.toml"
    path.write_text(SWEEP.format(method=method, samples=samples, extra=extra, pi=PI))
    return path


def test_analytical_indices_are_salibs():
    """The exact values the sweep is held to are the ones SALib's own Ishigami gives."""
    # SALib's Ishigami module states S1 = (0.3139, 0.4424, 0) and ST = (0.5576, 0.4424, 0.2437)
    assert [round(S1_EXACT[k], 4) for k in S1_EXACT] == [0.3139, 0.4424, 0.0]
    assert [round(ST_EXACT[k], 4) for k in ST_EXACT] == [0.5576, 0.4424, 0.2437]
    x = np.array([[0.3, -1.2, 2.0]])
    assert Ishigami.evaluate(x)[0] == pytest.approx(
        math.sin(0.3) + A * math.sin(-1.2) ** 2 + B * 2.0**4 * math.sin(0.3)
    )


N_ISHIGAMI = 128


@pytest.fixture(scope="module")
def ishigami_sweep(tmp_path_factory, ishigami_fmu):
    """A Sobol sweep of the Ishigami FMU: 128 base samples, 1024 runs, one after another."""
    folder = tmp_path_factory.mktemp("ishigami_sobol")
    spec = write(folder, ishigami_fmu, samples=N_ISHIGAMI)
    out = folder / "out"
    return spec, out, run_sweep(spec, out, workers=0)


def test_sobol_sweep_gives_the_ishigami_indices(ishigami_sweep):
    """Saltelli design -> one FMU run per point through the sweep -> runs.csv -> SALib's
    estimator: the indices equal SALib's on the exact function (the rows are the design's, in
    its order) and lie near the analytical values."""
    spec, out, report = ishigami_sweep
    n, d = N_ISHIGAMI, 3
    assert report.runs == report.ok == n * (2 * d + 2)
    result = json.loads((out / "sensitivity.json").read_text())
    assert result["method"] == "sobol" and result["base_samples"] == n
    y = result["outputs"]["y"]
    assert set(y) >= {"S1", "S1_conf", "ST", "ST_conf", "S2", "S2_conf"}

    # the same design evaluated directly, analysed by SALib: the same numbers
    problem = {"num_vars": 3, "names": ["f.x1", "f.x2", "f.x3"], "bounds": [[-PI, PI]] * 3}
    x = salib_sample.sample(problem, n, calc_second_order=True, scramble=True, seed=11)
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert np.allclose([[float(r[k]) for k in problem["names"]] for r in rows], x, rtol=0)
    direct = salib_sobol.analyze(problem, Ishigami.evaluate(x), num_resamples=100, seed=11)
    for key in ("S1", "ST"):
        assert [y[key][k] for k in problem["names"]] == pytest.approx(direct[key], abs=1e-9)
        exact = S1_EXACT if key == "S1" else ST_EXACT
        for name, value in exact.items():
            # within the estimate's own 95 % interval, with a floor for a small interval
            tol = max(2 * y[f"{key}_conf"][name], 0.06)
            assert abs(y[key][name] - value) < tol, (key, name, y[key][name], value)
    assert abs(y["S2"]["f.x1"]["f.x3"] - _V13 / _V) < max(2 * y["S2_conf"]["f.x1"]["f.x3"], 0.1)
    assert (out / "sensitivity.png").stat().st_size > 10_000
    assert not list((out / "runs").glob("*/results.csv"))  # a sensitivity sweep keeps metrics

    # resumable: nothing runs again, the indices are the same
    again = run_sweep(spec, out, workers=0)
    assert again.skipped == again.runs and again.ok == again.runs
    assert json.loads((out / "sensitivity.json").read_text()) == result


def test_morris_screening_ranks_the_ishigami_inputs(tmp_path, ishigami_fmu):
    spec = write(tmp_path, ishigami_fmu, method="morris", samples=40)
    out = tmp_path / "out"
    report = run_sweep(spec, out, workers=0, figure=False)
    assert report.runs == 40 * 4
    y = json.loads((out / "sensitivity.json").read_text())["outputs"]["y"]
    assert set(y) >= {"mu", "mu_star", "mu_star_conf", "sigma"}
    # x3 acts only through its interaction with x1: a mean effect near 0, a large spread
    assert abs(y["mu"]["f.x3"]) < y["sigma"]["f.x3"]
    assert y["mu_star"]["f.x1"] > 0 and y["mu_star"]["f.x2"] > 0


@pytest.mark.parametrize(
    "method, samples, extra, message",
    [
        ("sobol", 100, "", "power of 2"),
        ("morris", 8, "", None),
        ("sobol", 8, "[sensitivity]\nsecond_order = 1.5", "second_order"),
    ],
)
def test_bad_sensitivity_files_are_one_line_errors(tmp_path, method, samples, extra, message):
    path = write(tmp_path, Path("x.fmu"), method=method, samples=samples, extra=extra)
    if message is None:
        assert load_sweep(path).design_rows == 8 * 4
        return
    with pytest.raises(ScenarioError, match=message) as err:
        load_sweep(path)
    assert "\n" not in str(err.value)


def test_morris_refuses_a_normal_distribution(tmp_path):
    path = write(tmp_path, Path("x.fmu"), method="morris", samples=8)
    path.write_text(path.read_text() + '\n[[parameters]]\nname = "f.x4"\nnormal = { sd = 1.0 }\n')
    with pytest.raises(ScenarioError, match="morris' needs bounds"):
        load_sweep(path)


def test_samples_override(tmp_path):
    path = write(tmp_path, Path("x.fmu"), samples=8)
    assert load_sweep(path, samples=32).design_rows == 32 * 8
    with pytest.raises(ScenarioError, match="power of 2"):
        load_sweep(path, samples=30)


def test_report_section_reads_the_sensitivity_result(ishigami_sweep):
    """The report's section: one table per output, parameters ranked by ST, intervals shown,
    the figure embedded; a folder without a result says so."""
    import os
    from datetime import UTC, datetime

    from kneecosim.tools.report.render import render
    from kneecosim.tools.report.sensitivity import sensitivity_section

    _, out, _ = ishigami_sweep
    section = sensitivity_section(out)
    assert section["error"] is None
    (table,) = section["tables"]
    assert [row[0] for row in table["rows"]] == ["f.x1", "f.x2", "f.x3"]  # ST 0.56, 0.44, 0.24
    assert all(" ± " in cell for row in table["rows"] for cell in row[1:])
    assert table["interactions"][0].startswith("f.x1 × f.x3")
    missing = sensitivity_section(out / "runs")
    assert "sensitivity.json" in missing["error"]
    page = render([], None, datetime.now(UTC), 0.0, 0.0, [], os.getloadavg(), [section, missing])
    assert f"id='{section['key']}'" in page and "data:image/png;base64," in page
    assert "cannot read the sensitivity result" in page


def test_settling_time_to_the_final_value_is_finite_with_a_steady_state_error():
    """A response that settles 4 deg past its set point: never within 2 deg of it (inf), but
    within 2 deg of its own final value from the time it stops moving."""
    from kneecosim.orchestration.outputs.metrics import compute_metrics
    from kneecosim.orchestration.scenario.metric_tables import Metric

    t = np.linspace(0.0, 4.0, 401)
    phi = np.where(t < 2.0, 90.0, 41.0 + 49.0 * np.exp(-(t - 2.0) / 0.2))
    data = {"time": t, "knee.phi": phi, "reference.phi_ref": np.where(t < 2.0, 90.0, 45.0)}
    common = {"signal": "knee.phi", "band": 2.0, "start": 2.0}
    to_ref = Metric(name="a", kind="settling_time", reference="reference.phi_ref", **common)
    to_final = Metric(name="b", kind="settling_time_final", **common)
    values = compute_metrics([to_ref, to_final], data)
    assert values["a"] == math.inf
    # 49 exp(-s / 0.2) <= 2 (+ the 1e-3 deg left at t = 4 s) from s = 0.2 ln(49 / 2)
    assert values["b"] == pytest.approx(0.2 * math.log(49.0 / 2.0), abs=0.011)


def test_small_sobol_sweep_of_the_shipped_fes_fmus(tmp_path, fmu_dir):
    """sweeps/fes_sensitivity.toml as a user runs it, reduced: --samples 2 (72 runs of the native
    twins, 4 s each) on a local Dask cluster of 2 workers; every output of both laws gets its
    indices for every parameter; started again, nothing runs and the indices are the same."""
    import re

    from kneecosim.cli import main
    from kneecosim.resources import shipped_sweeps

    path = shipped_sweeps()["fes_sensitivity"]
    spec = load_sweep(path)
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"(?m)^base = .*$", f"base = {json.dumps(str(spec.base))}", text)
    text = text.replace("[sweep]\n", "[sweep]\nstop_time = 4.0\n", 1)
    reduced = tmp_path / "fes_sensitivity.toml"
    reduced.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["sweep", str(reduced), "--samples", "2", "--out", str(out), "--workers", "2"]
    assert main([*argv, "--quiet", "--build-dir", str(fmu_dir)]) == 0
    result = json.loads((out / "sensitivity.json").read_text())
    names = [p.name for p in spec.parameters]
    assert [p["name"] for p in result["parameters"]] == names and len(names) == 8
    assert result["runs_per_group"] == 2 * (2 * 8 + 2)
    metrics = ["settling_time_final", "overshoot_deg", "final_error_deg"]
    expected = {f"{m} (case={c})" for m in metrics for c in ("mpc", "pole_placement")}
    assert set(result["outputs"]) == expected
    for entry in result["outputs"].values():
        assert "error" not in entry, entry.get("error")
        assert set(entry["ST"]) == set(names) and all(v is not None for v in entry["ST"].values())
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 72 and {r["status"] for r in rows} == {"ok"}
    timing = (out / "timing.csv").read_text()
    assert len({line.split(",")[4] for line in timing.splitlines()[1:]}) == 2  # both workers
    assert (out / "sensitivity.png").is_file()
    assert main([*argv, "--quiet", "--build-dir", str(fmu_dir), "--workers", "0"]) == 0
    assert json.loads((out / "sensitivity.json").read_text()) == result
