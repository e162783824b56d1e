"""The knee plant as a native C FMU, KneeJointC.

Built by the real build (system C compiler, fmpy's FMI headers), its interface generated from the
Python adapter's Var declarations. Checked: the same modelDescription interface as KneeJoint, the
same bits as the Python plant (stops and substeps included), a run in a C host with an empty
environment (no Python anywhere), the Python KneeJoint in the same C host with nothing set, and
fes_step with the one-line swap KneeJoint -> KneeJointC.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest

from kneecosim.fmus.build import PACKAGE_ROOT, build_fmu
from kneecosim.fmus.host_check import run_in_c_host
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.master.fmi import FmiError, FmuFile, Slave
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import load_scenario

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

FES_STEP = PACKAGE_ROOT / "scenarios" / "fes_step.toml"


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="module")
def plants(build_dir) -> dict[str, Path]:
    return {n: build_fmu(n, build_dir) for n in ("KneeJoint", "KneeJointC")}


def test_same_interface_as_the_python_plant(plants):
    py = fmpy.read_model_description(str(plants["KneeJoint"]))
    c = fmpy.read_model_description(str(plants["KneeJointC"]))
    assert c.coSimulation.modelIdentifier == "KneeJointC" and c.guid != py.guid
    assert not c.generationTool.startswith("PythonFMU")
    fields = ("name", "valueReference", "causality", "variability", "initial", "unit")
    fields += ("start", "min", "max", "description")
    for a, b in zip(py.modelVariables, c.modelVariables, strict=True):
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields]
    deps = [[d.name for d in u.dependencies] for u in c.outputs]
    assert deps == [[d.name for d in u.dependencies] for u in py.outputs] == [[], []]


def drive(path: Path, params: dict[str, float], n: int = 4000) -> np.ndarray:
    """Torque that drives the knee into both hard stops; steps of 1, 2.5 and 3 ms (substeps)."""
    fmu = FmuFile(path)
    slave = Slave(fmu, "knee")
    v = fmu.variables
    try:
        for name, value in params.items():
            slave.set_value(v[name], value)
        slave.setup(0.0, 100.0)
        slave.exit_initialization()
        a = params.get("tau_g", 9.33)  # torques sized to the gravity torque
        t, rows = 0.0, []
        for k in range(n):
            slave.set_value(v["tau_muscle"], a * (1.3 * math.sin(2 * math.pi * 0.4 * t) + 0.2))
            slave.set_value(v["tau_disturbance"], a * (-0.33 if k % 700 < 350 else 0.05))
            h = (1e-3, 2.5e-3, 3e-3)[k % 3]
            slave.do_step(t, h)
            t += h
            rows.append((slave.get_value(v["phi"]), slave.get_value(v["dphi"])))
        return np.array(rows)
    finally:
        slave.free()
        fmu.cleanup()


@pytest.mark.parametrize(
    "params",
    [
        {"phi0": 0.3},
        {"phi0": 1.9, "J": 0.7, "tau_g": 18.0, "B": 2.0, "K": 4.0, "max_substep": 5e-4},
    ],
    ids=["fes-healthy", "aan-subject"],
)
def test_bit_identical_to_the_python_plant(plants, params):
    py = drive(plants["KneeJoint"], params)
    c = drive(plants["KneeJointC"], params)
    assert np.array_equal(py, c)
    # the run is not trivial: it reaches both hard stops (about -5 and 120 deg)
    assert py[:, 0].min() < math.radians(-5.0) and py[:, 0].max() > math.radians(120.0)


def host_rows(result) -> np.ndarray:
    assert result.returncode == 0, result.stderr
    return np.array([[float(x) for x in line.split(",")] for line in result.stdout.split()])


def slave_rows(path: Path, sets: dict[str, float], stop: float, h: float) -> np.ndarray:
    fmu = FmuFile(path)
    slave = Slave(fmu, "knee")
    try:
        for name, value in sets.items():
            slave.set_value(fmu.variables[name], value)
        slave.setup(0.0, stop)
        slave.exit_initialization()
        phi = fmu.variables["phi"]
        rows = [(0.0, slave.get_value(phi))]
        for k in range(round(stop / h)):
            slave.do_step(k * h, h)
            rows.append(((k + 1) * h, slave.get_value(phi)))
        return np.array(rows)
    finally:
        slave.free()
        fmu.cleanup()


def test_native_plant_runs_in_a_c_host_without_python(plants, build_dir):
    sets = {"phi0": 0.4, "tau_disturbance": -12.0}
    result = run_in_c_host(plants["KneeJointC"], 1.0, 1e-3, sets, ["phi"], {}, build_dir)
    rows = host_rows(result)
    assert np.array_equal(rows[:, 1], slave_rows(plants["KneeJointC"], sets, 1.0, 1e-3)[:, 1])
    assert rows[-1, 1] > math.radians(110.0)  # a flexion torque of 12 N m lifts the shank


def test_python_plant_in_a_c_host_needs_no_settings(plants, build_dir):
    """The Python KneeJoint in the same C host, empty environment: its loader finds the Python
    that built it and computes the same bits as the C plant."""
    sets = {"phi0": 0.4, "tau_disturbance": -12.0}
    result = run_in_c_host(plants["KneeJoint"], 0.2, 1e-3, sets, ["phi"], {}, build_dir)
    assert result.returncode == 0, result.stderr
    expected = slave_rows(plants["KneeJointC"], sets, 0.2, 1e-3)
    assert np.array_equal(host_rows(result)[:, 1], expected[:, 1])


def test_native_plant_refuses_invalid_calls(plants):
    fmu = FmuFile(plants["KneeJointC"])
    slave = Slave(fmu, "knee")
    v = fmu.variables
    try:
        slave.setup(0.0, 1.0)
        slave.exit_initialization()
        with pytest.raises(FmiError, match="output"):
            slave.set_value(v["phi"], 1.0)
        with pytest.raises(FmiError, match="fixed parameter"):
            slave.set_value(v["J"], 1.0)
        slave.set_value(v["tau_muscle"], math.nan)
        with pytest.raises(FmiError, match="non-finite input torque"):
            slave.do_step(0.0, 1e-3)
    finally:
        slave.free()
        fmu.cleanup()


@pytest.mark.skipif(not FES_STEP.exists(), reason="scenarios/fes_step.toml not written yet")
def test_fes_step_with_the_native_plant_matches(build_dir):
    scenario = load_scenario(FES_STEP)
    knee = scenario.components["knee"].model_copy(update={"fmu": "KneeJointC"})
    swapped = scenario.model_copy(update={"components": {**scenario.components, "knee": knee}})

    def resolve(name: str) -> Path:
        return build_fmu(name, build_dir)

    summary_py, py = run_single(scenario, None, resolve)
    summary_c, c = run_single(swapped, None, resolve)
    assert summary_py["status"] == summary_c["status"] == "ok"
    error = np.max(np.abs(py["knee.phi"] - c["knee.phi"]))
    assert error <= 1e-6
    # the closed loop works: within 2 deg of the 45 deg set point at the end
    assert abs(math.degrees(c["knee.phi"][-1]) - 45.0) < 2.0
