"""Co-simulation algorithms (libcosim's ``algorithm``): how one base step moves the components.

- :class:`GaussSeidel`: in stepping order, each due component reads the newest outputs of its
  sources, steps, and its outputs are read at once;
- :class:`Jacobi`: all due components read the outputs of the previous grid point, then step;
  a component's outputs pass on when its own (multi-rate) step ends, as in libcosim.

Multirate by decimation: a component with step ``m*h`` steps at every m-th grid point ``k``
(``k % m == 0``), decided per step, so that co-prime multiples cost no memory. The step of one
component is a closure bound once (the hot path): FMI 2 Real-only components call fmpy's ctypes
functions with preallocated buffers; other components go through
:class:`~kneecosim.orchestration.master.fmi.Slave`.
"""

from __future__ import annotations

import ctypes
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from kneecosim.orchestration.guard import crash_guard
from kneecosim.orchestration.master.fmi import FMI2_TRUE, as_view
from kneecosim.orchestration.master.loading import Component
from kneecosim.orchestration.master.outcome import RunFailure

ALGORITHMS = ("gauss-seidel", "jacobi")


def read_outputs(comp: Component, sim_time: float) -> None:
    """Read every used output of ``comp``; a non-finite Real output stops the run."""
    ports = comp.ports
    buf = ports.outputs
    if buf is not None:
        comp.slave.get_reals(buf)
        total = sum(buf.view)
        if total != total or total in (math.inf, -math.inf):  # cheap: one sum per call
            non_finite(comp, sim_time)
    if ports.output_groups:
        ports.read_groups(comp.slave)


def non_finite(comp: Component, sim_time: float) -> None:
    """Raise the RunFailure naming ``comp``'s non-finite Real outputs (if any: a finite sum can
    overflow, then nothing is wrong)."""
    buf = comp.ports.outputs
    names = comp.ports.output_names
    bad = [f"{n} = {v}" for n, v in zip(names, buf.values) if not math.isfinite(v)]  # type: ignore[union-attr]
    if bad:
        reason = f"non-finite output {', '.join(bad)}"
        logged = comp.slave.fault_message()
        if logged:
            reason += f" (FMU log: {logged})"
        raise RunFailure(comp.name, sim_time, reason, "non-finite")


def write_inputs(comp: Component) -> None:
    """Copy the current source values into ``comp``'s inputs and set them."""
    ports = comp.ports
    buf = ports.inputs
    if buf is not None:
        values = buf.values
        for i, (source, j) in enumerate(ports.input_sources):
            values[i] = source[j]
        comp.slave.set_reals(buf)
    if ports.input_groups:
        ports.write_groups(comp.slave)


class StepTiming:
    """What every step closure shares: the watchdog cell, wall time per instance, the timeout,
    and the crash guard's cell (time and index of the instance being stepped)."""

    def __init__(self, watch: list, names: list[str], timeout: float | None) -> None:
        self.watch = watch  # [perf_counter at doStep start or 0.0, instance being stepped]
        self.spent = {name: 0.0 for name in names}
        self.timeout = timeout
        self.index = {name: float(i) for i, name in enumerate(names)}
        # read now (a supervised child shares a new cell); a memoryview stores faster than ctypes
        self.where = as_view(crash_guard.STEP_CELL)


def _overran(name: str, t: float, dw: float, timeout: float) -> RunFailure:
    return RunFailure(
        name,
        t,
        f"doStep took {dw:.3g} s (wall clock), over simulation.step_timeout = {timeout:.3g} s",
        "timeout",
    )


