"""The master's parts: algorithms, multirate without a schedule table, manipulators,
a System that leaves the scenario unchanged."""

from __future__ import annotations

import copy
import tracemalloc

import numpy as np

from kneecosim.orchestration.master.algorithm import GaussSeidel, Jacobi
from kneecosim.orchestration.master.manipulators import Overrides
from kneecosim.orchestration.master.system import System
from kneecosim.orchestration.outputs.recorder import Recorder
from kneecosim.orchestration.scenario.schema import scenario_from_dict


def _two_references(step_a: float, step_b: float, stop: float) -> dict:
    return {
        "simulation": {"stop_time": stop, "step": 1e-3, "output_interval": 1e-3},
        "components": {
            "a": {"fmu": "Reference", "step": step_a, "parameters": {"kind": "sinusoid"}},
            "b": {"fmu": "Reference", "step": step_b, "parameters": {"kind": "sinusoid"}},
        },
        "record": ["a.phi_ref", "b.phi_ref"],
    }


def test_coprime_multirate_steps_cost_no_memory(resolve):
    """Steps of 9973 and 9967 base steps: a precomputed schedule over their least common
    multiple (99.4 million grid points) would take gigabytes; deciding per step takes none.
    (A scenario file must divide its run by every step, so the multiples are set on the
    System's components: the algorithm is what is tested.)"""
    scenario = scenario_from_dict(_two_references(1e-3, 1e-3, 20.0))
    system = System(scenario, resolve)
    system.components["a"].multiple = 9973
    system.components["b"].multiple = 9967
    recorder = Recorder(None, system.recorded_names)
    tracemalloc.start()
    try:
        result = system.run(recorder)
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        system.free()
    assert result.status == "ok", result.message
    assert peak < 50e6, f"peak traced memory {peak / 1e6:.0f} MB"
    data = recorder.arrays()
    # a steps at t = 0, 9.973, 19.946 (b at 0, 9.967, 19.934); Gauss-Seidel reads its outputs
    # right after each of its steps, so they change in the row one base step later
    changes = np.flatnonzero(np.diff(data["a.phi_ref"]) != 0) + 1
    assert np.allclose(data["time"][changes], [0.001, 9.974, 19.947])
    changes = np.flatnonzero(np.diff(data["b.phi_ref"]) != 0) + 1
    assert np.allclose(data["time"][changes], [0.001, 9.968, 19.935])


def test_algorithms_are_named_by_the_scenario(resolve):
    for name, kind in (("gauss-seidel", GaussSeidel), ("jacobi", Jacobi)):
        doc = _two_references(1e-3, 1e-3, 0.01)
        doc["simulation"]["algorithm"] = name
        system = System(scenario_from_dict(doc), resolve)
        try:
            assert isinstance(system.initialise(), kind)
        finally:
            system.free()


def _knee(events: list | None = None) -> dict:
    return {
        "simulation": {"stop_time": 0.05, "step": 1e-3},
        "components": {"knee": {"fmu": "KneeJoint"}},
        "record": ["knee.phi"],
        "events": events or [],
    }


def _run(system: System) -> dict:
    recorder = Recorder(None, system.recorded_names)
    try:
        result = system.run(recorder)
    finally:
        system.free()
    assert result.status == "ok", result.message
    return recorder.arrays()


def test_override_manipulator_holds_a_value(resolve):
    """An Overrides manipulator sets its value before every step from its start time on: on an
    input nothing else sets, the same as one event at that time, and not the same as none."""
    held = Overrides([("knee", "tau_disturbance", -5.0)], None, start=0.02)  # type: ignore[arg-type]
    system = System(scenario_from_dict(_knee()), resolve, manipulators=[held])
    held.setter = system.set_variable
    overridden = _run(system)
    event = [{"time": 0.02, "set": {"knee.tau_disturbance": -5.0}}]
    with_event = _run(System(scenario_from_dict(_knee(event)), resolve))
    untouched = _run(System(scenario_from_dict(_knee()), resolve))
    assert np.array_equal(overridden["knee.phi"], with_event["knee.phi"])
    assert not np.array_equal(overridden["knee.phi"], untouched["knee.phi"])


def test_system_leaves_the_scenario_unchanged(resolve):
    """Validation gives a new object (the Wiring): the scenario it was given stays as it was."""
    doc = _knee([{"time": 0.005, "set": {"knee.tau_disturbance": -5}}])
    doc["components"]["knee"]["parameters"] = {"phi0": 1}  # ints for Reals: converted
    scenario = scenario_from_dict(doc)
    before = copy.deepcopy(scenario)
    system = System(scenario, resolve)
    try:
        assert system.wiring.start_values == (("knee", "phi0", 1.0),)
        assert isinstance(system.wiring.start_values[0][2], float)
        assert system.wiring.events[0].values == (("knee", "tau_disturbance", -5.0),)
    finally:
        system.free()
    assert type(scenario.components["knee"].parameters["phi0"]) is int
    assert scenario.components["knee"].parameters == before.components["knee"].parameters
    assert scenario.events == before.events
