"""The :class:`System`: a scenario's components wired to an algorithm, observers and manipulators.

It only wires: loading is :mod:`~kneecosim.orchestration.master.loading`, checking
:mod:`~kneecosim.orchestration.master.wiring`, stepping
:mod:`~kneecosim.orchestration.master.algorithm`,
recording and progress :mod:`~kneecosim.orchestration.master.observers`, events
:mod:`~kneecosim.orchestration.master.manipulators`, Ctrl-C and the watchdog
:mod:`~kneecosim.orchestration.guard.watchdog`, the outcome
:mod:`~kneecosim.orchestration.master.outcome`.
For systems of native FMUs the steps are taken by the compiled stepping kernel
(:mod:`~kneecosim.orchestration.master.step_kernel`), the same loop in C; the Python loop
(:meth:`System._advance`) stays the reference.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kneecosim.orchestration.guard.crash_guard import IN_EVENT
from kneecosim.orchestration.guard.watchdog import RunGuard
from kneecosim.orchestration.master.algorithm import (
    Algorithm,
    StepTiming,
    make_algorithm,
    read_outputs,
)
from kneecosim.orchestration.master.fmi import FmuFile, TerminationRequest, as_view
from kneecosim.orchestration.master.instances import release
from kneecosim.orchestration.master.loading import Component, FmuResolver, load_components
from kneecosim.orchestration.master.manipulators import (
    Manipulator,
    ScheduledEvents,
    apply_due,
    first_change,
)
from kneecosim.orchestration.master.observers import Observer, Progress, Sampler
from kneecosim.orchestration.master.outcome import MAX_LOGGED, RunResult, failure_result
from kneecosim.orchestration.master.pacing import Pacer, Realtime
from kneecosim.orchestration.master.ports import build_ports, exact_in_float, link_inputs
from kneecosim.orchestration.master.step_kernel import choose as choose_kernel
from kneecosim.orchestration.master.wiring import Wiring, check_wiring
from kneecosim.orchestration.scenario.schema import Scenario


class System:
    """A scenario's FMUs instantiated, checked and ready to run (the scenario is not changed)."""

    def __init__(
        self,
        scenario: Scenario,
        resolve_fmu: FmuResolver,
        manipulators: list[Manipulator] | None = None,
        stepping: str = "auto",
        realtime: Realtime | None = None,
    ) -> None:
        self.scenario = scenario
        #: pacing to the wall clock (None or factor 0: as fast as it goes)
        self.realtime = realtime if realtime is not None and realtime.paced else None
        #: the paced run's figures (``summary.json``'s ``realtime``), once run
        self.realtime_summary: dict[str, Any] | None = None
        #: the paced run's pacer (each base step's lateness), once run
        self.pacer: Pacer | None = None
        #: "auto" (the compiled kernel when it can, else the Python loop), "python", "compiled"
        self.stepping_mode = stepping
        #: the loop the run used and why not the kernel: {"loop": ..., "reason": ...}
        self.stepping: dict[str, Any] = {"loop": "python", "reason": "not run yet"}
        #: where the compiled stepping kernel is built: the resolver's build folder when it
        #: names one (``--build-dir``), else the default build folder
        self.kernel_dir: Path | None = getattr(resolve_fmu, "build_dir", None)
        self._files: dict[Path, FmuFile] = {}
        self.components: dict[str, Component] = {}
        self.extra_manipulators = list(manipulators or [])
        try:
            self.components = load_components(scenario, resolve_fmu, self._files)
            self.wiring: Wiring = check_wiring(scenario, self.components)
        except BaseException:
            self.free()
            raise
        self.order = [self.components[name] for name in self.wiring.order]
        self._k = 0
        self._initialised = False

    # -- what the system is ------------------------------------------------------------------
    @property
    def files(self) -> list[FmuFile]:
        return list(self._files.values())

    @property
    def recorded_names(self) -> list[str]:
        return [f"{c}.{v}" for c, v in self.wiring.record]

    @property
    def unconnected_inputs(self) -> list[str]:
        return list(self.wiring.unconnected_inputs)

    def set_variable(self, instance: str, variable: str, value: Any) -> None:
        """Set one variable now (events, overrides)."""
        comp = self.components[instance]
        comp.slave.set_value(comp.fmu.variables[variable], value)

    # -- wiring ------------------------------------------------------------------------------
    def _prepare_ports(self) -> None:
        used: dict[str, list[str]] = {name: [] for name in self.components}
        for link in self.wiring.links:
            if link.source_var not in used[link.source]:
                used[link.source].append(link.source_var)
        for inst, element in self.wiring.record:
            name = element.split("[", 1)[0]
            if name not in used[inst]:
                used[inst].append(name)
        for comp in self.components.values():
            comp.ports = build_ports(comp.slave, comp.fmu.variables, used[comp.name])
        targets: dict[str, list] = {name: [] for name in self.components}
        for link in self.wiring.links:
            source = self.components[link.source].ports.where[link.source_var]
            target_var = self.components[link.target].fmu.variables[link.target_var]
            targets[link.target].append((target_var, source))
        for comp in self.components.values():
            link_inputs(comp.ports, targets[comp.name])

    def _row_function(self) -> Callable[[float], list[Any]]:
        """``row(t)``: time, then each recorded value (numbers a float holds exactly as
        floats, as always; 64-bit integers as ints, strings as strings)."""
        plan = []
        for inst, element in self.wiring.record:
            comp = self.components[inst]
            values, index = comp.ports.where[element]
            var = comp.fmu.variables[element.split("[", 1)[0]]
            as_float = values is not None and exact_in_float(var) and var.kind != "real"
            plan.append((values, index, as_float))
        # one expression per column, compiled once: the row is built without a loop (a row per
        # base step is on the hot path). Only buffer numbers and indices go into the source.
        buffers: dict[int, Any] = {}
        cells = []
        for values, index, as_float in plan:
            name = f"b{buffers.setdefault(id(values), len(buffers))}"
            cells.append(f"float({name}[{int(index)}])" if as_float else f"{name}[{int(index)}]")
        namespace: dict[str, Any] = {"float": float}
        for values, _, _ in plan:
            namespace[f"b{buffers[id(values)]}"] = as_view(values)  # faster to read
        return eval(f"lambda t: [t, {', '.join(cells)}]", namespace)  # noqa: S307

    def initialise(self, algorithm: Algorithm | None = None, timing: StepTiming | None = None):
        """Wire the ports, apply start values, initialise every FMU and pass the initial outputs
        on; returns the algorithm, set up."""
        sc = self.scenario
        self._prepare_ports()
        self._row = self._row_function()
        for inst, var_name, value in self.wiring.start_values:
            self.set_variable(inst, var_name, value)
        for comp in self.components.values():
            comp.slave.setup(sc.start_time, sc.stop_time)
        for comp in self.components.values():
            comp.slave.exit_initialization()
        if algorithm is None:
            algorithm = make_algorithm(sc.algorithm)
        if timing is None:
            timing = StepTiming([0.0, None], list(self.components), sc.step_timeout)
        algorithm.setup(self.order, sc.step, timing)
        algorithm.initialise(sc.start_time)
        self._initialised = True
        return algorithm

    # -- running -----------------------------------------------------------------------------
    def run(
        self,
        sink: Callable[[list[Any]], None],
        progress: Callable[[float], None] | None = None,
        on_hang: Callable[[Callable[[], RunResult]], None] | None = None,
    ) -> RunResult:
        """Initialise and step to the stop time, passing each recorded row to ``sink``.

        Never raises for a fault of an FMU: a failed call (Discard, Error, Fatal), non-finite
        outputs, a step over ``simulation.step_timeout`` or Ctrl-C stop the run at that step and
        come back as the result's status; an FMU's request to terminate ends it normally
        (status "terminated"). ``on_hang(make_result)`` is called from a watchdog thread when a
        step overruns the timeout and cannot be interrupted (stuck in native code); it must not
        return (the CLI writes what it has and exits).
        """
        sc = self.scenario
        wall0 = time.perf_counter()
        n_steps = max(1, round((sc.stop_time - sc.start_time) / sc.step))
        guard = RunGuard(sc.step_timeout)
        timing = StepTiming(guard.watch, list(self.components), sc.step_timeout)
        sampler = Sampler(lambda t: self._row(t), [sink], round(sc.output_interval / sc.step))
        observers: list[Observer] = [sampler]
        if progress is not None:
            observers.append(Progress(progress, n_steps))
        manipulators = [ScheduledEvents(self.wiring.events, self.set_variable)]
        manipulators += self.extra_manipulators
        self._k = 0
        guard.watch[1] = "initialisation"
        terminated = None
        pacer = None
        try:
            guard.start(lambda: self._hang_result(guard, wall0, timing.spent), on_hang)
            algorithm = self.initialise(timing=timing)
            guard.watch[1] = "master"
            sampler.row = self._row  # built by initialise; called directly (the hot path)
            sampler.started(sc.start_time)
            kernel = choose_kernel(self, self.stepping_mode, timing.index)
            if self.realtime is not None:
                multiples = {c.name: c.multiple for c in self.order}
                pacer = self.pacer = Pacer(self.realtime, sc.step, multiples)
                pacer.begin(self._k, timing.spent)
            if kernel is None:
                terminated = self._advance(
                    algorithm, observers, manipulators, n_steps, guard, pacer
                )
            else:
                terminated = kernel.advance(
                    sampler, observers[1:], manipulators, n_steps, guard, timing.spent, pacer
                )
            if terminated is not None:
                read_outputs(self.components[terminated.instance], terminated.sim_time)
                sampler.final(terminated.sim_time)
        except BaseException as exc:  # noqa: B036 - fault boundary: every way out is reported
            guard.watch[0] = 0.0  # first: from here on the watchdog's SIGALRM raises nothing
            if isinstance(exc, (SystemExit, GeneratorExit)):
                raise
            t = sc.start_time + self._k * sc.step
            logs = {name: c.slave.messages for name, c in self.components.items()}
            current = str(guard.watch[1])
            wall = time.perf_counter() - wall0
            return failure_result(exc, guard, current, t, wall, self._k, timing.spent, logs)
        finally:
            guard.watch[0] = 0.0
            guard.close()
            if pacer is not None:
                pacer.end(self._k, timing.spent)
                self.realtime_summary = pacer.summary()
        wall = time.perf_counter() - wall0
        if terminated is not None:
            return RunResult(
                "terminated",
                str(terminated),
                terminated.sim_time,
                wall,
                self._k,
                step_wall_time=timing.spent,
                terminated_by=terminated.instance,
            )
        end = sc.start_time + self._k * sc.step
        return RunResult("ok", "completed", end, wall, self._k, step_wall_time=timing.spent)

    def _advance(
        self,
        algorithm: Algorithm,
        observers: list[Observer],
        manipulators: list[Manipulator],
        n_steps: int,
        guard: RunGuard,
        pacer: Pacer | None = None,
    ) -> TerminationRequest | None:
        """The stepping loop (the hot path); the request of an FMU that ended the run, if any.
        With a ``pacer`` each base step waits for its release on the wall clock first."""
        start, base = self.scenario.start_time, self.scenario.step
        step, watch, stop = algorithm.step, guard.watch, guard.stop
        where, spent = algorithm.timing.where, algorithm.timing.spent
        calls = [(o.every, o.stepped) for o in observers]
        next_change = first_change(manipulators)
        k = self._k
        while k < n_steps:
            t = start + k * base
            if stop[0]:
                raise KeyboardInterrupt
            if t >= next_change:
                watch[1] = "event"
                where[0], where[1] = t, IN_EVENT
                next_change = apply_due(manipulators, t)
            if pacer is not None:
                pacer.wait(k, spent)
            try:
                step(k, t)
            except TerminationRequest as request:
                watch[0] = 0.0
                return request
            watch[1] = "master"
            k += 1
            self._k = k
            now = start + k * base
            for every, stepped in calls:
                if not k % every:
                    stepped(k, now)
        return None

    def _hang_result(self, guard: RunGuard, wall0: float, step_wall: dict[str, float]):
        instance = guard.watch[1] or "?"
        t = self.scenario.start_time + self._k * self.scenario.step
        overrun = time.perf_counter() - guard.watch[0] if guard.watch[0] else guard.timeout
        comp = self.components.get(instance)
        return RunResult(
            "failed",
            f"instance '{instance}' at t={t:.6g} s: doStep has not returned after {overrun:.3g} s "
            f"(simulation.step_timeout = {guard.timeout:.3g} s) and cannot be interrupted; "
            "the run was abandoned",
            t,
            time.perf_counter() - wall0,
            self._k,
            instance,
            t,
            dict(step_wall),
            fault="timeout",
            fmu_log=comp.slave.messages[-MAX_LOGGED:] if comp is not None else [],
        )

    def free(self) -> None:
        """Terminate and free every instance and remove the extracted FMUs."""
        from kneecosim.orchestration.guard import crash_guard

        ran = getattr(self, "_initialised", False)
        for index, comp in enumerate(self.components.values()):
            # freed (or reset for reuse); a crash in terminate or free names the instance
            release(comp.slave, ran, lambda call, i=index: crash_guard.in_fmi_call(call, i))
        crash_guard.STEP_CELL[1] = crash_guard.IN_MASTER
        for fmu in self._files.values():
            fmu.cleanup()
