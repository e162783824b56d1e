"""The compiled stepping kernel: the master's stepping loop in C, for systems of native FMUs.

With native (C) FMUs the Python loop of :meth:`System._advance` becomes the floor of a run's
time (about 1 us per FMI call through ctypes). ``native/step_kernel.c`` is the same loop over the
same step plan: the Python master still loads, wires, starts and initialises every FMU
(:meth:`System.initialise`), then hands the kernel each FMU's own FMI function pointers and
instance handle, its multiple of the base step, its value-reference tables and the addresses of
the master's own value buffers (the memory the Python loop reads and writes: a connection is a
pointer to its source's output buffer, a recorded column a pointer into one). The kernel steps
one segment of the base grid per call and returns the rows it recorded; the Python side applies
events and overrides (the manipulators), reports progress, checks Ctrl-C between segments and
turns a fault the kernel stopped at into the exception the Python loop raises (same call, same
status, same message), so the run's outcome, exit status and rows are those of the Python loop.

The kernel runs when :func:`kernel_problem` finds nothing it cannot do (every FMU native FMI 2.0
or 3.0 co-simulation, or a Python FMU run by kneecosim's own loader, which takes the GIL itself in
every FMI call; only Real / Float64 values exchanged and recorded, no step timeout) and a C
compiler is there; otherwise the Python loop runs and the reason is logged (and given in the
run's summary). ``stepping="python"`` forces the Python loop, the reference. With Python FMUs in
the plan the kernel is called through ``ctypes.PyDLL`` (GIL held), so that each of their FMI
calls takes the GIL at no cost.

Rows streamed to a file (results.csv) come back after each recorded row, so that the file
holds every row recorded before whatever ends the process (a native FMU crashing it included),
as with the Python loop; rows only kept in memory come back by segments of at most
:data:`SEGMENT_STEPS` base steps.
"""

from __future__ import annotations

import ctypes
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kneecosim.orchestration.guard import crash_guard
from kneecosim.orchestration.master.algorithm import non_finite
from kneecosim.orchestration.master.fmi import TerminationRequest
from kneecosim.orchestration.master.kernel_build import (
    KC_DO_STEP,
    KC_DONE,
    KC_GET,
    KC_NON_FINITE,
    KC_SET,
    KC_TERMINATE,
    KernelComponent,
    KernelPlan,
    KernelUnavailable,
    kc_run_holding_gil,
    kernel_library,
)
from kneecosim.orchestration.master.manipulators import apply_due, first_change

if TYPE_CHECKING:
    from kneecosim.orchestration.guard.watchdog import RunGuard
    from kneecosim.orchestration.master.loading import Component
    from kneecosim.orchestration.master.manipulators import Manipulator
    from kneecosim.orchestration.master.observers import Observer, Sampler
    from kneecosim.orchestration.master.pacing import Pacer
    from kneecosim.orchestration.master.system import System

LOG = logging.getLogger(__name__)

STEPPING = ("auto", "python", "compiled")
#: Most base steps one kernel call takes: Ctrl-C, rows to the results file, every ~1 ms.
SEGMENT_STEPS = 1000
#: Longest wall time of one paced kernel call, s (a slow-motion run still answers Ctrl-C).
PACED_SEGMENT_S = 0.1


# -- what the kernel can run ---------------------------------------------------------------------
def runs_python(comp: Component) -> bool:
    """The FMU runs Python code (pythonfmu, or kneecosim's own Python FMU loader)."""
    fmu = comp.fmu
    if (fmu.description.generationTool or "").startswith("PythonFMU"):
        return True
    return uses_kneecosim_loader(comp)


def uses_kneecosim_loader(comp: Component) -> bool:
    """The FMU is a Python FMU run by kneecosim's own loader (fmus/native/pyfmu_*.c): every
    FMI call takes the GIL itself (PyGILState_Ensure) and turns any Python exception into a
    status and a logged message, so a C loop may call it like any native FMU."""
    return Path(comp.fmu.unzip(), "resources", "kneecosim_loader.txt").is_file()


def kernel_problem(system: System) -> str | None:
    """Why the kernel cannot step ``system`` (initialised: its ports wired), or None."""
    if system.scenario.step_timeout is not None:
        return "simulation.step_timeout is set (the step watchdog needs the Python loop)"
    for comp in system.order:
        if runs_python(comp) and not uses_kneecosim_loader(comp):
            return f"instance '{comp.name}' is a Python FMU ({comp.fmu.path.name})"
        if comp.ports.typed:
            return f"instance '{comp.name}' exchanges or records values other than Real scalars"
        if not comp.fmi3 and comp.slave.raw_fmi2() is None:
            return f"instance '{comp.name}': no FMI 2.0 function pointers"
        for source, _ in comp.ports.input_sources:
            if not isinstance(source, ctypes.Array):
                return f"instance '{comp.name}' has an input driven by a non-Real output"
    return None


