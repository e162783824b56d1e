"""Scenario files (TOML, readable by a person) -> a validated :class:`Scenario`.

A scenario names FMU instances, their parameters, the connections between them, scheduled
events, what to record, metrics to compute and a figure layout. Format (see ``scenarios/``)::

    [simulation]
    stop_time = 10.0        # s
    step = 0.001            # base communication step, s
    algorithm = "gauss-seidel"   # or "jacobi"

    [components.knee]
    fmu = "KneeJoint"       # a kneecosim FMU by name, or a path to any .fmu (relative to this file)
    step = 0.001            # its communication step: an integer multiple of the base step
    parameters = { J = 0.1682 }

    connections = ["muscle.torque -> knee.tau_muscle"]

    [[events]]
    time = 5.0
    set = { "knee.tau_disturbance" = -5.0 }
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomllib


class ScenarioError(ValueError):
    """A scenario problem, already phrased as one line for the user."""


@dataclass
class Component:
    name: str
    fmu: str  # kneecosim FMU name or path
    step: float | None  # None: the base step
    parameters: dict[str, Any] = field(default_factory=dict)
    #: where a parameter value came from when not the scenario file ("--set", "case 'x'")
    sources: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    source: str  # "instance.variable"
    target: str

    @property
    def source_instance(self) -> str:
        return self.source.split(".", 1)[0]

    @property
    def target_instance(self) -> str:
        return self.target.split(".", 1)[0]


@dataclass(frozen=True)
class Event:
    time: float
    values: dict[str, Any]


@dataclass
class Case:
    """One run of a multi-case scenario: a name, its overrides and which law it runs.

    ``law``: "paper" (the paper's equations exactly), "extension" (something added) or
    "hypothesis" (a labelled reconstruction); None for a case that is not a controller's.
    ``note``: reason and source, required for an extension or a hypothesis.
    """

    name: str
    label: str
    set: dict[str, Any]
    law: str | None = None
    note: str = ""


@dataclass
class Scenario:
    path: Path | None
    name: str
    description: str
    start_time: float
    stop_time: float
    step: float
    algorithm: str
    output_interval: float
    components: dict[str, Component]
    connections: list[Connection]
    events: list[Event]
    record: list[str] | None
    metrics: list[dict[str, Any]]
    criteria: list[dict[str, Any]]
    plot: dict[str, Any]
    cases: list[Case]
    order: list[str] | None
    step_timeout: float | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def where(self) -> str:
        return str(self.path) if self.path else "<scenario>"

    def resolve_fmu(self, reference: str) -> Path | None:
        """A path-like FMU reference, resolved against the scenario's folder; None for a name."""
        if reference.endswith(".fmu") or "/" in reference or "\\" in reference:
            p = Path(reference)
            if not p.is_absolute() and self.path is not None:
                p = self.path.parent / p
            return p
        return None


ALGORITHMS = ("gauss-seidel", "jacobi")
LAWS = ("paper", "extension", "hypothesis")
CASE_KEYS = {"name", "label", "set", "law", "note"}
SIMULATION_KEYS = {
    "name",
    "description",
    "start_time",
    "stop_time",
    "step",
    "algorithm",
    "output_interval",
    "step_timeout",
    "order",
}


def _split_name(text: str, where: str, what: str) -> tuple[str, str]:
    if not isinstance(text, str) or "." not in text:
        raise ScenarioError(f"{where}: {what} '{text}' must be written 'instance.variable'")
    instance, variable = text.split(".", 1)
    if not instance or not variable:
        raise ScenarioError(f"{where}: {what} '{text}' must be written 'instance.variable'")
    return instance, variable


def _number(value: Any, where: str, what: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: {what} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"{where}: {what} must be finite, got {value}")
    if positive and value <= 0:
        raise ScenarioError(f"{where}: {what} must be positive, got {value}")
    return value


def _parse_connection(item: Any, where: str) -> Connection:
    if isinstance(item, str) and "->" in item:
        src, dst = (s.strip() for s in item.split("->", 1))
    elif isinstance(item, (list, tuple)) and len(item) == 2:
        src, dst = item
    elif isinstance(item, dict) and {"from", "to"} <= set(item):
        src, dst = item["from"], item["to"]
    else:
        raise ScenarioError(f'{where}: connection {item!r} must be "source.output -> target.input"')
    _split_name(src, where, "connection source")
    _split_name(dst, where, "connection target")
    return Connection(src, dst)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate the structure of a scenario file (FMU-level checks come later)."""
    path = Path(path)
    if not path.exists():
        raise ScenarioError(f"{path}: no such scenario file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(toml_error_line(path, exc)) from None
    return scenario_from_dict(data, path)


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)$")


def toml_error_line(path: Path, exc: tomllib.TOMLDecodeError) -> str:
    """``file:line:column: TOML syntax error: ...`` from tomllib's message."""
    message = str(exc)
    found = _TOML_POSITION.search(message)
    if found is None:  # e.g. "at end of document"
        return f"{path}: TOML syntax error: {message}"
    line, column = found.groups()
    return f"{path}:{line}:{column}: TOML syntax error: {message[: found.start()]}"


def _table(value: Any, where: str, what: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: {what} must be a table, got {value!r:.60}")
    return value


def _list(value: Any, where: str, what: str, of_tables: bool = False) -> list[Any]:
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: {what} must be a list, got {value!r:.60}")
    if of_tables:
        for i, item in enumerate(value):
            _table(item, where, f"{what}[{i}]")
    return value


def _multiple(value: float, base: float) -> bool:
    """True when value is an integer multiple (>= 1) of base, up to rounding."""
    ratio = value / base
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio)


def check_times(scenario: Scenario) -> None:
    """Start, stop, step and output interval fit together (also after --stop-time)."""
    where, start, stop = scenario.where, scenario.start_time, scenario.stop_time
    step = scenario.step
    if not math.isfinite(stop) or stop <= start:
        raise ScenarioError(
            f"{where}: simulation.stop_time ({stop}) must be after start_time ({start})"
        )
    if not _multiple(stop - start, step):
        raise ScenarioError(
            f"{where}: simulation.stop_time - start_time = {stop - start:.12g} s is not an "
            f"integer multiple of the step {step} s"
        )
    if not _multiple(scenario.output_interval, step):
        raise ScenarioError(
            f"{where}: simulation.output_interval {scenario.output_interval} s is not an "
            f"integer multiple of the step {step} s"
        )


def scenario_from_dict(data: dict[str, Any], path: Path | None = None) -> Scenario:
    where = str(path) if path else "<scenario>"
    known = {
        "simulation",
        "components",
        "connections",
        "events",
        "record",
        "metrics",
        "criteria",
        "plot",
        "cases",
    }
    unknown = set(data) - known
    if unknown:
        raise ScenarioError(
            f"{where}: unknown section(s) {', '.join(sorted(unknown))} "
            f"(expected {', '.join(sorted(known))})"
        )
    sim = _table(data.get("simulation", {}), where, "[simulation]")
    unknown_keys = set(sim) - SIMULATION_KEYS
    if unknown_keys:
        raise ScenarioError(
            f"{where}: [simulation]: unknown key(s) {', '.join(sorted(unknown_keys))} "
            f"(expected {', '.join(sorted(SIMULATION_KEYS))})"
        )
    start = _number(sim.get("start_time", 0.0), where, "simulation.start_time")
    stop = _number(sim.get("stop_time", 10.0), where, "simulation.stop_time")
    if stop <= start:
        raise ScenarioError(
            f"{where}: simulation.stop_time ({stop}) must be after start_time ({start})"
        )
    step = _number(sim.get("step", 1e-3), where, "simulation.step", positive=True)
    algorithm = str(sim.get("algorithm", "gauss-seidel")).lower()
    if algorithm not in ALGORITHMS:
        raise ScenarioError(
            f"{where}: simulation.algorithm '{algorithm}' is not one of {', '.join(ALGORITHMS)}"
        )
    output_interval = _number(
        sim.get("output_interval", step), where, "simulation.output_interval", positive=True
    )
    step_timeout = sim.get("step_timeout")
    if step_timeout is not None:
        step_timeout = _number(step_timeout, where, "simulation.step_timeout", positive=True)

    comps_raw = data.get("components")
    if not isinstance(comps_raw, dict) or not comps_raw:
        raise ScenarioError(f"{where}: the scenario needs at least one [components.NAME] table")
    components: dict[str, Component] = {}
    for name, spec in comps_raw.items():
        if not name or "." in name or name != name.strip():
            raise ScenarioError(
                f"{where}: component name {name!r} must be non-empty, without '.' or spaces "
                "at its ends (connections write instance.variable)"
            )
        if not isinstance(spec, dict) or "fmu" not in spec:
            raise ScenarioError(f"{where}: component '{name}' needs an fmu = \"...\" entry")
        extra = set(spec) - {"fmu", "step", "parameters"}
        if extra:
            raise ScenarioError(
                f"{where}: component '{name}': unknown key(s) {', '.join(sorted(extra))} "
                "(expected fmu, step, parameters)"
            )
        comp_step = spec.get("step")
        if comp_step is not None:
            comp_step = _number(comp_step, where, f"components.{name}.step", positive=True)
            if not _multiple(comp_step, step):
                raise ScenarioError(
                    f"{where}: component '{name}': step {comp_step} s is not an integer "
                    f"multiple of the base step {step} s"
                )
        params = spec.get("parameters", {})
        if not isinstance(params, dict):
            raise ScenarioError(f"{where}: components.{name}.parameters must be a table")
        components[name] = Component(name, str(spec["fmu"]), comp_step, dict(params))

    connections_raw = _list(data.get("connections", []), where, "connections")
    connections = [_parse_connection(c, where) for c in connections_raw]
    events = []
    for i, ev in enumerate(_list(data.get("events", []), where, "events")):
        if not isinstance(ev, dict) or "time" not in ev or not isinstance(ev.get("set"), dict):
            raise ScenarioError(f"{where}: events[{i}] needs time = ... and set = {{...}}")
        t = _number(ev["time"], where, f"events[{i}].time")
        if t < start:
            raise ScenarioError(
                f"{where}: events[{i}] at t={t} s is before the start time {start} s"
            )
        for key in ev["set"]:
            _split_name(key, where, f"events[{i}] variable")
        events.append(Event(t, dict(ev["set"])))
    events.sort(key=lambda e: e.time)

    record = data.get("record")
    if record is not None:
        if not isinstance(record, list):
            raise ScenarioError(f"{where}: record must be a list of 'instance.variable' names")
        for r in record:
            _split_name(r, where, "recorded variable")

    cases = []
    for i, c in enumerate(_list(data.get("cases", []), where, "cases")):
        if not isinstance(c, dict) or "name" not in c:
            raise ScenarioError(f"{where}: cases[{i}] needs a name")
        extra = set(c) - CASE_KEYS
        if extra:
            raise ScenarioError(
                f"{where}: cases[{i}] ('{c['name']}'): unknown key(s) {', '.join(sorted(extra))} "
                f"(expected {', '.join(sorted(CASE_KEYS))})"
            )
        overrides = _table(c.get("set", {}), where, f"cases[{i}].set")
        for key in overrides:
            _split_name(key, where, f"cases[{i}] variable")
        law = c.get("law")
        if law is not None and law not in LAWS:
            raise ScenarioError(
                f"{where}: cases[{i}] ('{c['name']}'): law {law!r} is not one of {', '.join(LAWS)}"
            )
        note = str(c.get("note", ""))
        if law in ("extension", "hypothesis") and not note.strip():
            raise ScenarioError(
                f"{where}: cases[{i}] ('{c['name']}'): law = \"{law}\" needs a note "
                "(its reason and source)"
            )
        cases.append(
            Case(str(c["name"]), str(c.get("label", c["name"])), dict(overrides), law, note)
        )

    order = sim.get("order")
    if order is not None:
        _list(order, where, "simulation.order")
        missing = [n for n in order if n not in components]
        if missing or len(set(order)) != len(components):
            raise ScenarioError(
                f"{where}: simulation.order must list every component once "
                f"(components: {', '.join(components)})"
            )

    scenario = Scenario(
        path=path,
        name=str(sim.get("name", path.stem if path else "scenario")),
        description=str(sim.get("description", "")),
        start_time=start,
        stop_time=stop,
        step=step,
        algorithm=algorithm,
        output_interval=output_interval,
        components=components,
        connections=connections,
        events=events,
        record=record,
        metrics=list(_list(data.get("metrics", []), where, "metrics", of_tables=True)),
        criteria=list(_list(data.get("criteria", []), where, "criteria", of_tables=True)),
        plot=dict(_table(data.get("plot", {}), where, "[plot]")),
        cases=cases,
        order=list(order) if order else None,
        step_timeout=step_timeout,
        raw=data,
    )
    check_times(scenario)
    return scenario


def parse_override(text: str) -> tuple[str, str, Any]:
    """``instance.variable=value`` -> (instance, variable, value); value parsed as TOML."""
    if "=" not in text:
        raise ScenarioError(f"--set '{text}': expected instance.variable=value")
    key, value_text = text.split("=", 1)
    instance, variable = _split_name(key.strip(), "--set", "name")
    value_text = value_text.strip()
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text  # a bare word: a string value
    return instance, variable, value


def apply_overrides(scenario: Scenario, overrides: dict[str, Any], where: str = "--set") -> None:
    """Put ``instance.variable = value`` overrides into the component parameters."""
    for key, value in overrides.items():
        instance, variable = _split_name(key, where, "name")
        if instance not in scenario.components:
            raise ScenarioError(
                f"{where} {key}: no component '{instance}' in {scenario.where} "
                f"(components: {', '.join(scenario.components)})"
            )
        scenario.components[instance].parameters[variable] = value
        scenario.components[instance].sources[variable] = f"{where} {key}"
