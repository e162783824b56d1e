"""The master's parts (issue 11): algorithms, multirate without a schedule table, manipulators,
a System that leaves the scenario unchanged."""

from __future__ import annotations

import copy
import tracemalloc

import numpy as np
import pytest

from kneecosim.orchestration.manipulators import Overrides
from kneecosim.orchestration.master import GaussSeidel, Jacobi, System
from kneecosim.orchestration.recorder import Recorder
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario import ScenarioError, scenario_from_dict


def _two_references(step_a: float, step_b: float, stop: float) -> dict:
    return {
        "simulation": {"stop_time": stop, "step": 1e-3, "output_interval": 1e-3},
        "components": {
            "a": {"fmu": "Reference", "step": step_a, "parameters": {"kind": "sinusoid"}},
            "b": {"fmu": "Reference", "step": step_b, "parameters": {"kind": "sinusoid"}},
        },
        "record": ["a.phi_ref", "b.phi_ref"],
    }


def test_coprime_multirate_steps_are_decided_per_step(resolve):
    """Steps of 13 and 11 base steps (co-prime): each component steps when its multiple divides
    the step index, with no schedule table. (Steps of 9973 and 9967 base steps over 20 s are
    refused by the schema: their last steps would overshoot the stop time, issue 13.)"""
    doc = _two_references(0.013, 0.011, 0.143)
    for name in ("a", "b"):  # the sinusoids start at once (the default waits 2 s)
        doc["components"][name]["parameters"].update(t_start=0.0, frequency=1.0)
    scenario = scenario_from_dict(doc)
    tracemalloc.start()
    summary, data = run_single(scenario, None, resolve)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert summary["status"] == "ok", summary["message"]
    assert peak < 50e6, f"peak traced memory {peak / 1e6:.0f} MB"
    # Gauss-Seidel reads a component's outputs right after each of its steps, so they change in
    # the row one base step later
    changes = np.flatnonzero(np.diff(data["a.phi_ref"]) != 0) + 1
    assert np.allclose(data["time"][changes], np.arange(11) * 0.013 + 0.001)
    changes = np.flatnonzero(np.diff(data["b.phi_ref"]) != 0) + 1
    assert np.allclose(data["time"][changes], np.arange(13) * 0.011 + 0.001)


def test_steps_that_overshoot_the_stop_time_are_refused():
    with pytest.raises(ScenarioError, match="components.a.step 9.973 s does not divide the run"):
        scenario_from_dict(_two_references(9.973, 9.967, 20.0))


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
