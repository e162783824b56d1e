"""Scenario files (TOML, readable by a person) -> a validated, frozen :class:`Scenario`.

A scenario names FMU instances, their parameters, the connections between them, scheduled
events, what to record, metrics and criteria, a figure layout, cases and how the report shows
it. The full format reference, generated from this schema, is docs/scenario_format.md::

    [simulation]
    stop_time = 10.0        # s
    step = 0.001            # base communication step, s

    [components.knee]
    fmu = "KneeJoint"       # a kneecosim FMU by name, or a path to any .fmu (relative to this file)
    parameters = { J = 0.1682 }

    connections = ["muscle.torque -> knee.tau_muscle"]

Every check that needs only the file runs when it is loaded; the ones that need the FMUs'
variables (:func:`check_recorded` and the master's) run after loading, before the first step.
A change (``--set``, a case, ``--stop-time``) gives a new object, validated again.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import Field, PrivateAttr, field_validator, model_validator

from kneecosim.orchestration.scenario.base import (
    MAX_STEPS,
    FileModel,
    InstanceName,
    ScenarioError,
    VariableRef,
    fail,
    read_toml,
    steps_in,
    toml_error_line,
    validate,
)
from kneecosim.orchestration.scenario.metric_tables import Criterion, Metric, check_metric_names
from kneecosim.orchestration.scenario.report_tables import ReportSpec
from kneecosim.orchestration.scenario.tables import (
    ALGORITHMS,
    Case,
    Component,
    Connection,
    Event,
    Plot,
    Simulation,
)

__all__ = [
    "ALGORITHMS",
    "Case",
    "Component",
    "Connection",
    "Event",
    "Scenario",
    "ScenarioError",
    "apply_overrides",
    "check_recorded",
    "load_scenario",
    "parse_override",
    "scenario_from_dict",
    "toml_error_line",
    "with_stop_time",
]

_ISSUE = re.compile(r"\bissues?\s*#?\d|MODELS\.md", re.IGNORECASE)


class Scenario(FileModel):
    """A whole scenario file, validated (see docs/scenario_format.md)."""

    simulation: Simulation = Field(default_factory=Simulation, description="the time grid")
    components: dict[InstanceName, Component] = Field(
        min_length=1, description="``[components.NAME]``: the FMU instances"
    )
    connections: list[Connection] = Field(default_factory=list, description="output -> input")
    events: list[Event] = Field(default_factory=list, description="scheduled changes")
    record: list[VariableRef] | None = Field(
        None, description="recorded columns (default: every Real output)"
    )
    metrics: list[Metric] = Field(default_factory=list, description="numbers after the run")
    criteria: list[Criterion] = Field(default_factory=list, description="PASS/FAIL bounds")
    plot: Plot = Field(default_factory=Plot, description="the run's figure")
    cases: list[Case] = Field(default_factory=list, description="one run per case")
    report: ReportSpec | None = Field(None, description="how `kneecosim report` shows it")

    _path: Path | None = PrivateAttr(None)
    _run_name: str | None = PrivateAttr(None)

    # -- validation -------------------------------------------------------------------------
    @model_validator(mode="before")
    @classmethod
    def _component_names(cls, data: Any) -> Any:
        comps = data.get("components") if isinstance(data, dict) else None
        if not isinstance(comps, dict):
            return data
        named = {}
        for key, spec in comps.items():
            if isinstance(spec, dict):
                for internal in ("name", "sources"):
                    if internal in spec:
                        raise fail(f"components.{key}.{internal}: unknown key")
                spec = {**spec, "name": key}
            named[key] = spec
        return {**data, "components": named}

    @field_validator("events")
    @classmethod
    def _by_time(cls, events: list[Event]) -> list[Event]:
        return sorted(events, key=lambda e: e.time)

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        _check_times(self)
        _check_names(self)
        _check_signals(self)
        check_metric_names(self.metrics, self.criteria)
        for i, c in enumerate(self.criteria):
            if c.source and _ISSUE.search(c.source):
                raise fail(
                    f"criteria[{i}].source: cite a paper section or docs/physics.md §N, "
                    f"not {c.source!r}"
                )
        if self.report is not None:
            self.report.check(self)
        return self

    def model_post_init(self, context: Any) -> None:
        """Keep the file the scenario was read from (pydantic's hook; ``context["path"]``)."""
        if isinstance(context, dict) and context.get("path") is not None:
            self._path = Path(context["path"])

    # -- what the master and runner read ------------------------------------------------------
    @property
    def path(self) -> Path | None:
        """The scenario file, or None for a scenario made in memory."""
        return self._path

    @property
    def where(self) -> str:
        """The scenario's file as error messages name it (``<scenario>`` for one made in memory)."""
        return str(self._path) if self._path else "<scenario>"

    @property
    def name(self) -> str:
        """The run's name: the case's name, else ``[simulation] name``, else the file's stem."""
        if self._run_name:
            return self._run_name
        if self.simulation.name:
            return self.simulation.name
        return self._path.stem if self._path else "scenario"

    @property
    def description(self) -> str:
        """``[simulation] description``."""
        return self.simulation.description

    @property
    def start_time(self) -> float:
        """``[simulation] start_time``, s."""
        return self.simulation.start_time

    @property
    def stop_time(self) -> float:
        """``[simulation] stop_time``, s."""
        return self.simulation.stop_time

    @property
    def step(self) -> float:
        """``[simulation] step``: the base communication step, s."""
        return self.simulation.step

    @property
    def algorithm(self) -> str:
        """``[simulation] algorithm``: ``"gauss-seidel"`` or ``"jacobi"``."""
        return self.simulation.algorithm

    @property
    def output_interval(self) -> float:
        """The interval between recorded rows, s (the step unless ``output_interval`` is given)."""
        interval = self.simulation.output_interval
        return self.simulation.step if interval is None else interval

    @property
    def step_timeout(self) -> float | None:
        """``[simulation] step_timeout``: the longest one doStep may take, s (None: no limit)."""
        return self.simulation.step_timeout

    @property
    def order(self) -> list[str] | None:
        """``[simulation] order``: the instances' stepping order, or None for the master's own."""
        return self.simulation.order

    def resolve_fmu(self, reference: str) -> Path | None:
        """A path-like FMU reference, resolved against the scenario's folder; None for a name."""
        if reference.endswith(".fmu") or "/" in reference or "\\" in reference:
            p = Path(reference)
            if not p.is_absolute() and self._path is not None:
                p = self._path.parent / p
            return p
        return None

    # -- new objects ------------------------------------------------------------------------
    def replaced(self, **changes: Any) -> Scenario:
        """A new scenario with some top-level fields (or ``simulation=...``) changed, validated."""
        data = {name: getattr(self, name) for name in type(self).model_fields}
        data.update(changes)
        data["components"] = {
            k: c.model_dump(exclude={"name", "sources"}) | {"_sources": c.sources}
            for k, c in data["components"].items()
        }
        sources = {k: spec.pop("_sources") for k, spec in data["components"].items()}
        new = validate(type(self), data, self.where, path=self._path)
        for key, comp in new.components.items():
            comp.sources.update(sources[key])
        new._run_name = self._run_name
        return new

    def renamed(self, run_name: str) -> Scenario:
        """The same scenario shown as ``run_name`` (e.g. ``scenario/case``) in summaries."""
        new = self.model_copy()
        new._run_name = run_name
        return new


def _check_times(sc: Scenario) -> None:
    sim = sc.simulation
    start, stop, step = sim.start_time, sim.stop_time, sim.step
    if stop <= start:
        raise fail(f"simulation.stop_time ({stop}) must be after start_time ({start})")
    duration = stop - start
    if steps_in(duration, step) is None:
        raise fail(
            f"simulation: stop_time - start_time = {duration:.12g} s must be a whole number "
            f"(1 to {MAX_STEPS:.0e}) of the step {step} s"
        )
    spacing = math.ulp(max(abs(start), abs(stop)))
    if spacing > 1e-3 * step:
        raise fail(
            f"simulation: time stamps near {max(abs(start), abs(stop)):.6g} s are {spacing:.3g} s "
            f"apart as floating-point numbers, too coarse for the step {step} s (the times of "
            "the rows would repeat); start the run nearer to 0"
        )
    interval = sc.output_interval
    if steps_in(interval, step) is None or steps_in(duration, interval) is None:
        raise fail(
            f"simulation.output_interval {interval} s must be a whole multiple of the step "
            f"{step} s that divides the run ({duration:.12g} s), so that the state at the "
            "stop time is recorded"
        )
    for name, comp in sc.components.items():
        if comp.step is None:
            continue
        if steps_in(comp.step, step) is None:
            raise fail(
                f"components.{name}.step {comp.step} s is not a whole multiple of the base "
                f"step {step} s"
            )
        if steps_in(duration, comp.step) is None:
            raise fail(
                f"components.{name}.step {comp.step} s does not divide the run "
                f"({duration:.12g} s): its last step would overshoot the stop time"
            )
    set_at: dict[tuple[float, str], int] = {}
    for ev in sc.events:
        if not start <= ev.time < stop:
            raise fail(
                f"events: the event at t={ev.time} s is outside the run [{start}, {stop}) s "
                "(an event at the stop time would never act)"
            )
        for key in ev.values:
            comp = sc.components.get(key.split(".", 1)[0])
            h = comp.step if comp is not None and comp.step is not None else step
            if ev.time > start and steps_in(ev.time - start, h) is None:
                raise fail(
                    f"events: the event at t={ev.time} s setting {key} is not on its instance's "
                    f"step grid (start_time {start} s + a whole number of steps of {h} s); the "
                    "master would apply it only at the next communication point"
                )
            at = (round((ev.time - start) / step), key)
            if at in set_at:
                raise fail(f"events: two events at t={ev.time} s set {key}; only one value can act")
            set_at[at] = 1
    for i, m in enumerate(sc.metrics):
        if (m.start is not None and m.start > stop) or (m.end is not None and m.end < start):
            raise fail(
                f"metrics[{i}] ({m.name}): its window "
                + (
                    f"starts at {m.start} s, after"
                    if m.start is not None and m.start > stop
                    else f"ends at {m.end} s, before"
                )
                + f" the run [{start}, {stop}] s: it would hold no sample"
            )


def _instance(sc: Scenario, ref: str, what: str) -> None:
    instance = ref.split(".", 1)[0]
    if instance not in sc.components:
        raise fail(
            f"{what} '{ref}': no component '{instance}' (components: {', '.join(sc.components)})"
        )


def _check_names(sc: Scenario) -> None:
    order = sc.simulation.order
    if order is not None:
        twice = sorted({n for n in order if order.count(n) > 1})
        if twice or set(order) != set(sc.components):
            detail = f"lists {', '.join(twice)} twice" if twice else "differs from the components"
            raise fail(
                f"simulation.order {detail}: it must list every component once "
                f"({', '.join(sc.components)})"
            )
    for i, con in enumerate(sc.connections):
        _instance(sc, con.source, f"connections[{i}] source")
        _instance(sc, con.target, f"connections[{i}] target")
    for ev in sc.events:
        for key in ev.values:
            _instance(sc, key, f"events: the event at t={ev.time} s sets")
    from kneecosim.orchestration.outputs.run_folder import portable_name_problem

    names = [c.name for c in sc.cases]
    for i, case in enumerate(sc.cases):
        if names.index(case.name) != i:
            raise fail(f"cases[{i}].name: case '{case.name}' is declared twice")
        problem = portable_name_problem(case.name, names[:i])
        if problem:
            raise fail(f"cases[{i}].name: '{case.name}' {problem}: it names the case's folder")
        for key in case.set:
            _instance(sc, key, f"cases[{i}].set")
    for i, crit in enumerate(sc.criteria):
        unknown = [n for n in crit.cases or [] if n not in names]
        if unknown:
            known = ", ".join(names) if names else "the scenario has no [[cases]]"
            raise fail(f"criteria[{i}].cases: no case {', '.join(map(repr, unknown))} ({known})")
    if sc.record is not None:
        for i, ref in enumerate(sc.record):
            _instance(sc, ref, f"record[{i}]")
            if sc.record.index(ref) != i:
                raise fail(f"record[{i}]: '{ref}' is recorded twice")


def _check_signals(sc: Scenario) -> None:
    for i, m in enumerate(sc.metrics):
        for col in m.columns:
            _instance(sc, col, f"metrics[{i}] ({m.name}) signal")
    for i, panel in enumerate(sc.plot.panels):
        for sig in panel.signals:
            _instance(sc, sig, f"plot.panels[{i}].signals")
    if sc.record is not None:
        check_recorded(sc, sc.record, raise_as=fail)


def check_recorded(sc: Scenario, columns: list[str], raise_as: Any = None) -> None:
    """Every metric and plot signal is among the recorded ``columns`` (before the first step)."""
    known = set(columns) | {"time"}
    shown = ", ".join(columns)
    problems = [
        f"metrics[{i}].{key}: '{getattr(m, key)}' of metric '{m.name}' is not recorded"
        for i, m in enumerate(sc.metrics)
        for key in ("signal", "reference")
        if getattr(m, key) is not None and getattr(m, key) not in known
    ] + [
        f"plot.panels[{i}].signals: '{sig}' is not recorded"
        for i, p in enumerate(sc.plot.panels)
        for sig in p.signals
        if sig not in known
    ]
    if problems:
        text = f"{problems[0]} (recorded: {shown})"
        if raise_as is not None:
            raise raise_as(text)
        raise ScenarioError(f"{sc.where}: {text}")


# -- loading ------------------------------------------------------------------------------------
def scenario_from_dict(data: Any, path: Path | None = None) -> Scenario:
    """A validated :class:`Scenario` from a TOML-shaped dict; one-line ScenarioError otherwise."""
    where = str(path) if path else "<scenario>"
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: a scenario is a table of tables")
    return validate(Scenario, data, where, path=path)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (the FMU-level checks come after loading the FMUs)."""
    path = Path(path)
    return scenario_from_dict(read_toml(path, "scenario"), path)


# -- changes ------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[str, str, Any]:
    """``instance.variable=value`` -> (instance, variable, value); value parsed as TOML."""
    if "=" not in text:
        raise ScenarioError(f"--set '{text}': expected instance.variable=value")
    key, value_text = text.split("=", 1)
    instance, dot, variable = key.strip().partition(".")
    if not dot or not instance or not variable:
        raise ScenarioError(f"--set '{text}': the name must be written 'instance.variable'")
    value_text = value_text.strip()
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        value = value_text  # a bare word: a string value
    if not isinstance(value, bool | int | float | str):
        raise ScenarioError(f"--set '{text}': a value is a number, true/false or a string")
    return instance, variable, value


def apply_overrides(
    scenario: Scenario, overrides: dict[str, Any], where: str = "--set"
) -> Scenario:
    """A new scenario with ``instance.variable = value`` start values put into its components."""
    components = dict(scenario.components)
    for key, value in overrides.items():
        instance, dot, variable = key.partition(".")
        if not dot or not variable:
            raise ScenarioError(f"{where} {key}: the name must be written 'instance.variable'")
        if instance not in components:
            raise ScenarioError(
                f"{where} {key}: no component '{instance}' in {scenario.where} "
                f"(components: {', '.join(scenario.components)})"
            )
        comp = components[instance]
        components[instance] = comp.model_copy(
            update={
                "parameters": {**comp.parameters, variable: value},
                "sources": {**comp.sources, variable: f"{where} {key}"},
            }
        )
    new = scenario.model_copy(update={"components": components})
    new._run_name = scenario._run_name
    return new


def with_stop_time(scenario: Scenario, stop_time: float, where: str = "--stop-time") -> Scenario:
    """A new scenario ending at ``stop_time``, every time check made again."""
    if not math.isfinite(stop_time) or stop_time <= scenario.start_time:
        raise ScenarioError(
            f"{where} {stop_time}: must be a finite time after the start time {scenario.start_time}"
        )
    simulation = scenario.simulation.model_copy(update={"stop_time": float(stop_time)})
    try:
        return scenario.replaced(simulation=simulation)
    except ScenarioError as exc:
        raise ScenarioError(f"{where} {stop_time}: {exc}") from None
