"""Run an exported SSP package in libcosim (Open Simulation Platform), the C++ master of libcosimpy.

This is the "our FMUs in another master" check: libcosim reads the SystemStructure.ssd itself
(components, connections, parameter sets, ``osp:StepSizeHint``), instantiates the FMUs with its
own FMI loader and steps them with its fixed-step algorithm (Jacobi: every due component steps
with the inputs transferred after the previous macro step; a component's outputs are passed on
when its own step ends). Only what SSP cannot say is taken from the kneecosim annotation here:
which variables to record, the output interval and scheduled events (applied through libcosim's
override manipulator before the step at their time, as the kneecosim master does).

libcosim runs in this process: a kneecosim Python FMU then reuses *this* interpreter (its loader
finds it initialised, so it neither loads nor starts Python). libcosim steps components on
worker threads; each FMU call takes the GIL, which ctypes releases while libcosim runs.

``libcosimpy`` is optional: :func:`libcosim_available` says whether it can be imported.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.orchestration.master.fmi import FmuFile
from kneecosim.orchestration.scenario.schema import ScenarioError
from kneecosim.orchestration.ssp.read import load_ssp


class LibcosimError(RuntimeError):
    """libcosim refused the package or failed during the run (its own message attached)."""


def libcosim_available() -> bool:
    """Whether libcosimpy can be imported here (libcosim has x86_64 wheels only)."""
    try:
        import libcosimpy.CosimExecution  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "not usable here"
        return False
    return True


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message

    try:
        return get_last_error_message()
    except Exception:  # noqa: BLE001 - only the text of an error already being raised
        return "(no message)"


def _samples(observer: Any, slave: int, vr: int, n: int, integer: bool) -> tuple[list, list]:
    """(times in ns, values) of a time series from step 0. libcosim keeps one sample per step
    of that component (one per decimation period for a multi-rate one). libcosimpy's wrapper
    drops the last sample when step 0 is among them, so the C function is called directly."""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32

    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimObserver import CosimObserver

    c_type = c_int if integer else c_double
    fn = wrap_function(
        lib=libcosimc(),
        funcname="cosim_observer_slave_get_integer_samples"
        if integer
        else "cosim_observer_slave_get_real_samples",
        argtypes=[
            POINTER(CosimObserver),
            c_int,
            c_uint32,
            c_int64,
            c_size_t,
            c_type * n,
            c_int64 * n,
            c_int64 * n,
        ],
        restype=c_int64,
    )
    values, steps, times = (c_type * n)(), (c_int64 * n)(), (c_int64 * n)()
    got = fn(observer.ptr(), slave, vr, 0, n, values, steps, times)
    if got < 1 or steps[0] != 0:
        raise LibcosimError(f"libcosim returned no samples from step 0: {_last_error()}")
    return list(times[:got]), [float(v) for v in values[:got]]


def run_ssp_in_libcosim(
    ssp_path: str | Path, record: list[str] | None = None, log_level: str = "error"
) -> dict[str, np.ndarray]:
    """Run an SSP package in libcosim; return ``{"time": ..., "inst.var": ...}`` arrays.

    ``record`` defaults to the package's recorded variables (else every Real output). Rows are
    taken every output interval, from the start time to the stop time, like the kneecosim master.
    """
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    ssp_path = Path(ssp_path).resolve()
    scenario = load_ssp(ssp_path)
    if scenario.algorithm != "jacobi":
        raise ScenarioError(
            f"{ssp_path}: the package asks for {scenario.algorithm} coupling; libcosim's "
            "fixed-step algorithm is Jacobi (export with --algorithm jacobi to compare)"
        )
    log_output_level(getattr(CosimLogLevel, log_level.upper()))

    files = [FmuFile(scenario.resolve_fmu(c.fmu)) for c in scenario.components.values()]
    try:
        try:
            execution = CosimExecution.from_ssp_file(str(ssp_path), step_size=_ns(scenario.step))
        except AssertionError:
            raise LibcosimError(f"libcosim cannot load {ssp_path}: {_last_error()}") from None
        return _run(execution, scenario, record, CosimObserver, CosimManipulator, CosimVariableType)
    finally:
        for fmu in files:
            fmu.cleanup()


def _run(execution, scenario, record, CosimObserver, CosimManipulator, CosimVariableType):
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    variables: dict[str, dict[str, Any]] = {}
    for name, idx in index.items():
        variables[name] = {v.name.decode(): v for v in execution.slave_variables(idx)}
    real, integer = CosimVariableType.REAL.value, CosimVariableType.INTEGER.value

    def lookup(full: str, where: str) -> tuple[int, Any]:
        inst, var = full.split(".", 1)
        if inst not in index or var not in variables[inst]:
            raise ScenarioError(f"{scenario.where}: {where} {full}: not in the libcosim system")
        return index[inst], variables[inst][var]

    names = record if record is not None else scenario.record
    if names is None:
        names = [
            f"{inst}.{v}"
            for inst in scenario.components
            for v, d in variables[inst].items()
            if d.causality == 2 and d.type == real  # Real outputs
        ]
    columns = [(full, *lookup(full, "recorded variable")) for full in names]
    base, t0 = scenario.step, scenario.start_time
    n_steps = max(1, round((scenario.stop_time - t0) / base))
    # the default time-series observer keeps only the newest 10000 samples: size it to the run
    observer = CosimObserver.create_time_series(buffer_size=n_steps + 1)
    execution.add_observer(observer)
    for full, idx, var in columns:
        if var.type not in (real, integer):
            raise ScenarioError(
                f"{scenario.where}: recorded variable {full}: libcosim's time-series observer "
                "records Real and Integer variables only"
            )
        observer.start_time_series(idx, var.reference, CosimVariableType(var.type))
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)

    def apply(event) -> None:
        for full, value in event.values.items():
            idx, var = lookup(full, f"event at t={event.time}")
            if var.type == real:
                ok = manipulator.slave_real_values(idx, [var.reference], [float(value)])
            elif var.type == CosimVariableType.BOOLEAN.value:
                ok = manipulator.slave_boolean_values(idx, [var.reference], [bool(value)])
            elif var.type == integer:
                ok = manipulator.slave_integer_values(idx, [var.reference], [int(value)])
            else:
                ok = manipulator.slave_string_values(idx, [var.reference], [str(value).encode()])
            if not ok:
                raise LibcosimError(f"libcosim cannot set {full}: {_last_error()}")

    record_every = max(1, round(scenario.output_interval / base))
    done = 0
    # Steps are counted, not times: an event applies before the step at the first grid point
    # at or after its time, as in the kneecosim master.
    for event in scenario.events:
        due = next((k for k in range(n_steps + 1) if event.time <= t0 + k * base + 1e-12), None)
        if due is None:
            continue
        if due > done:
            if not execution.step(due - done):
                raise LibcosimError(f"libcosim step failed: {_last_error()}")
            done = due
        apply(event)
    if n_steps > done and not execution.step(n_steps - done):
        raise LibcosimError(f"libcosim step failed: {_last_error()}")
    kept = list(range(0, n_steps + 1, record_every))
    grid_ns = np.array([_ns(t0 + k * base) for k in kept])
    out = {"time": np.array([t0 + k * base for k in kept])}
    for full, idx, var in columns:
        times, values = _samples(observer, idx, var.reference, n_steps + 1, var.type == integer)
        # each row gets the newest sample at or before its time (a component's outputs hold
        # between its steps); 500 ns absorbs libcosim's integer-nanosecond time rounding
        pick = np.searchsorted(np.array(times), grid_ns + 500, side="right") - 1
        out[full] = np.array(values, dtype=float)[pick]
    return out
