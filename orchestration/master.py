"""The fixed-step co-simulation master: load, check, initialise and step FMI co-simulation FMUs.

Algorithm (FMI 2.0 / 3.0 co-simulation):
1. load each FMU once, instantiate one slave per component, apply start values;
2. initialise: enter initialisation mode, exit it, then propagate outputs through the connections
   (in stepping order, twice, so that chains of direct feedthrough settle) before the first step;
3. step on a base grid ``h``: a component with step ``m*h`` steps at every m-th grid point. In
   Gauss–Seidel order each due component reads the newest outputs of its sources before its own
   step; with Jacobi all due components read the outputs of the previous grid point, and a
   component's outputs are passed on when its own (multi-rate) step ends, as in libcosim.
Scheduled events set variables at given times. Rows (time, then one column per recorded
variable) go to a :class:`~kneecosim.orchestration.recorder.Recorder` as the run goes.
"""

from __future__ import annotations

import math
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneecosim.orchestration.fmi import (
    STATUS_NAMES,
    FmiError,
    FmuFile,
    RealBuffer,
    Slave,
    Variable,
)
from kneecosim.orchestration.graph import stepping_order
from kneecosim.orchestration.scenario import Scenario, ScenarioError


class RunFailure(RuntimeError):
    """The run stopped at a step; carries where and when."""

    def __init__(self, instance: str, sim_time: float, reason: str, kind: str = "error") -> None:
        self.instance, self.sim_time, self.reason, self.kind = instance, sim_time, reason, kind
        super().__init__(f"instance '{instance}' at t={sim_time:.6g} s: {reason}")


@dataclass
class RunResult:
    status: str  # "ok" | "failed" | "interrupted"
    message: str
    end_time: float
    wall_time: float
    steps: int
    failed_instance: str | None = None
    failed_time: float | None = None
    step_wall_time: dict[str, float] = field(default_factory=dict)
    #: what stopped it: discard | error | fatal | non-finite | timeout | exception | interrupted
    fault: str | None = None
    fmu_log: list[str] = field(default_factory=list)  # the failed instance's last messages
    traceback: str | None = None  # only for an unexpected exception (a bug)


@dataclass
class _Component:
    name: str
    fmu: FmuFile
    slave: Slave
    multiple: int
    inputs: RealBuffer | None = None  # connected real inputs
    input_sources: list[tuple[_Component, int]] = field(default_factory=list)
    outputs: RealBuffer | None = None  # real outputs used by connections or recording
    output_index: dict[str, int] = field(default_factory=dict)
    output_names: list[str] = field(default_factory=list)


FmuResolver = Callable[[str], Path]


def _step_plan(comp: _Component, base: float) -> tuple:
    """What one step of ``comp`` needs, bound once: (comp, name, handle, set_real, do_step,
    get_real, check, input sources, input call args, output call args, step), the calls taking
    FMI 2.0's C signature and returning its status. FMI 2.0 slaves get the ctypes functions
    themselves; other slaves get small functions of that shape around :class:`Slave`."""
    slave, inputs, outputs = comp.slave, comp.inputs, comp.outputs
    sources = [(src.outputs.values, idx) for src, idx in comp.input_sources]  # type: ignore[union-attr]
    fast = slave.raw_fmi2()
    if fast is not None:
        handle, set_real, get_real, do_step, check = fast
    else:
        handle, check = None, slave._check

        def set_real(_handle, _vrs, _n, _values) -> int:
            slave.set_reals(inputs)  # type: ignore[arg-type]
            return 0

        def get_real(_handle, _vrs, _n, _values) -> int:
            slave.get_reals(outputs)  # type: ignore[arg-type]
            return 0

        def do_step(_handle, t: float, h: float, _flag: int) -> int:
            slave.do_step(t, h)
            return 0

    ins = None if inputs is None else (inputs.vrs, inputs.n, inputs.values)
    outs = None if outputs is None else (outputs.vrs, outputs.n, outputs.values)
    return (
        comp,
        comp.name,
        handle,
        set_real,
        do_step,
        get_real,
        check,
        sources,
        ins,
        outs,
        comp.multiple * base,
    )


