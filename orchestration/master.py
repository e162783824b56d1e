"""The fixed-step co-simulation master: load, check, initialise and step FMI co-simulation FMUs.

Algorithm (FMI 2.0 / 3.0 co-simulation):
1. load each FMU once, instantiate one slave per component, apply start values;
2. initialise: enter initialisation mode, exit it, then propagate outputs through the connections
   (in stepping order, twice, so that chains of direct feedthrough settle) before the first step;
3. step on a base grid ``h``: a component with step ``m*h`` steps at every m-th grid point. In
   Gauss–Seidel order each due component reads the newest outputs of its sources before its own
   step; with Jacobi all due components read the outputs of the previous grid point.
Scheduled events set variables at given times. Rows (time, then one column per recorded
variable) go to a :class:`~kneecosim.orchestration.recorder.Recorder` as the run goes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneecosim.orchestration.fmi import FmiError, FmuFile, RealBuffer, Slave, Variable
from kneecosim.orchestration.graph import stepping_order
from kneecosim.orchestration.scenario import Scenario, ScenarioError


class RunFailure(RuntimeError):
    """The run stopped at a step; carries where and when."""

    def __init__(self, instance: str, sim_time: float, reason: str) -> None:
        self.instance, self.sim_time, self.reason = instance, sim_time, reason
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
            path = sc.resolve_fmu(comp.fmu) or resolve_fmu(comp.fmu)
            path = Path(path).resolve()
            if not path.exists():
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
        self.unconnected_inputs = [
            f"{c.name}.{v.name}"
            for c in self.components.values()
            for v in c.fmu.variables.values()
            if v.causality == "input" and f"{c.name}.{v.name}" not in driven and v.start is None
        ]
        for comp_spec in sc.components.values():
            comp = self.components[comp_spec.name]
            for var_name, value in comp_spec.parameters.items():
                _, var = self.variable(f"{comp.name}.{var_name}", "parameter")
                if var.causality not in ("parameter", "input"):
                    raise ScenarioError(
                        f"{sc.where}: parameter {comp.name}.{var_name} is "
                        f"{'an' if var.causality == 'output' else 'a'} {var.causality}; "
                        "only parameters and inputs take start values"
                    )
                if var.variability == "constant":
                    raise ScenarioError(
                        f"{sc.where}: parameter {comp.name}.{var_name} is a constant"
                    )
                comp_spec.parameters[var_name] = self._check_value(comp, var, value, "parameter")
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
        if total != total or total in (math.inf, -math.inf):
            bad = [n for n, v in zip(comp.output_names, buf.values) if not math.isfinite(v)]
            raise RunFailure(comp.name, sim_time, f"non-finite output {', '.join(bad)}")

    @staticmethod
    def _write_inputs(comp: _Component) -> None:
        buf = comp.inputs
        if buf is None:
            return
        values = buf.values
        for i, (src, idx) in enumerate(comp.input_sources):
            values[i] = src.outputs.values[idx]  # type: ignore[union-attr]
        comp.slave.set_reals(buf)

    def _row(self, t: float) -> list[float]:
        row = [t]
        for inst, var in self._record:
            comp = self.components[inst]
            idx = comp.output_index.get(var)
            if idx is not None:
                row.append(comp.outputs.values[idx])  # type: ignore[union-attr]
            else:
                row.append(float(comp.slave.get_value(comp.fmu.variables[var])))
        return row

    def initialise(self) -> None:
        sc = self.scenario
        self._prepare_buffers()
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
        self, sink: Callable[[list[float]], None], progress: Callable[[float], None] | None = None
    ) -> RunResult:
        """Initialise and step to the stop time, passing each recorded row to ``sink``."""
        sc = self.scenario
        wall0 = time.perf_counter()
        base = sc.step
        n_steps = max(1, round((sc.stop_time - sc.start_time) / base))
        record_every = max(1, round(sc.output_interval / base))
        step_wall = {name: 0.0 for name in self.components}
        events = list(sc.events)
        k = 0
        current = "master"
        t = sc.start_time
        try:
            current = "initialisation"
            self.initialise()
            sink(self._row(sc.start_time))
            jacobi = sc.algorithm == "jacobi"
            order = self.order
            timeout = sc.step_timeout
            progress_every = max(1, n_steps // 200)
            while k < n_steps:
                t = sc.start_time + k * base
                while events and events[0].time <= t + 1e-12:
                    self._apply_event(events.pop(0), t)
                due = [c for c in order if k % c.multiple == 0]
                if jacobi:
                    for comp in due:
                        self._write_inputs(comp)
                for comp in due:
                    current = comp.name
                    if not jacobi:
                        self._write_inputs(comp)
                    w0 = time.perf_counter()
                    comp.slave.do_step(t, comp.multiple * base)
                    dw = time.perf_counter() - w0
                    step_wall[comp.name] += dw
                    if timeout is not None and dw > timeout:
                        raise RunFailure(
                            comp.name,
                            t,
                            f"doStep took {dw:.3g} s, over the limit of {timeout:.3g} s",
                        )
                    if not jacobi:
                        self._read_outputs(comp, t + base)
                if jacobi:
                    for comp in due:
                        current = comp.name
                        self._read_outputs(comp, t + base)
                k += 1
                if k % record_every == 0:
                    sink(self._row(sc.start_time + k * base))
                if progress is not None and k % progress_every == 0:
                    progress(sc.start_time + k * base)
        except KeyboardInterrupt:
            return RunResult(
                "interrupted",
                f"interrupted by the user at t={t:.6g} s",
                t,
                time.perf_counter() - wall0,
                k,
                current,
                t,
                step_wall,
            )
        except RunFailure as exc:
            return RunResult(
                "failed",
                str(exc),
                exc.sim_time,
                time.perf_counter() - wall0,
                k,
                exc.instance,
                exc.sim_time,
                step_wall,
            )
        except FmiError as exc:
            return RunResult(
                "failed", str(exc), t, time.perf_counter() - wall0, k, exc.instance, t, step_wall
            )
        except Exception as exc:  # noqa: BLE001 - an FMU may raise anything through ctypes
            return RunResult(
                "failed",
                f"instance '{current}' at t={t:.6g} s: {type(exc).__name__}: {exc}",
                t,
                time.perf_counter() - wall0,
                k,
                current,
                t,
                step_wall,
            )
        return RunResult(
            "ok",
            "completed",
            sc.start_time + k * base,
            time.perf_counter() - wall0,
            k,
            step_wall_time=step_wall,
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
