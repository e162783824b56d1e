"""Native C twins against their Python FMUs, block by block (issue 16).

For each twin: the same interface as the Python FMU (every variable's name, value reference,
type, causality, variability, unit, bounds, start, description; the same output dependencies),
the same outputs at every step within 1e-12 relative for random input sequences and every mode,
the same result after a state save / restore, and the same refusals of bad parameters with the
same logged reason.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest

from kneecosim.fmus.build import build_fmu
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.fmus.native_twins import TWINS
from tests.twin_checks import assert_twins_agree, drive, refusal

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("twins")


@pytest.fixture(scope="module")
def pair(build_dir):
    """(Python FMU, C twin) of a twin name, built once per module."""
    cache: dict[str, tuple[Path, Path]] = {}

    def get(name: str) -> tuple[Path, Path]:
        if name not in cache:
            twin = TWINS[name]
            cache[name] = (build_fmu(twin.python_fmu, build_dir), build_fmu(name, build_dir))
        return cache[name]

    return get


@pytest.mark.parametrize("name", sorted(TWINS))
def test_same_interface_as_the_python_fmu(pair, name):
    py_path, c_path = pair(name)
    py = fmpy.read_model_description(str(py_path))
    c = fmpy.read_model_description(str(c_path))
    assert c.coSimulation.modelIdentifier == name and c.guid != py.guid
    assert not (c.generationTool or "").startswith("PythonFMU")
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "unit")
    fields += ("start", "min", "max", "description")
    for a, b in zip(py.modelVariables, c.modelVariables, strict=True):
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields]
    deps = [[d.name for d in u.dependencies] for u in c.outputs]
    assert deps == [[d.name for d in u.dependencies] for u in py.outputs]
    assert c.defaultExperiment.stepSize == py.defaultExperiment.stepSize


def steps_mixed(n: int) -> list[float]:
    """1 ms steps with every 7th 2.5 ms and every 11th 0.3 ms (variable communication steps)."""
    return [2.5e-3 if k % 7 == 3 else 3e-4 if k % 11 == 5 else 1e-3 for k in range(n)]


def assert_rollback_is_exact(py, c, params, inputs, steps):
    """Save at step 40, run 25 steps, restore: both FMUs then give the uninterrupted run."""
    plain = drive(c, params, inputs, steps)
    for path in (py, c):
        rolled = drive(path, params, inputs, steps, rollback=(40, 25))
        assert rolled.failure is None, rolled.failure
        assert np.array_equal(rolled.rows, plain.rows, equal_nan=True)


# -- StimulatorC ---------------------------------------------------------------------------------
STIMULATOR_CASES = {
    "default": {},
    "schedule": {"alpha_before": 0.1, "alpha_after": 0.6, "t_on": 0.05, "t_off": 0.2},
    "saturated": {"alpha_after": 1.0, "t_on": 0.01, "pw_slope": 5e-5, "pw_half": 2e-4},
    "threshold": {"alpha_after": 1e-9, "pw_threshold": 1e-4},
}


@pytest.mark.parametrize("case", sorted(STIMULATOR_CASES))
def test_stimulator_twin(pair, case):
    py, c = pair("StimulatorC")
    params = STIMULATOR_CASES[case]
    steps = steps_mixed(300)
    a, _ = assert_twins_agree(py, c, params, lambda k, t: {}, steps)
    alpha = a.rows[:, a.names.index("alpha")]
    assert alpha.min() >= 0.0 and alpha.max() <= 1.0
    assert_rollback_is_exact(py, c, params, lambda k, t: {}, steps)


STIMULATOR_BAD = {
    "zero slope": {"pw_slope": 0.0},
    "exp overflow": {"alpha_after": 0.5, "pw_slope": 1e-9, "pw_half": 9e-4, "pw_max": 1e-4},
}


@pytest.mark.parametrize("case", sorted(STIMULATOR_BAD))
def test_stimulator_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("StimulatorC")
    reason = refusal(py, STIMULATOR_BAD[case])
    assert reason and refusal(c, STIMULATOR_BAD[case]) == reason


# -- ReferenceC ----------------------------------------------------------------------------------
REFERENCE_CASES = {
    "step": {"kind": "step", "initial": 1.5, "final": 0.7, "t_start": 0.1},
    "smooth": {"kind": "smooth", "initial": 1.5, "final": 0.7, "t_start": 0.05, "duration": 0.2},
    "sinusoid": {
        "kind": "sinusoid",
        "offset": 1.0,
        "amplitude": 0.3,
        "frequency": 3.1,
        "phase": 0.4,
        "t_start": 0.02,
    },
    "segments": {
        "kind": "segments",
        "initial": 1.4,
        "moves": "0.02 0.1 1.0; 0.15, 0 0.8 ;0.2 0.05 1.2;",
    },
}


@pytest.mark.parametrize("case", sorted(REFERENCE_CASES))
@pytest.mark.parametrize("start", [0.0, 0.013])
def test_reference_twin(pair, case, start):
    py, c = pair("ReferenceC")
    params = REFERENCE_CASES[case]
    steps = steps_mixed(300)
    a, _ = assert_twins_agree(py, c, params, lambda k, t: {}, steps, start=start)
    assert np.ptp(a.rows[:, a.names.index("phi_ref")]) > 0.1  # the reference moves
    assert_rollback_is_exact(py, c, params, lambda k, t: {}, steps)


REFERENCE_BAD = {
    "kind": {"kind": "ramp"},
    "moves entry": {"kind": "segments", "moves": "0.1 0.2; 0.3 0.1 1.0"},
    "moves number": {"kind": "segments", "moves": "0.1 0.2 abc"},
    "moves hex": {"kind": "segments", "moves": "0x1 0.2 1.0"},
    "moves order": {"kind": "segments", "moves": "0.5 0.1 1.0; 0.2 0.1 0.5"},
    "not finite": {"kind": "sinusoid", "amplitude": math.inf},
    "not finite later": {"kind": "smooth", "initial": -1e308, "final": 1e308, "t_start": 0.0015},
    "nan time": {"kind": "sinusoid", "frequency": math.inf, "t_start": -1.0},
}


@pytest.mark.parametrize("case", sorted(REFERENCE_BAD))
def test_reference_twin_refuses_what_the_python_fmu_refuses(pair, case):
    py, c = pair("ReferenceC")
    reason = refusal(py, REFERENCE_BAD[case])
    assert reason and refusal(c, REFERENCE_BAD[case]) == reason