def _required(var: Variable) -> bool:
    """An input the FMU gives no usable default: no start value, or a NaN start value."""
    if var.start is None:
        return True
    if var.kind == "real":
        try:
            return not math.isfinite(float(var.start))
        except (TypeError, ValueError):
            return True
    return False


MAX_LOGGED = 20  # FMU messages kept in a failed run's summary


class StepTimeout(Exception):
    """Raised in the main thread by the watchdog when a step overruns simulation.step_timeout.

    An Exception, so a kneecosim FMU running Python code catches it and reports the step as
    failed (fmi2Discard) instead of letting pythonfmu turn it into fmi2Fatal.
    """


class _RunGuard:
    """Ctrl-C and step-timeout handling around one run (main thread only; else inactive).

    Ctrl-C only sets ``stop[0]``; the loop checks it once per step and ends the run cleanly (a
    second Ctrl-C raises KeyboardInterrupt at once, e.g. to break a step stuck in Python code).
    With a timeout, the loop writes the wall-clock start of each doStep and its instance into
    ``watch``; a watchdog thread polls it and, once a step overruns, sends SIGALRM to the main
    thread, whose handler raises :class:`StepTimeout` in whatever Python code runs there (the
    FMU's, or the master's). A step stuck in native code does not see that: after a grace
    period the watchdog calls ``on_hang``.
    """

    def __init__(self, timeout: float | None) -> None:
        self.timeout = timeout
        self.stop = [False]
        self.watch: list[Any] = [0.0, None]  # [perf_counter at doStep start or 0.0, instance]
        self.timed_out: tuple[str, float] | None = None  # (instance, overrun) once fired
        self._fired_for = 0.0
        self._previous: dict[int, Any] = {}
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, hang_result: Callable[[], RunResult], on_hang: Any) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        self._previous[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_sigint)
        if self.timeout is None or not hasattr(signal, "pthread_kill"):
            return
        self._previous[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._on_alarm)
        self._thread = threading.Thread(
            target=self._watch,
            args=(threading.main_thread().ident, hang_result, on_hang),
            name="kneecosim-step-watchdog",
            daemon=True,
        )
        self._thread.start()

    def close(self) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _on_sigint(self, signum: int, frame: Any) -> None:
        if self.stop[0]:
            raise KeyboardInterrupt
        self.stop[0] = True

    def _on_alarm(self, signum: int, frame: Any) -> None:
        started = self.watch[0]
        if started and started == self._fired_for:  # still the step that overran
            raise StepTimeout(f"doStep overran simulation.step_timeout = {self.timeout} s")

    def _watch(self, main_ident: int, hang_result: Callable[[], RunResult], on_hang: Any) -> None:
        timeout = float(self.timeout or 0.0)
        grace = max(1.0, timeout)
        poll = min(max(timeout / 4, 0.01), 0.25)
        while not self._done.wait(poll):
            started, instance = self.watch[0], self.watch[1]
            if not started:
                continue
            late = time.perf_counter() - started
            if late > timeout and self._fired_for != started:
                self._fired_for = started
                self.timed_out = (str(instance), late)
                signal.pthread_kill(main_ident, signal.SIGALRM)
            elif late > timeout + grace and self._fired_for == started and on_hang is not None:
                on_hang(hang_result)
                return


