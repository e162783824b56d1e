"""Controllers are fail-safe: hypothesis drives the controller FMUs themselves.

Whatever the inputs (NaN, infinities, absurd angles, a reference jumping by 1e6), over
sequences of steps, each bounded output stays finite and inside its physical bounds, and a
non-finite sensor input gives exactly zero actuation and ``fault = true``; no call fails.

The harness is generic: a :class:`FailSafeSpec` names any kneecosim FMU (an ``ADAPTERS`` name),
its parameters, the inputs to fuzz, the output bounds (numbers or parameter names) and the
outputs that must drop to zero. Each example starts from the same saved FMU state
(fmi2SetFMUstate), so a failure replays exactly and hypothesis can shrink it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kneecosim.app.resolve import fmu_resolver
from kneecosim.orchestration.master.fmi import FmiError, FmuFile, Slave

#: Examples per controller configuration (CI default: 1500, i.e. 4500 in all).
EXAMPLES = int(os.environ.get("KNEECOSIM_FUZZ_EXAMPLES", "1500"))


@dataclass(frozen=True)
class FailSafeSpec:
    """What "fail-safe" means for one controller FMU configuration."""

    fmu: str  # a kneecosim FMU name (fmus/build.py ADAPTERS)
    parameters: dict[str, Any]
    inputs: tuple[str, ...]  # Real inputs to fuzz
    sensors: tuple[str, ...]  # a non-finite value here must give zero output and fault
    #: output -> (low, high): numbers, or parameter names (a leading "-" negates)
    bounds: dict[str, tuple[float | str, float | str]]
    zero_when_invalid: tuple[str, ...]
    fault: str = "fault"
    step_parameter: str | None = None  # parameter giving the communication step
    step: float = 1e-3
    nominal: dict[str, float] = field(default_factory=dict)  # plausible input values

    @property
    def id(self) -> str:
        return self.fmu + "".join(f"-{v}" for v in self.parameters.values())


FES_INPUTS = ("phi_ref", "dphi_ref", "ddphi_ref", "dddphi_ref", "phi", "dphi", "Kc", "Fc")
FES_BOUNDS: dict[str, tuple[float | str, float | str]] = {
    "alpha": (0.0, 1.0),
    "pulse_width": (0.0, "pw_max"),
}
FES_NOMINAL = {"phi_ref": 0.8, "phi": 1.2, "dphi": 0.0, "Kc": 1e3, "Fc": 10.0}
ORTHOSIS_INPUTS = ("phi", "dphi", "phi_ref", "dphi_ref", "ddphi_ref", "tau_h", "tau_hd")

SPECS = [
    FailSafeSpec(
        "FesController",
        {"mode": "mpc", "use_observer": False},
        FES_INPUTS,
        sensors=FES_INPUTS,
        bounds=FES_BOUNDS,
        zero_when_invalid=("alpha", "pulse_width"),
        step_parameter="Ts",
        nominal=FES_NOMINAL,
    ),
    FailSafeSpec(
        "FesController",
        {"mode": "pole_placement", "use_observer": True},
        FES_INPUTS,
        sensors=("phi_ref", "dphi_ref", "ddphi_ref", "dddphi_ref", "phi"),
        bounds=FES_BOUNDS,
        zero_when_invalid=("alpha", "pulse_width"),
        step_parameter="Ts",
        nominal=FES_NOMINAL,
    ),
    FailSafeSpec(
        "OrthosisController",
        {},
        ORTHOSIS_INPUTS,
        sensors=ORTHOSIS_INPUTS,
        bounds={"tau_e": ("-tau_max", "tau_max")},
        zero_when_invalid=("tau_e",),
        nominal={"phi": 1.0, "phi_ref": 1.2, "tau_h": 2.0},
    ),
]

SPECIAL = [math.nan, math.inf, -math.inf, 1e6, -1e6, 1e300, -1e300, 5e-324, 0.0, -0.0]
values = st.one_of(
    st.floats(-4.0, 4.0),  # plausible angles, velocities, torques
    st.floats(allow_nan=True, allow_infinity=True),  # anything a double can hold
    st.sampled_from(SPECIAL),
)


def steps_strategy(spec: FailSafeSpec) -> st.SearchStrategy[list[dict[str, float]]]:
    """Sequences of input vectors: anything at all, or nominal inputs with the reference (or
    any one input) jumping by up to 1e6 from one step to the next."""
    anything = st.fixed_dictionaries({name: values for name in spec.inputs})
    jump = st.sampled_from([1e6, -1e6, 1e3, -1e3, 1.0])
    jumped = st.tuples(st.sampled_from(spec.inputs), jump).map(
        lambda nj: {
            **{n: spec.nominal.get(n, 0.0) for n in spec.inputs},
            nj[0]: spec.nominal.get(nj[0], 0.0) + nj[1],
        }
    )
    nominal = st.just({n: spec.nominal.get(n, 0.0) for n in spec.inputs})
    return st.lists(st.one_of(anything, jumped, nominal), min_size=1, max_size=8)


class Controller:
    """One instance of a controller FMU, initialised once; its state is restored per example."""

    def __init__(self, spec: FailSafeSpec) -> None:
        self.spec = spec
        self.fmu = FmuFile(fmu_resolver()(spec.fmu))
        self.slave = Slave(self.fmu, f"fuzz_{spec.fmu}")
        var = self.fmu.variables
        for name, value in spec.parameters.items():
            self.slave.set_value(var[name], value)
        self.slave.setup(0.0, 1e9)
        self.slave.exit_initialization()
        self.step = (
            float(self.slave.get_value(var[spec.step_parameter]))
            if spec.step_parameter
            else spec.step
        )
        self.bounds = {
            out: (self._bound(lo), self._bound(hi)) for out, (lo, hi) in spec.bounds.items()
        }
        self.state = self.slave.get_state()

    def _bound(self, value: float | str) -> float:
        if isinstance(value, str):
            sign = -1.0 if value.startswith("-") else 1.0
            return sign * float(self.slave.get_value(self.fmu.variables[value.lstrip("-")]))
        return float(value)

    def run(self, steps: list[dict[str, float]]) -> None:
        """Drive the steps from the saved state, asserting fail-safety after each."""
        spec, var = self.spec, self.fmu.variables
        self.slave.set_state(self.state)
        t = 0.0
        for k, inputs in enumerate(steps):
            for name, value in inputs.items():
                self.slave.set_value(var[name], value)
            try:
                self.slave.do_step(t, self.step)
            except FmiError as exc:  # a controller must not stop the co-simulation
                pytest.fail(f"step {k} with inputs {inputs}: {exc}")
            t += self.step
            out = {name: self.slave.get_value(var[name]) for name in spec.bounds}
            fault = self.slave.get_value(var[spec.fault])
            for name, (lo, hi) in self.bounds.items():
                value = out[name]
                assert math.isfinite(value) and lo <= value <= hi, (
                    f"step {k}: {name} = {value} outside [{lo}, {hi}] for inputs {inputs}"
                )
            if not all(math.isfinite(inputs[name]) for name in spec.sensors):
                assert fault is True, f"step {k}: invalid input {inputs} but fault = {fault}"
                for name in spec.zero_when_invalid:
                    assert out[name] == 0.0, f"step {k}: {name} = {out[name]} on {inputs}"

    def free(self) -> None:
        self.slave.free_state(self.state)
        self.slave.free()


@pytest.fixture(scope="module", params=SPECS, ids=[s.id for s in SPECS])
def controller(request: pytest.FixtureRequest):
    ctl = Controller(request.param)
    yield ctl
    ctl.free()


@pytest.mark.slow
def test_controller_stays_in_bounds_whatever_its_inputs(controller: Controller) -> None:
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,  # the same examples on every CI run
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )
    @given(steps=steps_strategy(controller.spec))
    def fuzz(steps: list[dict[str, float]]) -> None:
        controller.run(steps)

    fuzz()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_invalid_sensor_input_gives_zero_and_fault(controller: Controller, bad: float) -> None:
    """Each sensor alone made invalid, after a step with nominal inputs."""
    spec = controller.spec
    nominal = {n: spec.nominal.get(n, 0.0) for n in spec.inputs}
    for sensor in spec.sensors:
        controller.run([nominal, {**nominal, sensor: bad}])  # asserts zero output and fault
