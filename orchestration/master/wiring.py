"""Check a scenario against its loaded FMUs; the result is a new, frozen :class:`Wiring`.

Nothing here changes the scenario: checked start values and event values (converted to their
variable's type) live in the Wiring. Every problem is a one-line :class:`ScenarioError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from kneecosim.orchestration.master.fmi import Variable
from kneecosim.orchestration.master.graph import stepping_order
from kneecosim.orchestration.master.loading import Component, check_value, find_variable, required
from kneecosim.orchestration.master.ports import conversion_problem
from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError

_ELEMENT = re.compile(r"^(.+)\[([0-9]+)\]$")


@dataclass(frozen=True)
class Link:
    """One connection: ``source`` output drives ``target`` input (instance and variable)."""

    source: str
    source_var: str
    target: str
    target_var: str


@dataclass(frozen=True)
class TimedChange:
    """A scheduled event: at ``time`` set each (instance, variable, value)."""

    time: float
    values: tuple[tuple[str, str, Any], ...]


@dataclass(frozen=True)
class Wiring:
    """A scenario checked against its FMUs: what the :class:`System` wires, nothing else."""

    links: tuple[Link, ...]
    start_values: tuple[tuple[str, str, Any], ...]  # (instance, variable, value)
    events: tuple[TimedChange, ...]  # in time order
    record: tuple[tuple[str, str], ...]  # (instance, variable or "variable[k]" element)
    unconnected_inputs: tuple[str, ...]
    order: tuple[str, ...]  # Gauss-Seidel stepping order


def _article(word: str) -> str:
    return "an" if word in ("input", "output") else "a"


def _check_links(sc: Scenario, comps: dict[str, Component]) -> tuple[list[Link], dict[str, str]]:
    links: list[Link] = []
    driven: dict[str, str] = {}
    for con in sc.connections:
        src_comp, src = find_variable(sc, comps, con.source, "connection source")
        dst_comp, dst = find_variable(sc, comps, con.target, "connection target")
        what = f"{sc.where}: connection {con.source} -> {con.target}"
        if src.causality != "output":
            raise ScenarioError(
                f"{what}: {con.source} is {_article(src.causality)} {src.causality}, not an output"
            )
        if dst.causality != "input":
            raise ScenarioError(
                f"{what}: {con.target} is {_article(dst.causality)} {dst.causality}, not an input"
            )
        problem = conversion_problem(src, src_comp.fmi3, dst, dst_comp.fmi3)
        if problem is not None:
            raise ScenarioError(
                f"{what}: type mismatch ({src.kind} -> {dst.kind}): {con.source} is "
                f"{src.fmi_type}, {con.target} is {dst.fmi_type}; {problem}"
            )
        if src.unit and dst.unit and src.unit != dst.unit:
            raise ScenarioError(f"{what}: unit mismatch ({src.unit} -> {dst.unit})")
        if con.target in driven:
            raise ScenarioError(
                f"{sc.where}: input {con.target} is driven twice "
                f"(by {driven[con.target]} and {con.source})"
            )
        driven[con.target] = con.source
        links.append(Link(src_comp.name, src.name, dst_comp.name, dst.name))
    return links, driven


def _check_start_values(
    sc: Scenario, comps: dict[str, Component], driven: dict[str, str]
) -> list[tuple[str, str, Any]]:
    values: list[tuple[str, str, Any]] = []
    for spec in sc.components.values():
        for var_name, value in spec.parameters.items():
            source = spec.sources.get(var_name)
            what = f"{source}: parameter" if source else "parameter"
            full = f"{spec.name}.{var_name}"
            _, var = find_variable(sc, comps, full, what)
            if var.causality not in ("parameter", "input"):
                raise ScenarioError(
                    f"{sc.where}: {what} {full} is {_article(var.causality)} {var.causality}; "
                    "only parameters and inputs take start values"
                )
            if var.variability == "constant":
                raise ScenarioError(f"{sc.where}: {what} {full} is a constant")
            if full in driven:
                raise ScenarioError(
                    f"{sc.where}: {what} {full} is an input driven by {driven[full]}; "
                    "a start value would be overwritten"
                )
            values.append(
                (spec.name, var_name, check_value(f"{sc.where}: {what} {full}", var, value))
            )
    return values


def _check_events(
    sc: Scenario, comps: dict[str, Component], driven: dict[str, str]
) -> list[TimedChange]:
    events: list[TimedChange] = []
    for ev in sc.events:
        where = f"event at t={ev.time}"
        changes = []
        for key, value in ev.values.items():
            comp, var = find_variable(sc, comps, key, where)
            if var.causality not in ("input", "parameter") or (
                var.causality == "parameter" and var.variability != "tunable"
            ):
                raise ScenarioError(
                    f"{sc.where}: {where}: {key} is not an input or tunable "
                    "parameter, so it cannot change during the run"
                )
            if key in driven:
                raise ScenarioError(
                    f"{sc.where}: {where}: {key} is driven by {driven[key]}; "
                    "an event cannot set a connected input"
                )
            checked = check_value(f"{sc.where}: {where} {key}", var, value)
            changes.append((comp.name, var.name, checked))
        events.append(TimedChange(ev.time, tuple(changes)))
    return events


def _recordable(var: Variable) -> bool:
    return var.kind in ("real", "integer", "boolean", "string")


def _check_record(sc: Scenario, comps: dict[str, Component]) -> list[tuple[str, str]]:
    names = sc.record
    if names is None:  # default: every numeric (Real / Float) output
        names = [
            f"{c.name}.{v.name}"
            for c in comps.values()
            for v in c.fmu.variables.values()
            if v.causality == "output" and v.kind == "real"
        ]
    record: list[tuple[str, str]] = []
    for name in names:
        element = _ELEMENT.match(name)
        base = element.group(1) if element else name
        comp, var = find_variable(sc, comps, base, "recorded variable")
        if not _recordable(var):
            raise ScenarioError(
                f"{sc.where}: recorded variable {name} is a {var.fmi_type}, which has no value "
                "to record (record Real, Float, Integer, Int/UInt, Boolean, Enumeration, String)"
            )
        if element:
            k = int(element.group(2))
            if not var.is_array or not 1 <= k <= var.size:
                size = f"an array of {var.size}" if var.is_array else "not an array"
                raise ScenarioError(
                    f"{sc.where}: recorded variable {name}: {base} is {size} "
                    "(elements are counted from 1)"
                )
            record.append((comp.name, f"{var.name}[{k}]"))
        elif var.is_array:
            record.extend((comp.name, f"{var.name}[{k}]") for k in range(1, var.size + 1))
        else:
            record.append((comp.name, var.name))
    return record


def check_wiring(sc: Scenario, comps: dict[str, Component]) -> Wiring:
    """Check connections, start values, events and the record list of ``sc`` against the
    loaded components; return what to wire."""
    links, driven = _check_links(sc, comps)
    start_values = _check_start_values(sc, comps, driven)
    events = _check_events(sc, comps, driven)
    given = {f"{c.name}.{n}" for c in sc.components.values() for n in c.parameters}
    set_by_events = {key for ev in sc.events for key in ev.values}
    unconnected = [
        f"{c.name}.{v.name}"
        for c in comps.values()
        for v in c.fmu.variables.values()
        if v.causality == "input"
        and required(v)
        and f"{c.name}.{v.name}" not in given | set_by_events | set(driven)
    ]
    record = _check_record(sc, comps)

    def feedthrough(instance: str, output: str) -> list[str]:
        return comps[instance].fmu.feedthrough(output)

    order = stepping_order(sc, comps, feedthrough)
    return Wiring(
        tuple(links),
        tuple(start_values),
        tuple(events),
        tuple(record),
        tuple(unconnected),
        tuple(c.name for c in order),
    )


def check_without_instantiating(sc: Scenario, resolve_fmu: Any) -> Wiring:
    """Every check of :func:`check_wiring` made from the FMUs' model descriptions alone (no
    instance made, nothing extracted): what a run checks before it writes anything."""
    from kneecosim.orchestration.master.loading import fmu_path, read_fmu

    comps: dict[str, Component] = {}
    files: dict[Any, Any] = {}
    for comp in sc.components.values():
        fmu = read_fmu(sc, comp.name, fmu_path(sc, comp.name, comp.fmu, resolve_fmu), files)
        comps[comp.name] = Component(comp.name, fmu, None, 1)  # type: ignore[arg-type]
    return check_wiring(sc, comps)
