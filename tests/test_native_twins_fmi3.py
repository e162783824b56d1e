"""Every native C twin as an FMI 3.0 FMU: the same C source compiled with
-DTWIN_FMI3 on twin_fmi3.h.

- its FMI 3.0 modelDescription.xml is the Python FMU's (``build --fmi 3``: same variables,
  units, bounds, starts, descriptions, dependencies) and fmpy validates it clean;
- driven with the differential tests' random inputs in every mode, it gives exactly the outputs
  of the FMI 2.0 twin (which the other twin tests compare with the Python FMU), also after a
  state save / restore; it refuses the same bad parameters with the same logged reason;
- fmpy.simulate_fmu gives the same result for both versions;
- it runs in the C host (fmi3_host.c) started with an empty environment, and ldd of its
  binary shows no libpython.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import test_native_twins as t2
import test_native_twins_hardware as hw
from fmpy.validation import validate_fmu
from twin_checks import drive, refusal

from kneecosim.fmus.build import build_fmu
from kneecosim.fmus.native_fmu import find_compiler, platform_folder
from kneecosim.fmus.native_twins import KNEE_JOINT_TWIN, TWINS

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

NATIVE = sorted([*TWINS, KNEE_JOINT_TWIN.name])


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("twins_fmi3")


@pytest.fixture(scope="module")
def versions(build_dir):
    """(FMI 2.0 twin, FMI 3.0 twin) of a native FMU name, built once per module."""
    cache: dict[str, tuple[Path, Path]] = {}

    def get(name: str) -> tuple[Path, Path]:
        if name not in cache:
            cache[name] = (build_fmu(name, build_dir), build_fmu(name, build_dir, fmi_version="3"))
        return cache[name]

    return get


def python_fmu(name: str) -> str:
    return KNEE_JOINT_TWIN.python_fmu if name == KNEE_JOINT_TWIN.name else TWINS[name].python_fmu


@pytest.mark.parametrize("name", NATIVE)
def test_fmi3_description_is_the_python_fmus(versions, build_dir, name):
    _, c3 = versions(name)
    assert validate_fmu(str(c3)) == []
    py = fmpy.read_model_description(str(build_fmu(python_fmu(name), build_dir, fmi_version="3")))
    c = fmpy.read_model_description(str(c3))
    assert c.fmiVersion == "3.0" and c.coSimulation.modelIdentifier == name
    assert c.instantiationToken != py.instantiationToken
    assert not c.coSimulation.needsExecutionTool and py.coSimulation.needsExecutionTool
    assert c.coSimulation.canGetAndSetFMUstate and c.coSimulation.canSerializeFMUstate
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "unit")
    fields += ("start", "min", "max", "description")
    for a, b in zip(py.modelVariables, c.modelVariables, strict=True):
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields]
    deps = [[d.name for d in u.dependencies] for u in c.outputs]
    assert deps == [[d.name for d in u.dependencies] for u in py.outputs]
    assert c.defaultExperiment.stepSize == py.defaultExperiment.stepSize
    with zipfile.ZipFile(c3) as zf:
        binaries = [n for n in zf.namelist() if n.startswith("binaries/")]
    assert [Path(n).parent.name for n in binaries] == [platform_folder("3.0")]


def knee_inputs(seed: int, n: int):
    tau = t2.random_sequence(seed, n, -30.0, 30.0)
    return lambda k, t: {"tau_muscle": float(tau[k]), "tau_disturbance": 0.5}


#: name -> [(params, inputs, steps, start)]: the differential tests' cases and inputs.
def _cases(name: str) -> list[tuple[dict, object, list[float], float]]:
    mixed = t2.steps_mixed
    none = lambda k, t: {}  # noqa: E731
    if name == "StimulatorC":
        return [(p, none, mixed(300), 0.0) for p in t2.STIMULATOR_CASES.values()]
    if name == "ReferenceC":
        return [(p, none, mixed(300), 0.013) for p in t2.REFERENCE_CASES.values()]
    if name == "DemarQuadricepsC":
        steps = mixed(600)
        steps[100:103] = [0.1, 0.0371, 1e-5]
        inputs = t2.muscle_inputs(7, len(steps), nan_every=97)
        return [(p, inputs, steps, start) for p, start in t2.DEMAR_CASES.values()]
    if name == "OrthosisControllerC":
        inputs = t2.orthosis_inputs(3, 500, nan_every=61)
        return [(p, inputs, mixed(500), 0.0) for p in t2.ORTHOSIS_CASES.values()]
    if name == "EmgTorqueEstimatorC":
        inputs = t2.emg_inputs(11, 800, nan_every=101)
        return [(p, inputs, mixed(800), 0.0) for p in t2.ESTIMATOR_CASES.values()]
    if name == "WearerC":
        inputs = t2.wearer_inputs(5, 1400, nan_every=113)
        return [(p, inputs, [1e-3] * 1400, 0.0) for p in t2.WEARER_CASES.values()]
    if name == "FesControllerC":
        return [
            (p, t2.fes_inputs(9, 200, bool(p.get("use_observer")), nan_every=67), [0.01] * 200, 0)
            for p, _ in t2.FES_CASES.values()
        ]
    if name == "OrthosisEncoderC":
        inputs = hw.encoder_inputs(21, 700)
        return [(p, inputs, hw.steps_mixed(700), 0.0) for p in hw.ENCODER_CASES.values()]
    if name == "OrthosisMotorC":
        inputs = hw.motor_inputs(31, 1300)
        return [(p, inputs, hw.steps_mixed(1300), 0.0) for p in hw.MOTOR_CASES.values()]
    if name == "KneeJointC":
        return [
            ({}, knee_inputs(1, 500), mixed(500), 0.0),
            ({"K": 0.0}, knee_inputs(2, 500), mixed(500), 0.2),
        ]
    raise AssertionError(f"no cases for {name}")


_BAD = {
    "StimulatorC": t2.STIMULATOR_BAD,
    "ReferenceC": t2.REFERENCE_BAD,
    "DemarQuadricepsC": t2.DEMAR_BAD,
    "OrthosisControllerC": t2.ORTHOSIS_BAD,
    "EmgTorqueEstimatorC": t2.ESTIMATOR_BAD,
    "WearerC": t2.WEARER_BAD,
    "FesControllerC": t2.FES_BAD,
    "OrthosisEncoderC": hw.ENCODER_BAD,
    "OrthosisMotorC": {**hw.MOTOR_BAD, "above maximum": {"delay_samples": 1001}},
    "KneeJointC": {"torque": {"tau_muscle": float("nan")}},
}


@pytest.mark.parametrize("name", NATIVE)
def test_fmi3_twin_gives_the_fmi2_twins_outputs(versions, name):
    c2, c3 = versions(name)
    for params, inputs, steps, start in _cases(name):
        a = drive(c2, params, inputs, steps, start=start)
        b = drive(c3, params, inputs, steps, start=start)
        assert a.failure is None and b.failure is None, (params, a.failure, b.failure)
        assert a.names == b.names
        assert np.array_equal(a.rows, b.rows, equal_nan=True), params
        rolled = drive(c3, params, inputs, steps, start=start, rollback=(40, 25))
        assert np.array_equal(rolled.rows, b.rows, equal_nan=True), params


@pytest.mark.parametrize("name", NATIVE)
def test_fmi3_twin_refuses_what_the_fmi2_twin_refuses(versions, name):
    c2, c3 = versions(name)
    steps = (0.01,) * 3 if name == "FesControllerC" else (1e-3,) * 3
    for params in _BAD[name].values():
        reason = refusal(c2, params, steps)
        assert reason and refusal(c3, params, steps) == reason


@pytest.mark.parametrize("name", NATIVE)
def test_fmpy_simulates_both_versions_alike(versions, name):
    c2, c3 = versions(name)
    sets = {"KneeJointC": {"tau_muscle": 3.0}, **t2.HOST_SETS}[name]
    a = fmpy.simulate_fmu(str(c2), stop_time=0.3, start_values=sets)
    b = fmpy.simulate_fmu(str(c3), stop_time=0.3, start_values=sets)
    assert a.dtype.names == b.dtype.names and len(a) == len(b) > 10
    for column in a.dtype.names:
        assert np.array_equal(a[column], b[column], equal_nan=True), column


@pytest.mark.parametrize("name", NATIVE)
def test_fmi3_twin_runs_in_a_c_host_with_an_empty_environment(versions, name, build_dir, tmp_path):
    c2, c3 = versions(name)
    md = fmpy.read_model_description(str(c3))
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]
    sets = {"KneeJointC": {"tau_muscle": 3.0}, **t2.HOST_SETS}[name]
    step = float(md.defaultExperiment.stepSize)
    expected = t2.fmpy_rows(c2, sets, outputs, 0.3, step)  # the FMI 2.0 twin through fmpy
    t2.assert_runs_without_python(c3, expected, sets, outputs, step, build_dir, tmp_path)
