"""Timing measurements shared by ``bench/bench_fes.py`` and ``kneecosim report``.

- :func:`run_master`: one scenario run through the master, recording in memory;
- :func:`run_bare`: the same fmi2SetReal / fmi2DoStep / fmi2GetReal calls on the same FMUs in a
  minimal loop (the FMUs' own work included), the baseline of the master's overhead;
- :func:`master_overhead`: the ratio of the two (best of ``repeat``);
- :func:`mpc_solve_times`: the controller's recorded solve times, one per control period.
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.orchestration.master.fmi import FMI2_TRUE
from kneecosim.orchestration.master.loading import FmuResolver
from kneecosim.orchestration.master.system import System
from kneecosim.orchestration.outputs.recorder import Recorder
from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario

#: Start values that make the FES controller report its MPC solve wall time (off by default so
#: that results are repeatable).
MEASURE_SOLVE_TIME = {"controller.measure_solve_time": True}


def _scenario(path: Path, overrides: dict[str, Any] | None):
    scenario = load_scenario(path)
    if overrides:
        scenario = apply_overrides(scenario, overrides)
    return scenario


def run_master(
    path: Path,
    resolve: FmuResolver,
    overrides: dict[str, Any] | None = None,
    clock: Any = time.perf_counter,
    stepping: str = "auto",
    info: dict[str, Any] | None = None,
) -> tuple[float, float, dict[str, np.ndarray]]:
    """(total s by ``clock``, stepping-loop wall s, recorded arrays) for one run through the
    master (initialisation included in the total); ``stepping`` as :class:`System` takes it
    ("auto": the compiled stepping kernel where it can run, "python": the Python loop).
    ``info``, if given, gets the loop the run used (``info["stepping"]``)."""
    scenario = _scenario(path, overrides)
    system = System(scenario, resolve, stepping=stepping)
    recorder = Recorder(None, system.recorded_names)
    t0 = clock()
    result = system.run(recorder)
    total = clock() - t0
    system.free()
    if info is not None:
        info["stepping"] = dict(system.stepping)
    if result.status != "ok":
        raise RuntimeError(f"{path}: {result.message}")
    return total, result.wall_time, recorder.arrays()


def run_bare(
    path: Path,
    resolve: FmuResolver,
    overrides: dict[str, Any] | None = None,
    clock: Any = time.perf_counter,
) -> float:
    """The same FMU calls as the master, in a minimal loop; returns the loop's time by ``clock``."""
    scenario = _scenario(path, overrides)
    system = System(scenario, resolve)
    system.initialise()
    base = scenario.step
    n = round((scenario.stop_time - scenario.start_time) / base)
    plan = []
    for c in system.order:  # everything looked up once: the loop is only the calls
        handle, set_real, get_real, do_step, _ = c.slave.raw_fmi2()
        inputs, outputs = c.ports.inputs, c.ports.outputs
        plan.append(
            (
                c.multiple,
                ctypes.c_double(c.multiple * base),
                handle,
                set_real,
                get_real,
                do_step,
                list(c.ports.input_sources),
                None if inputs is None else (inputs.vrs, inputs.count, inputs.values),
                None if outputs is None else (outputs.vrs, outputs.count, outputs.values),
            )
        )
    t0 = clock()
    for k in range(n):
        t = k * base
        for m, h, handle, set_real, get_real, do_step, sources, inputs, outputs in plan:
            if k % m:
                continue
            if inputs is not None:
                vals = inputs[2]
                for i, (src, idx) in enumerate(sources):
                    vals[i] = src[idx]
                set_real(handle, *inputs)
            do_step(handle, ctypes.c_double(t), h, FMI2_TRUE)
            if outputs is not None:
                get_real(handle, *outputs)
    wall = clock() - t0
    system.free()
    return wall


def master_overhead(
    path: Path,
    resolve: FmuResolver,
    repeat: int = 3,
    overrides: dict[str, Any] | None = None,
    stepping: str = "auto",
) -> dict[str, Any]:
    """The master's stepping loop against the bare FMU calls it makes, best of ``repeat`` each.

    Returns ``loop`` and ``bare`` (s), their ``ratio`` and the master run's recorded ``data``.
    The bare calls are made from a minimal Python loop through ctypes; ``stepping`` chooses
    the master's loop (the compiled kernel, where it runs, makes the same calls from C).
    """
    loops, bares = [], []
    data: dict[str, np.ndarray] = {}
    for _ in range(max(1, repeat)):
        # CPU time of this process: both loops are single-threaded and CPU-bound, and CPU time
        # does not count the moments other processes on the machine hold the core
        loop, _, data = run_master(path, resolve, overrides, time.process_time, stepping)
        loops.append(loop)
        bares.append(run_bare(path, resolve, overrides, clock=time.process_time))
    loop, bare = min(loops), min(bares)
    return {"loop": loop, "bare": bare, "ratio": loop / bare, "repeat": len(loops), "data": data}


def mpc_solve_times(
    data: dict[str, np.ndarray], column: str = "controller.solve_time", every: int = 10
) -> np.ndarray:
    """Recorded solve times (s), one sample per control period (``every`` recorded rows: a
    10 ms controller recorded at 1 ms), positive ones only (0 = no solve, e.g. pole placement)."""
    samples = np.asarray(data[column], dtype=float)[1::every]
    return samples[samples > 0]
