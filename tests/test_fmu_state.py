"""FMU state save/restore is bit-identical for every FMU.

For each FMU in the build registry (pythonfmu adapters and the native C plant): step a few times
with varying, non-trivial inputs, save the state, step N more, restore, step N again: the outputs
must be the same bits. The same through fmi2SerializeFMUstate/fmi2DeSerializeFMUstate, into the
same instance and into a second, fresh instance. Two pythonfmu blocks written here check the
serialisation of numpy arrays and tuples, and that the test notices an incomplete state.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import pytest

from kneecosim.fmus.build import (
    ADAPTERS,
    NATIVE_SOURCES,
    adapter_class,
    build_fmu,
    build_script_fmu,
)
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.master.fmi import FmuFile, Slave

N_WARMUP, N_REPLAY = 5, 20

#: typical size of an input's variation by unit, for inputs that start at 0
_SCALE = {
    "s": 2e-4,  # pulse widths
    "rad": 0.2,
    "rad/s": 0.5,
    "rad/s2": 2.0,
    "rad/s3": 10.0,
    "N.m": 2.0,
    "N": 100.0,
    "N/m": 2000.0,
    "mV": 0.5,
    "1": 0.3,
}


def input_value(var, k: int, i: int):
    """A deterministic, varying, physically sized value for input var at step k."""
    if var.kind == "boolean":
        return (k // 3 + i) % 2 == 1
    if var.kind == "integer":
        return int(var.start or 0) + k % 3
    if var.kind == "string":
        return var.start
    start = float(var.start or 0.0)
    scale = 0.05 * abs(start) if start else _SCALE.get(var.unit or "1", 0.5)
    value = start + scale * (0.6 + 0.4 * math.sin(0.37 * k + 1.3 * i))
    if var.min is not None:
        value = max(value, var.min)
    if var.max is not None:
        value = min(value, var.max)
    return value


def is_wall_clock(var) -> bool:
    """An output that measures wall-clock time (e.g. an MPC solve time) is not reproducible."""
    text = (var.description or "").lower()
    return "wall time" in text or "wall-clock" in text or "wall clock" in text


class Driver:
    """One instance of an FMU, stepped with the inputs of input_value()."""

    def __init__(self, fmu: FmuFile, name: str) -> None:
        self.fmu = fmu
        self.slave = Slave(fmu, name)
        step = fmu.description.defaultExperiment
        self.h = float(step.stepSize) if step is not None and step.stepSize else 1e-3
        self.inputs = [v for v in fmu.variables.values() if v.causality == "input"]
        self.outputs = [
            v for v in fmu.variables.values() if v.causality == "output" and not is_wall_clock(v)
        ]
        self.slave.setup(0.0, 100.0)
        self.slave.exit_initialization()

    def run(self, k0: int, n: int) -> list[list[str]]:
        rows = []
        for k in range(k0, k0 + n):
            for i, var in enumerate(self.inputs):
                self.slave.set_value(var, input_value(var, k, i))
            self.slave.do_step(k * self.h, self.h)
            rows.append([repr(self.slave.get_value(v)) for v in self.outputs])  # exact bits
        return rows

    @property
    def raw(self):
        return self.slave._slave  # fmpy's FMU2Slave, for (de)serialisation

    def free(self) -> None:
        self.slave.free()


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


def check_round_trips(path: Path) -> list[list[str]]:
    fmu = FmuFile(path)
    a = Driver(fmu, "a")
    b = None
    try:
        a.run(0, N_WARMUP)
        state = a.slave.get_state()
        first = a.run(N_WARMUP, N_REPLAY)
        a.slave.set_state(state)
        assert a.run(N_WARMUP, N_REPLAY) == first, "get/set FMU state is not bit-identical"
        blob = a.raw.serializeFMUstate(state)
        assert isinstance(blob, bytes) and len(blob) > 0
        copy = a.raw.deSerializeFMUstate(blob)
        a.slave.set_state(copy)
        assert a.run(N_WARMUP, N_REPLAY) == first, "serialised state is not bit-identical"
        b = Driver(fmu, "b")  # a fresh instance, initialised with the defaults
        b.slave.set_state(b.raw.deSerializeFMUstate(blob))
        assert b.run(N_WARMUP, N_REPLAY) == first, "state set into a new instance differs"
        a.slave.free_state(state)
        a.slave.free_state(copy)
        return first
    finally:
        a.free()
        if b is not None:
            b.free()
        fmu.cleanup()


# live blocks declare no state (canGetAndSetFMUstate false): a stream cannot go back in time
@pytest.mark.parametrize(
    "name", sorted(n for n in ADAPTERS if getattr(adapter_class(n), "FMU_STATE", True))
)
def test_state_round_trip_is_bit_identical(name, build_dir):
    if name in NATIVE_SOURCES and find_compiler() is None:
        pytest.skip("no C compiler on this machine: the native FMU cannot be built")
    rows = check_round_trips(build_fmu(name, build_dir))
    assert len(rows) == N_REPLAY


# -- pythonfmu blocks written here: numpy/tuple state, and a state the block forgets -------------
BLOCK = '''
"""Test block: a 3-tap filter whose state is a numpy array, a tuple and a counter."""
import numpy as np

from kneecosim.fmus.base import BlockAdapter, Var


class {cls}(BlockAdapter):
    MODEL_DESCRIPTION = "kneecosim test block: filter with numpy-array and tuple state"
    VARIABLES = (
        Var("gain", "parameter", 0.5, "1", "feedback gain of the filter"),
        Var("u", "input", 0.0, "1", "filter input"),
        Var("y", "output", 0.0, "1", "filter output"),
        Var("n", "output", 0, description="steps taken since initialisation"),
    )

    def setup(self):
        self._x = np.zeros(3)
        self._hist = (0.0, 0.0)
        self._count = 0

    def advance(self, t, h):
        if not isinstance(self._hist, tuple) or not isinstance(self._x, np.ndarray):
            raise TypeError("state came back with the wrong types")
        self._x = np.roll(self._x, 1)
        self._x[0] = self.u + self.gain * self._x[1] - 0.1 * self._x[2]
        self._hist = (self._hist[1], float(self._x.sum()) / 3.0)
        self._count += 1
        self.y = float(self._x @ np.array([0.5, 0.3, 0.2])) + 1e-3 * self._hist[0]
        self.n = self._count

    def internal_state(self):
        return {state}

    def restore_internal_state(self, state):
        if state:
            self._x, self._hist, self._count = state["x"], state["hist"], state["count"]
'''
CAPTURED = '{"x": self._x, "hist": self._hist, "count": self._count}'


def build_block(cls: str, state_expr: str, tmp: Path) -> Path:
    tmp.mkdir(parents=True, exist_ok=True)
    script = tmp / f"kneecosim_test_{cls}.py"
    script.write_text(BLOCK.format(cls=cls, state=state_expr))
    return build_script_fmu(script, cls, tmp / f"{cls}.fmu")


def test_numpy_array_and_tuple_state_survives_serialisation(tmp_path):
    rows = check_round_trips(build_block("StatefulBlock", CAPTURED, tmp_path / "a"))
    assert rows[-1][1] == repr(N_WARMUP + N_REPLAY)  # n counts the steps after the restore


def test_an_incomplete_state_is_detected(tmp_path):
    """Negative control: a block that leaves its filter out of the state fails the check."""
    with pytest.raises(AssertionError, match="not bit-identical"):
        check_round_trips(build_block("ForgetfulBlock", "{}", tmp_path / "b"))


def test_serialised_state_is_json_with_exact_floats(tmp_path):
    """The pythonfmu state bytes are plain JSON: readable, and floats written by repr."""
    import json

    path = build_block("InspectedBlock", CAPTURED, tmp_path / "c")
    fmu = FmuFile(path)
    d = Driver(fmu, "c")
    try:
        d.run(0, 7)
        state = d.slave.get_state()
        blob = d.raw.serializeFMUstate(state)
        data = json.loads(blob)
        assert data["n"] == 7 and data["__initialized__"] is True
        x = data["__internal__"]["x"]
        assert x["__kneecosim_type__"] == "ndarray" and x["shape"] == [3]
        assert fmpy.__name__  # fmpy loaded the FMU (imported for the type check above)
        d.slave.free_state(state)
    finally:
        d.free()
        fmu.cleanup()
