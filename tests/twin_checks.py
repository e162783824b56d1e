"""Differential checks of a native twin against its Python FMU.

Both FMUs are driven through the same FMI calls (kneecosim.orchestration.master.fmi: real FMUs
through
fmpy): the same parameters, the same input sequence (random sequences included), the same steps;
every output is read after every step. ``refusal`` runs a parameter set to its first failure and
returns the logged reason, so the tests can check that both refuse the same things the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.orchestration.master.fmi import FmiError, FmuFile, Slave

Inputs = Callable[[int, float], dict[str, Any]]  # step index, time -> input values


@dataclass
class Trace:
    """Outputs (one row after initialisation, one per step) and how the run ended."""

    names: list[str]
    rows: np.ndarray
    failure: str | None = None
    messages: list[str] = field(default_factory=list)


def _numeric_outputs(fmu: FmuFile) -> list[str]:
    return [
        n
        for n, v in fmu.variables.items()
        if v.causality == "output" and v.kind in ("real", "integer", "boolean")
    ]


def drive(
    path: Path,
    params: dict[str, Any],
    inputs: Inputs,
    steps: Sequence[float],
    start: float = 0.0,
    rollback: tuple[int, int] | None = None,
    exclude: Sequence[str] = (),
) -> Trace:
    """Run one FMU: ``steps`` are the step sizes. ``rollback=(k, m)``: after step k save the
    state, run m steps, restore it and go on (the rows of the m discarded steps are dropped)."""
    fmu = FmuFile(path)
    slave = Slave(fmu, "block")
    v = fmu.variables
    names = [n for n in _numeric_outputs(fmu) if n not in exclude]
    rows: list[list[float]] = []

    def read() -> list[float]:
        return [float(slave.get_value(v[n])) for n in names]

    try:
        try:
            for name, value in params.items():
                slave.set_value(v[name], value)
            slave.setup(start, start + sum(steps) + 1.0)
            slave.exit_initialization()
            rows.append(read())
            t = start
            for k, h in enumerate(steps):
                for name, value in inputs(k, t).items():
                    slave.set_value(v[name], value)
                slave.do_step(t, h)
                t += h
                rows.append(read())
                if rollback and k == rollback[0]:
                    state, saved_t, saved_rows = slave.get_state(), t, len(rows)
                    for j in range(rollback[1]):
                        for name, value in inputs(k + 1 + j, t).items():
                            slave.set_value(v[name], value)
                        slave.do_step(t, steps[min(k + 1 + j, len(steps) - 1)])
                        t += steps[min(k + 1 + j, len(steps) - 1)]
                    slave.set_state(state)
                    slave.free_state(state)
                    t = saved_t
                    del rows[saved_rows:]
        except FmiError as exc:
            return Trace(names, np.array(rows), str(exc), list(slave.messages))
        return Trace(names, np.array(rows), None, list(slave.messages))
    finally:
        slave.free()
        fmu.cleanup()


def max_relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max(|a|, |b|, 1e-300) over all entries (0 where both are equal, NaN too)."""
    assert a.shape == b.shape, (a.shape, b.shape)
    same = (a == b) | (np.isnan(a) & np.isnan(b))
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)
    rel = np.where(same, 0.0, np.abs(a - b) / scale)
    return float(rel.max()) if rel.size else 0.0


def assert_twins_agree(
    py: Path,
    c: Path,
    params: dict[str, Any],
    inputs: Inputs,
    steps: Sequence[float],
    tolerance: float = 1e-12,
    **kwargs: Any,
) -> tuple[Trace, Trace]:
    """Both FMUs give the same outputs at every step, within ``tolerance`` relative."""
    a = drive(py, params, inputs, steps, **kwargs)
    b = drive(c, params, inputs, steps, **kwargs)
    assert a.failure is None, a.failure
    assert b.failure is None, b.failure
    assert a.names == b.names
    error = max_relative_difference(a.rows, b.rows)
    assert error <= tolerance, f"max relative difference {error:.3g} > {tolerance:g}"
    return a, b


def refusal(path: Path, params: dict[str, Any], steps: Sequence[float] = (1e-3,) * 3) -> str:
    """Run a parameter set until its first failure; the failing call's reason with the
    instance name and the call's timestamp kept ("" when nothing fails)."""
    trace = drive(path, params, lambda k, t: {}, steps)
    if trace.failure is None:
        return ""
    errors = [m for m in trace.messages if m.startswith("[Error]")]
    return errors[0].removeprefix("[Error] ") if errors else trace.failure


def random_sequence(seed: int, n: int, low: float, high: float) -> np.ndarray:
    """A reproducible random input sequence (uniform in [low, high])."""
    return np.random.default_rng(seed).uniform(low, high, n)