def step_closure(
    comp: Component, base: float, timing: StepTiming, exchange: bool
) -> Callable[[float], None]:
    """``step(t)``: one step of ``comp`` from grid time ``t``; with ``exchange`` it sets the
    inputs before and reads the outputs after (Gauss-Seidel), else only steps (Jacobi)."""
    slave, ports, name = comp.slave, comp.ports, comp.name
    h = comp.multiple * base
    watch, spent, timeout, perf = timing.watch, timing.spent, timing.timeout, time.perf_counter
    where, index, in_master = timing.where, timing.index.get(name, -1.0), crash_guard.IN_MASTER
    fast = slave.raw_fmi2()
    if fast is None:

        def generic(t: float) -> None:
            watch[1] = name
            where[0] = t
            where[1] = index
            if exchange:
                write_inputs(comp)
            w0 = watch[0] = perf()
            slave.do_step(t, h)
            dw = perf() - w0
            watch[0] = 0.0
            spent[name] += dw
            if timeout is not None and dw > timeout:
                raise _overran(name, t, dw, timeout)
            if exchange:
                read_outputs(comp, t + h)
            where[1] = in_master

        return generic

    handle, set_real, get_real, do_step, check = fast
    sources = [(as_view(source), j) for source, j in ports.input_sources]  # same memory
    ins = None if ports.inputs is None or not exchange else ports.inputs
    outs = None if ports.outputs is None or not exchange else ports.outputs
    in_vrs, in_n, in_values = (
        (ins.vrs, ins.count, ins.values) if ins is not None else (None, 0, None)
    )
    in_view = ins.view if ins is not None else None
    out_vrs, out_n, out_values = (
        (outs.vrs, outs.count, outs.values) if outs is not None else (None, 0, None)
    )
    step_h, true, double = ctypes.c_double(h), FMI2_TRUE, ctypes.c_double
    out_view = outs.view if outs is not None else None
    step_failed = slave.step_failed
    in_groups = ports.input_groups if exchange else None
    out_groups = ports.output_groups if exchange else None

    def fmi2(t: float) -> None:
        watch[1] = name
        where[0] = t
        where[1] = index
        if in_groups:
            ports.write_groups(slave)
        if in_values is not None:
            for i, (source, j) in enumerate(sources):
                in_view[i] = source[j]
            status = set_real(handle, in_vrs, in_n, in_values)
            if status > 1:
                check("fmi2SetReal", status)
        w0 = watch[0] = perf()
        status = do_step(handle, double(t), step_h, true)
        if status > 1:
            step_failed(status, t)
        dw = perf() - w0
        watch[0] = 0.0
        spent[name] += dw
        if timeout is not None and dw > timeout:
            raise _overran(name, t, dw, timeout)
        if out_values is not None:
            status = get_real(handle, out_vrs, out_n, out_values)
            if status > 1:
                check("fmi2GetReal", status)
            total = sum(out_view)
            if total - total != 0.0:  # NaN or inf somewhere (one sum per call)
                non_finite(comp, t + h)
        if out_groups:
            ports.read_groups(slave)
        where[1] = in_master

    return fmi2


class Algorithm(ABC):
    """Moves the components through one base step; the :class:`System` calls it."""

    name: str = ""

    def setup(self, order: list[Component], base: float, timing: StepTiming) -> None:
        """Bind the components (in stepping order), the base step and the shared timing."""
        self.order, self.base, self.timing = order, base, timing

    def initialise(self, start_time: float) -> None:
        """Pass the initial outputs through the connections: in stepping order, twice, so
        that chains of direct feedthrough settle before the first step."""
        watch = self.timing.watch
        for _ in range(2):
            for comp in self.order:
                watch[1] = comp.name
                write_inputs(comp)
                read_outputs(comp, start_time)

    @abstractmethod
    def step(self, k: int, t: float) -> None:
        """Advance every component due at grid point ``k`` (time ``t``) by its step."""


_COMPILED: dict[str, Any] = {}