class System:
    """A scenario's FMUs instantiated, checked and ready to run."""

    def __init__(self, scenario: Scenario, resolve_fmu: FmuResolver) -> None:
        self.scenario = scenario
        self._files: dict[Path, FmuFile] = {}
        self.components: dict[str, _Component] = {}
        self._record: list[tuple[str, str]] = []
        try:
            self._load(resolve_fmu)
            self._check()
        except BaseException:
            self.free()
            raise

    # -- loading and checking ----------------------------------------------------------------
    def _load(self, resolve_fmu: FmuResolver) -> None:
        sc = self.scenario
        for comp in sc.components.values():
            try:
                path = sc.resolve_fmu(comp.fmu) or resolve_fmu(comp.fmu)
            except (ScenarioError, KeyError) as exc:
                text = exc.args[0] if exc.args else str(exc)
                raise ScenarioError(f"{sc.where}: component '{comp.name}': {text}") from None
            path = Path(path).resolve()
            if not path.is_file():
                raise ScenarioError(
                    f"{sc.where}: component '{comp.name}': FMU file {path} does not exist"
                )
            if path not in self._files:
                try:
                    self._files[path] = FmuFile(path)
                except Exception as exc:  # noqa: BLE001 - any unreadable FMU is a user error
                    raise ScenarioError(
                        f"{sc.where}: component '{comp.name}': cannot read FMU {path}: {exc}"
                    ) from None
            fmu = self._files[path]
            step = comp.step if comp.step is not None else sc.step
            multiple = max(1, round(step / sc.step))
            try:
                slave = Slave(fmu, comp.name)
            except Exception as exc:  # noqa: BLE001
                raise ScenarioError(
                    f"{sc.where}: component '{comp.name}': cannot instantiate {path.name}: {exc}"
                ) from None
            self.components[comp.name] = _Component(comp.name, fmu, slave, multiple)

    def variable(self, name: str, where: str) -> tuple[_Component, Variable]:
        instance, var_name = name.split(".", 1)
        comp = self.components.get(instance)
        if comp is None:
            raise ScenarioError(
                f"{self.scenario.where}: {where} '{name}': no component '{instance}' "
                f"(components: {', '.join(self.components)})"
            )
        var = comp.fmu.variables.get(var_name)
        if var is None:
            raise ScenarioError(
                f"{self.scenario.where}: {where} '{name}': FMU {comp.fmu.path.name} of instance "
                f"'{instance}' has no variable '{var_name}'"
            )
        return comp, var

    def _check_value(self, comp: _Component, var: Variable, value: Any, where: str) -> Any:
        full = f"{comp.name}.{var.name}"
        loc = f"{self.scenario.where}: {where} {full}"
        if var.kind == "real":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ScenarioError(f"{loc}: expected a number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ScenarioError(f"{loc}: value {value} is not finite")
            if var.min is not None and value < var.min:
                raise ScenarioError(f"{loc}: {value} is below the declared minimum {var.min}")
            if var.max is not None and value > var.max:
                raise ScenarioError(f"{loc}: {value} is above the declared maximum {var.max}")
        elif var.kind == "integer":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ScenarioError(f"{loc}: expected an integer, got {value!r}")
            if var.min is not None and value < var.min:
                raise ScenarioError(f"{loc}: {value} is below the declared minimum {var.min:g}")
            if var.max is not None and value > var.max:
                raise ScenarioError(f"{loc}: {value} is above the declared maximum {var.max:g}")
            if not -(2**31) <= value < 2**31:
                raise ScenarioError(f"{loc}: {value} does not fit a 32-bit FMI Integer")
        elif var.kind == "boolean":
            if not isinstance(value, bool):
                raise ScenarioError(f"{loc}: expected true or false, got {value!r}")
        elif var.kind == "string":
            if not isinstance(value, str):
                raise ScenarioError(f"{loc}: expected a string, got {value!r}")
        return value

    def _check(self) -> None:
        sc = self.scenario
        driven: dict[str, str] = {}
        for con in sc.connections:
            src_comp, src = self.variable(con.source, "connection source")
            dst_comp, dst = self.variable(con.target, "connection target")
            if src.causality != "output":
                raise ScenarioError(
                    f"{sc.where}: connection {con.source} -> {con.target}: {con.source} is "
                    f"{'an' if src.causality == 'input' else 'a'} {src.causality}, not an output"
                )
            if dst.causality != "input":
                raise ScenarioError(
                    f"{sc.where}: connection {con.source} -> {con.target}: {con.target} is "
                    f"{'an' if dst.causality == 'output' else 'a'} {dst.causality}, not an input"
                )
            if src.kind != dst.kind:
                raise ScenarioError(
                    f"{sc.where}: connection {con.source} -> {con.target}: type mismatch "
                    f"({src.kind} -> {dst.kind})"
                )
            if src.kind != "real":
                raise ScenarioError(
                    f"{sc.where}: connection {con.source} -> {con.target}: only Real "
                    "connections are supported"
                )
            if src.unit and dst.unit and src.unit != dst.unit:
                raise ScenarioError(
                    f"{sc.where}: connection {con.source} -> {con.target}: unit mismatch "
                    f"({src.unit} -> {dst.unit})"
                )
            if con.target in driven:
                raise ScenarioError(
                    f"{sc.where}: input {con.target} is driven twice "
                    f"(by {driven[con.target]} and {con.source})"
                )
            driven[con.target] = con.source
        for comp_spec in sc.components.values():
            comp = self.components[comp_spec.name]
            for var_name, value in comp_spec.parameters.items():
                source = comp_spec.sources.get(var_name)
                what = f"{source}: parameter" if source else "parameter"
                _, var = self.variable(f"{comp.name}.{var_name}", what)
                if var.causality not in ("parameter", "input"):
                    raise ScenarioError(
                        f"{sc.where}: {what} {comp.name}.{var_name} is "
                        f"{'an' if var.causality == 'output' else 'a'} {var.causality}; "
                        "only parameters and inputs take start values"
                    )
                if var.variability == "constant":
                    raise ScenarioError(f"{sc.where}: {what} {comp.name}.{var_name} is a constant")
                if f"{comp.name}.{var_name}" in driven:
                    raise ScenarioError(
                        f"{sc.where}: {what} {comp.name}.{var_name} is an input driven by "
                        f"{driven[comp.name + '.' + var_name]}; a start value would be overwritten"
                    )
                comp_spec.parameters[var_name] = self._check_value(comp, var, value, what)
        given = {f"{c.name}.{n}" for c in sc.components.values() for n in c.parameters}
        set_by_events = {key for ev in sc.events for key in ev.values}
        self.unconnected_inputs = [
            f"{c.name}.{v.name}"
            for c in self.components.values()
            for v in c.fmu.variables.values()
            if v.causality == "input"
            and _required(v)
            and f"{c.name}.{v.name}" not in given | set_by_events | set(driven)
        ]
        for ev in sc.events:
            for key, value in ev.values.items():
                comp, var = self.variable(key, f"event at t={ev.time}")
                if var.causality not in ("input", "parameter") or (
                    var.causality == "parameter" and var.variability != "tunable"
                ):
                    raise ScenarioError(
                        f"{sc.where}: event at t={ev.time}: {key} is not an input or tunable "
                        "parameter, so it cannot change during the run"
                    )
                if key in driven:
                    raise ScenarioError(
                        f"{sc.where}: event at t={ev.time}: {key} is driven by {driven[key]}; "
                        "an event cannot set a connected input"
                    )
                ev.values[key] = self._check_value(comp, var, value, f"event at t={ev.time}")
        names = sc.record
        if names is None:
            names = [
                f"{c.name}.{v.name}"
                for c in self.components.values()
                for v in c.fmu.variables.values()
                if v.causality == "output" and v.kind == "real"
            ]
        for name in names:
            comp, var = self.variable(name, "recorded variable")
            if var.kind != "real" and var.kind not in ("integer", "boolean"):
                raise ScenarioError(
                    f"{sc.where}: recorded variable {name} is a {var.kind}; record numbers only"
                )
            self._record.append((comp.name, var.name))
        self.order = stepping_order(sc, self.components, self._feedthrough)

    def _feedthrough(self, instance: str, output: str) -> list[str]:
        return self.components[instance].fmu.feedthrough(output)

    # -- running -----------------------------------------------------------------------------
    @property
    def files(self) -> list[FmuFile]:
        return list(self._files.values())

    @property
    def recorded_names(self) -> list[str]:
        return [f"{c}.{v}" for c, v in self._record]

    def _prepare_buffers(self) -> None:
        sc = self.scenario
        used: dict[str, list[str]] = {name: [] for name in self.components}
        for con in sc.connections:
            inst, var = con.source.split(".", 1)
            if var not in used[inst]:
                used[inst].append(var)
        for inst, var in self._record:
            v = self.components[inst].fmu.variables[var]
            if v.kind == "real" and var not in used[inst]:
                used[inst].append(var)
        for comp in self.components.values():
            names = used[comp.name]
            comp.output_names = names
            comp.output_index = {n: i for i, n in enumerate(names)}
            comp.outputs = RealBuffer([comp.fmu.variables[n].vr for n in names]) if names else None
        targets: dict[str, list[tuple[int, _Component, int]]] = {n: [] for n in self.components}
        for con in sc.connections:
            src_inst, src_var = con.source.split(".", 1)
            dst_inst, dst_var = con.target.split(".", 1)
            src = self.components[src_inst]
            vr = self.components[dst_inst].fmu.variables[dst_var].vr
            targets[dst_inst].append((vr, src, src.output_index[src_var]))
        for comp in self.components.values():
            links = targets[comp.name]
            if links:
                comp.inputs = RealBuffer([vr for vr, _, _ in links])
                comp.input_sources = [(src, idx) for _, src, idx in links]

    def _read_outputs(self, comp: _Component, sim_time: float) -> None:
        buf = comp.outputs
        if buf is None:
            return
        comp.slave.get_reals(buf)
        total = sum(buf.values)
        if total != total or total in (math.inf, -math.inf):  # cheap: one sum per call
            bad = [
                f"{n} = {v}" for n, v in zip(comp.output_names, buf.values) if not math.isfinite(v)
            ]
            if bad:  # (a finite sum can overflow: then nothing is wrong)
                raise RunFailure(
                    comp.name, sim_time, f"non-finite output {', '.join(bad)}", "non-finite"
                )

    @staticmethod
    def _write_inputs(comp: _Component) -> None:
        buf = comp.inputs
        if buf is None:
            return
        values = buf.values
        for i, (src, idx) in enumerate(comp.input_sources):
            values[i] = src.outputs.values[idx]  # type: ignore[union-attr]
        comp.slave.set_reals(buf)

    def _row_plan(self) -> tuple[list[tuple[Any, int]], bool]:
        """Where each recorded value is: (output buffer, index), or (None, (slave, variable))
        for a non-Real one read with its own call; and whether all are in buffers."""
        plan: list[tuple[Any, Any]] = []
        for inst, var in self._record:
            comp = self.components[inst]
            idx = comp.output_index.get(var)
            if idx is not None:
                plan.append((comp.outputs.values, idx))  # type: ignore[union-attr]
            else:
                plan.append((None, (comp.slave, comp.fmu.variables[var])))
        return plan, all(values is not None for values, _ in plan)

    def _row(self, t: float) -> list[float]:
        plan, buffered = self._plan
        if buffered:
            return [t, *[values[i] for values, i in plan]]
        return [t] + [
            values[i] if values is not None else float(i[0].get_value(i[1])) for values, i in plan
        ]

    def initialise(self) -> None:
        sc = self.scenario
        self._prepare_buffers()
        self._plan = self._row_plan()
        for spec in sc.components.values():
            comp = self.components[spec.name]
            for var_name, value in spec.parameters.items():
                comp.slave.set_value(comp.fmu.variables[var_name], value)
        for comp in self.components.values():
            comp.slave.setup(sc.start_time, sc.stop_time)
        for comp in self.components.values():
            comp.slave.exit_initialization()
        for _ in range(2):
            for comp in self.order:
                self._write_inputs(comp)
                self._read_outputs(comp, sc.start_time)

    def run(
        self,
        sink: Callable[[list[float]], None],
        progress: Callable[[float], None] | None = None,
        on_hang: Callable[[Callable[[], RunResult]], None] | None = None,
    ) -> RunResult:
        """Initialise and step to the stop time, passing each recorded row to ``sink``.

        Never raises for a fault of an FMU: a failed call (Discard, Error, Fatal), non-finite
        outputs, a step over ``simulation.step_timeout`` or Ctrl-C stop the run at that step and
        come back as the result's status. ``on_hang(make_result)`` is called from a watchdog thread
        when a step overruns the timeout and cannot be interrupted (stuck in native code); it
        must not return (the CLI writes what it has and exits).
        """
        sc = self.scenario
        wall0 = time.perf_counter()
        base = sc.step
        n_steps = max(1, round((sc.stop_time - sc.start_time) / base))
        record_every = max(1, round(sc.output_interval / base))
        step_wall = {name: 0.0 for name in self.components}
        events = list(sc.events)
        k = 0
        current = "initialisation"
        t = sc.start_time
        guard = _RunGuard(sc.step_timeout)
        watch = guard.watch
        stop = guard.stop
        try:
            guard.start(lambda: self._hang_result(guard, wall0, k, step_wall), on_hang)
            self.initialise()
            sink(self._row(sc.start_time))
            jacobi = sc.algorithm == "jacobi"
            order = self.order
            period = math.lcm(*(c.multiple for c in self.order))
            # per component, what its step needs, looked up once (the loop is the hot path)
            plan = {c.name: _step_plan(c, base) for c in self.order}
            schedule = [
                [plan[c.name] for c in self.order if j % c.multiple == 0] for j in range(period)
            ]
            perf = time.perf_counter
            timeout = sc.step_timeout
            progress_every = max(1, n_steps // 200)
            while k < n_steps:
                t = sc.start_time + k * base
                if stop[0]:
                    raise KeyboardInterrupt
                while events and events[0].time <= t + 1e-12:
                    current = "event"
                    self._apply_event(events.pop(0), t)
                due = schedule[k % period]
                if jacobi:
                    for comp, current, *_ in due:  # noqa: B007 - current names a failure
                        self._write_inputs(comp)
                for (
                    comp,
                    current,
                    handle,
                    set_real,
                    do_step,
                    get_real,
                    check,
                    sources,
                    ins,
                    outs,
                    h,
                ) in due:
                    if ins is not None and not jacobi:
                        values = ins[2]
                        for i, (source, j) in enumerate(sources):
                            values[i] = source[j]
                        status = set_real(handle, *ins)
                        if status > 1:
                            check("fmi2SetReal", status)
                    w0 = watch[0] = perf()
                    watch[1] = current
                    status = do_step(handle, t, h, 1)
                    if status > 1:
                        check("fmi2DoStep", status)
                    dw = perf() - w0
                    watch[0] = 0.0
                    step_wall[current] += dw
                    if timeout is not None and dw > timeout:
                        raise RunFailure(
                            current,
                            t,
                            f"doStep took {dw:.3g} s (wall clock), over simulation.step_timeout "
                            f"= {timeout:.3g} s",
                            "timeout",
                        )
                    if outs is not None and not jacobi:
                        status = get_real(handle, *outs)
                        if status > 1:
                            check("fmi2GetReal", status)
                        total = sum(outs[2])
                        if total - total != 0.0:  # NaN or inf somewhere (one sum per call)
                            self._read_outputs(comp, t + h)
                if jacobi:  # outputs pass on when a component's own step ends (as libcosim)
                    for comp in order:
                        if (k + 1) % comp.multiple == 0:
                            current = comp.name
                            self._read_outputs(comp, t + base)
                current = "master"
                k += 1
                if k % record_every == 0:
                    sink(self._row(sc.start_time + k * base))
                if progress is not None and k % progress_every == 0:
                    progress(sc.start_time + k * base)
        except BaseException as exc:  # noqa: B036 - every way out of the loop is reported
            watch[0] = 0.0  # first: from here on the watchdog's SIGALRM raises nothing
            if isinstance(exc, (SystemExit, GeneratorExit)):
                raise
            return self._failure(exc, guard, current, t, time.perf_counter() - wall0, k, step_wall)
        finally:
            watch[0] = 0.0
            guard.close()
        return RunResult(
            "ok",
            "completed",
            sc.start_time + k * base,
            time.perf_counter() - wall0,
            k,
            step_wall_time=step_wall,
        )

    def _failure(
        self,
        exc: BaseException,
        guard: _RunGuard,
        current: str,
        t: float,
        wall: float,
        k: int,
        step_wall: dict[str, float],
    ) -> RunResult:
        """The RunResult of a run stopped by ``exc`` at grid time ``t`` in ``current``."""
        instance, when = current, t
        if isinstance(exc, RunFailure):
            instance, when = exc.instance, exc.sim_time
        elif isinstance(exc, FmiError):
            instance = exc.instance
        comp = self.components.get(instance)
        log = comp.slave.messages[-MAX_LOGGED:] if comp is not None else []
        tb = None
        if guard.timed_out is not None and not isinstance(exc, RunFailure):
            # the watchdog interrupted the step (directly, or through the FMU as a failed call)
            instance, overrun = guard.timed_out
            kind = "timeout"
            reason = (
                f"doStep did not return within simulation.step_timeout = {guard.timeout:.3g} s "
                f"(interrupted after {overrun:.3g} s)"
            )
        elif guard.stop[0] or isinstance(exc, KeyboardInterrupt):
            inside = current if current in self.components else None  # a step was cut short
            return RunResult(
                "interrupted",
                f"interrupted by the user (Ctrl-C) at t={t:.6g} s"
                + (f", in a step of instance '{inside}'" if inside else ""),
                t,
                wall,
                k,
                inside,
                t,
                step_wall,
                fault="interrupted",
                fmu_log=log if inside else [],
            )
        elif isinstance(exc, RunFailure):
            kind, reason = exc.kind, exc.reason
            if comp is not None and exc.kind == "non-finite" and comp.slave.fault_message():
                reason += f" (FMU log: {comp.slave.fault_message()})"
        elif isinstance(exc, FmiError):
            kind = STATUS_NAMES.get(exc.status, str(exc.status)).lower()
            reason = f"{exc.call} returned {STATUS_NAMES.get(exc.status, exc.status)}"
            reason += f": {exc.detail}" if exc.detail else " (the FMU logged no message)"
        else:
            kind = "exception"
            reason = f"{type(exc).__name__}: {exc}"
            tb = "".join(traceback.format_exception(exc))
        message = " ".join(f"instance '{instance}' at t={when:.6g} s: {reason}".split())
        return RunResult(
            "failed",
            message,
            when,
            wall,
            k,
            instance,
            when,
            step_wall,
            fault=kind,
            fmu_log=log,
            traceback=tb,
        )

    def _hang_result(
        self, guard: _RunGuard, wall0: float, k: int, step_wall: dict[str, float]
    ) -> RunResult:
        instance = guard.watch[1] or "?"
        t = self.scenario.start_time + k * self.scenario.step
        overrun = time.perf_counter() - guard.watch[0] if guard.watch[0] else guard.timeout
        comp = self.components.get(instance)
        return RunResult(
            "failed",
            f"instance '{instance}' at t={t:.6g} s: doStep has not returned after {overrun:.3g} s "
            f"(simulation.step_timeout = {guard.timeout:.3g} s) and cannot be interrupted; "
            "the run was abandoned",
            t,
            time.perf_counter() - wall0,
            k,
            instance,
            t,
            dict(step_wall),
            fault="timeout",
            fmu_log=comp.slave.messages[-MAX_LOGGED:] if comp is not None else [],
        )

    def _apply_event(self, event: Any, t: float) -> None:
        for key, value in event.values.items():
            comp, var = self.variable(key, "event")
            comp.slave.set_value(var, value)

    def free(self) -> None:
        for comp in self.components.values():
            comp.slave.free()
        for fmu in self._files.values():
            fmu.cleanup()