def _functions(comp: Component) -> tuple[int, int, int, int]:
    """(instance handle, set, get, doStep) addresses of ``comp``'s FMI functions."""
    slave = comp.slave
    address = ctypes.cast  # a ctypes function's address: cast it to a void pointer

    def of(fn: Any) -> int:
        return int(address(fn, ctypes.c_void_p).value)

    if comp.fmi3:
        inner = slave._slave  # fmpy's FMU3Slave: its ctypes functions, already loaded
        handle = inner.component
        fns = tuple(inner._functions[f"fmi3{n}"] for n in ("SetFloat64", "GetFloat64", "DoStep"))
    else:
        handle, set_real, get_real, do_step, _ = slave.raw_fmi2()
        fns = (set_real, get_real, do_step)
    value = handle.value if isinstance(handle, ctypes.c_void_p) else handle
    return int(value), *(of(fn) for fn in fns)


def _address(values: ctypes.Array, index: int = 0) -> int:
    return ctypes.addressof(values) + index * ctypes.sizeof(ctypes.c_double)


# -- running -------------------------------------------------------------------------------------
class StepKernel:
    """The kernel bound to one initialised system: its plan, built once, stepped by segments."""

    def __init__(self, system: System, index: dict[str, float], timed: bool = True) -> None:
        sc = system.scenario
        self.system, self.lib = system, kernel_library(system.kernel_dir)
        self.order = list(system.order)
        python = any(uses_kneecosim_loader(comp) for comp in self.order)
        self.run = kc_run_holding_gil(system.kernel_dir) if python else self.lib.kc_run
        self.every = max(1, round(sc.output_interval / sc.step))
        keep: list[Any] = []  # every ctypes object the plan points into stays alive here
        comps = (KernelComponent * len(self.order))()
        for c, comp in zip(comps, self.order):
            ports = comp.ports
            c.handle, c.set_real, c.get_real, c.do_step = _functions(comp)
            c.fmi3, c.multiple = int(comp.fmi3), comp.multiple
            c.h = comp.multiple * sc.step  # as algorithm.step_closure computes it
            c.index = index.get(comp.name, -1.0)
            if ports.inputs is not None:
                sources = (ctypes.c_void_p * ports.inputs.n)(
                    *(_address(src, j) for src, j in ports.input_sources)
                )
                keep.append(sources)
                c.n_in, c.in_vrs = ports.inputs.n, ctypes.addressof(ports.inputs.vrs)
                c.in_values, c.in_sources = _address(ports.inputs.values), ctypes.addressof(sources)
            if ports.outputs is not None:
                c.n_out, c.out_vrs = ports.outputs.n, ctypes.addressof(ports.outputs.vrs)
                c.out_values = _address(ports.outputs.values)
        recorded = []
        for inst, element in system.wiring.record:
            values, j = system.components[inst].ports.where[element]
            recorded.append(_address(values, j))
        rec = (ctypes.c_void_p * max(1, len(recorded)))(*recorded)
        self.capacity = SEGMENT_STEPS // self.every + 1
        self.rows = np.zeros((self.capacity, 1 + len(recorded)))
        plan = KernelPlan(
            n_comp=len(self.order),
            comps=ctypes.addressof(comps),
            jacobi=int(sc.algorithm == "jacobi"),
            start=sc.start_time,
            base=sc.step,
            every=self.every,
            n_rec=len(recorded),
            rec=ctypes.addressof(rec),
            rows=self.rows.ctypes.data,
            row_capacity=self.capacity,
            where=ctypes.addressof(crash_guard.STEP_CELL),
            in_master=crash_guard.IN_MASTER,
            timed=int(timed),
        )
        self.plan, self.comps, self._keep = plan, comps, [*keep, rec, comps]

    def advance(
        self,
        sampler: Sampler,
        observers: list[Observer],
        manipulators: list[Manipulator],
        n_steps: int,
        guard: RunGuard,
        spent: dict[str, float],
        pacer: Pacer | None = None,
    ) -> TerminationRequest | None:
        """:meth:`System._advance` with the steps taken in C; ``observers`` are those besides
        the ``sampler``, ``spent`` the wall time per instance (added to); with a ``pacer`` the
        kernel waits for each step's release (its figures go to the pacer)."""
        system, plan, run = self.system, self.plan, self.run
        late = self._pace(pacer)
        # paced, a segment lasts at most PACED_SEGMENT_S of wall time (Ctrl-C is checked between)
        paced_steps = max(1, int(PACED_SEGMENT_S * 1e9 / pacer.period_ns)) if pacer else n_steps
        start, base = system.scenario.start_time, system.scenario.step
        watch, stop, where = guard.watch, guard.stop, crash_guard.STEP_CELL
        calls = [(o.every, o.stepped) for o in observers]
        stops = [every for every, _ in calls]
        if any(getattr(sink, "streams", False) for sink in sampler.sinks):
            stops.append(self.every)  # each row in the file before the next step, as ever
        next_change = first_change(manipulators)
        k = system._k
        while k < n_steps:
            t = start + k * base
            if stop[0]:
                raise KeyboardInterrupt
            if t >= next_change:
                watch[1] = "event"
                where[0], where[1] = t, crash_guard.IN_EVENT
                next_change = apply_due(manipulators, t)
            end = min(n_steps, k + SEGMENT_STEPS, k + paced_steps)
            for every in stops:  # stop where another observer is due (or a streamed row)
                end = min(end, (k // every + 1) * every)
            plan.k = k
            status = run(ctypes.byref(plan), end, next_change)
            if plan.n_rows:
                sampler.add_rows(self.rows[: plan.n_rows])
            if pacer is not None:
                overruns = {comp.name: c.overruns for comp, c in zip(self.order, self.comps)}
                pacer.add_segment(late[: plan.n_late], plan.misses, overruns)
                plan.misses = 0
                for c in self.comps:
                    c.overruns = 0
            for comp, c in zip(self.order, self.comps):
                spent[comp.name] += c.spent
                c.spent = 0.0
            system._k = plan.k
            if status != KC_DONE:
                return self._fault(watch)
            k = plan.k
            watch[1] = "master"
            now = start + k * base
            for every, stepped in calls:
                if not k % every:
                    stepped(k, now)
        return None

    def _pace(self, pacer: Pacer | None) -> np.ndarray | None:
        """Hand the kernel the pacer's clock (or leave it unpaced); the lateness buffer."""
        plan = self.plan
        if pacer is None:
            plan.period_ns = 0
            return None
        late = np.zeros(SEGMENT_STEPS)
        self._keep.append(late)
        plan.period_ns, plan.t0_ns, plan.k0 = pacer.period_ns, pacer.t0, pacer.k0
        plan.late_us, plan.misses = late.ctypes.data, 0
        return late

    def _fault(self, watch: list) -> TerminationRequest:
        """Raise what the Python loop raises for the fault the kernel stopped at (or return
        the termination request it ends with)."""
        plan = self.plan
        comp = self.order[plan.fail_comp]
        slave, call, status = comp.slave, plan.fail_call, int(plan.fail_status)
        sc = self.system.scenario
        t = sc.start_time + plan.k * sc.step
        watch[1] = comp.name
        fmi3 = comp.fmi3
        try:
            if call == KC_SET:
                slave._check("setFloat64" if fmi3 else "fmi2SetReal", status)
            elif call == KC_DO_STEP:
                if fmi3:
                    slave._check("fmi3DoStep", status)
                slave.step_failed(status, t)
            elif call == KC_TERMINATE:
                return TerminationRequest(comp.name, t + comp.multiple * sc.step)
            elif call == KC_GET:
                slave._check("getFloat64" if fmi3 else "fmi2GetReal", status)
            elif call == KC_NON_FINITE:
                jacobi = sc.algorithm == "jacobi"
                non_finite(comp, t + (sc.step if jacobi else comp.multiple * sc.step))
        except TerminationRequest as request:
            watch[0] = 0.0
            return request
        raise RuntimeError(f"step kernel: fault {call} of instance '{comp.name}' raised nothing")


def choose(system: System, stepping: str, index: dict[str, float]) -> StepKernel | None:
    """The kernel for ``system`` (initialised) under ``stepping`` ("auto", "python",
    "compiled"), or None for the Python loop; the choice and its reason go into
    ``system.stepping``."""
    if stepping not in STEPPING:
        raise ValueError(f"stepping must be one of {', '.join(STEPPING)}, not {stepping!r}")
    if stepping == "python":
        system.stepping = {"loop": "python", "reason": "the Python loop was asked for"}
        return None
    problem = kernel_problem(system)
    kernel = None
    if problem is None:
        try:
            kernel = StepKernel(system, index)
        except KernelUnavailable as exc:
            problem = str(exc)
    if kernel is None:
        if stepping == "compiled":
            raise KernelUnavailable(f"the compiled stepping kernel cannot run this: {problem}")
        system.stepping = {"loop": "python", "reason": problem}
        LOG.info("%s: Python stepping loop: %s", system.scenario.name, problem)
        return None
    system.stepping = {"loop": "compiled", "reason": None}
    return kernel