def compiled_step(
    order: list[Component], base: float, timing: StepTiming
) -> Callable[[int, float], None] | None:
    """One Gauss-Seidel base step of every component, as one function compiled for this
    system, or None unless every component has the FMI 2 fast path.

    It makes the same FMI calls as the :func:`step_closure` of each component, in the same
    order, with the same checks, timing and watchdog cells; only the Python around them is
    unrolled (no call per component, the time argument converted once per base step, inputs
    copied by one statement each). Only names of the namespace and integers enter the source.
    """
    fast = [c.slave.raw_fmi2() for c in order]
    if any(f is None for f in fast):
        return None
    ns: dict[str, Any] = {
        "double": ctypes.c_double,
        "true": FMI2_TRUE,
        "perf": time.perf_counter,
        "watch": timing.watch,
        "where": timing.where,
        "spent": timing.spent,
        "timeout": timing.timeout,
        "overran": _overran,
        "non_finite": non_finite,
        "in_master": crash_guard.IN_MASTER,
    }
    lines = ["def step(k, t):", "    ct = double(t)", "    where[0] = t"]
    for i, (comp, (handle, set_real, get_real, do_step, check)) in enumerate(zip(order, fast)):
        ports, h = comp.ports, comp.multiple * base
        pad = "    "
        if comp.multiple > 1:
            lines.append(f"    if not k % {int(comp.multiple)}:")
            pad = "        "
        ns.update(
            {
                f"name{i}": comp.name,
                f"index{i}": timing.index.get(comp.name, -1.0),
                f"comp{i}": comp,
                f"slave{i}": comp.slave,
                f"ports{i}": ports,
                f"handle{i}": handle,
                f"set{i}": set_real,
                f"get{i}": get_real,
                f"do{i}": do_step,
                f"check{i}": check,
                f"failed{i}": comp.slave.step_failed,
                f"h{i}": h,
                f"ch{i}": ctypes.c_double(h),
            }
        )
        body = [f"watch[1] = name{i}", f"where[1] = index{i}"]
        if ports.input_groups:
            body.append(f"ports{i}.write_groups(slave{i})")
        ins = ports.inputs
        if ins is not None:
            ns.update({f"iv{i}": ins.view, f"ivrs{i}": ins.vrs, f"in{i}": ins.count})
            ns[f"ivals{i}"] = ins.values
            for j, (source, index) in enumerate(ports.input_sources):
                ns[f"src{i}_{j}"] = as_view(source)
                body.append(f"iv{i}[{j}] = src{i}_{j}[{int(index)}]")
            body += [
                f"status = set{i}(handle{i}, ivrs{i}, in{i}, ivals{i})",
                f"if status > 1: check{i}('fmi2SetReal', status)",
            ]
        body += [
            "w0 = watch[0] = perf()",
            f"status = do{i}(handle{i}, ct, ch{i}, true)",
            f"if status > 1: failed{i}(status, t)",
            "dw = perf() - w0",
            "watch[0] = 0.0",
            f"spent[name{i}] += dw",
        ]
        if timing.timeout is not None:
            body.append(f"if dw > timeout: raise overran(name{i}, t, dw, timeout)")
        outs = ports.outputs
        if outs is not None:
            ns.update({f"ov{i}": outs.view, f"ovrs{i}": outs.vrs, f"on{i}": outs.count})
            ns[f"ovals{i}"] = outs.values
            body += [
                f"status = get{i}(handle{i}, ovrs{i}, on{i}, ovals{i})",
                f"if status > 1: check{i}('fmi2GetReal', status)",
                f"total = sum(ov{i})",
                f"if total - total != 0.0: non_finite(comp{i}, t + h{i})",
            ]
        if ports.output_groups:
            body.append(f"ports{i}.read_groups(slave{i})")
        body.append("where[1] = in_master")
        lines += [pad + line for line in body]
    source = "\n".join(lines)
    code = _COMPILED.get(source)
    if code is None:  # the same plan shape gives the same source: compiled once per process
        code = _COMPILED[source] = compile(source, "<gauss-seidel step>", "exec")
    exec(code, ns)  # noqa: S102 - our own source, built from the lines above
    return ns["step"]


class GaussSeidel(Algorithm):
    """Sequential: each due component uses the outputs its sources produced this step."""

    name = "gauss-seidel"

    def setup(self, order: list[Component], base: float, timing: StepTiming) -> None:
        super().setup(order, base, timing)
        self._steps = [(c.multiple, step_closure(c, base, timing, True)) for c in order]
        self._every = [s for _, s in self._steps] if all(c.multiple == 1 for c in order) else None
        compiled = compiled_step(order, base, timing)
        if compiled is not None:
            self.step = compiled  # type: ignore[method-assign]

    def step(self, k: int, t: float) -> None:
        every = self._every
        if every is not None:
            for step in every:
                step(t)
            return
        for m, step in self._steps:
            if not k % m:
                step(t)


class Jacobi(Algorithm):
    """Parallel in form: every due component reads the previous grid point's outputs."""

    name = "jacobi"

    def setup(self, order: list[Component], base: float, timing: StepTiming) -> None:
        super().setup(order, base, timing)
        self._steps = [(c, step_closure(c, base, timing, False)) for c in order]

    def step(self, k: int, t: float) -> None:
        watch, where, index = self.timing.watch, self.timing.where, self.timing.index
        due = [(c, s) for c, s in self._steps if not k % c.multiple]
        where[0] = t
        for comp, _ in due:
            watch[1] = comp.name
            where[1] = index[comp.name]
            write_inputs(comp)
        for _, step in due:
            step(t)
        end = t + self.base
        for comp, _ in self._steps:  # outputs pass on when a component's own step ends
            if not (k + 1) % comp.multiple:
                watch[1] = comp.name
                where[1] = index[comp.name]
                read_outputs(comp, end)
        where[1] = crash_guard.IN_MASTER


def make_algorithm(name: str) -> Algorithm:
    """The algorithm a scenario names ("gauss-seidel" or "jacobi")."""
    return {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}[name]()
