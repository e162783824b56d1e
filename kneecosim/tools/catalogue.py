"""``kneecosim list`` and ``kneecosim info``: what ships with kneecosim, and what one FMU or
scenario holds.

- ``list``: the shipped scenarios and sweeps (package data) and the kneecosim FMUs, each with its
  description.
- ``info FMU``: every variable of an FMU as its modelDescription.xml declares it (causality, type,
  unit, start, bounds, description). ``FMU`` is a kneecosim FMU name (built first when missing or
  out of date) or a path to any ``.fmu``.
- ``info SCENARIO``: a scenario's simulation settings, components (FMU, step, parameters),
  connections, recorded variables and cases. ``SCENARIO`` is a shipped name or a ``.toml`` path.

Both take ``--json`` for a machine-readable answer.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: The order variables are listed in: what a user connects first.
CAUSALITY_ORDER = ("input", "output", "parameter", "calculatedParameter", "local", "independent")


@dataclass(frozen=True)
class VariableInfo:
    """One model variable as the FMU declares it."""

    name: str
    causality: str
    type: str
    unit: str | None
    start: Any
    min: Any
    max: Any
    description: str | None


class CatalogueError(ValueError):
    """A name that is neither a kneecosim FMU, a shipped scenario or sweep, nor a file."""


# -- list ------------------------------------------------------------------------------------
def _toml_description(path: Path, table: str) -> str:
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    return str(doc.get(table, {}).get("description", ""))


def _model_description(target: str) -> str:
    """An adapter's ``MODEL_DESCRIPTION`` (``module:Class`` of kneecosim.fmus), read from its
    source text: ``list`` imports none of the models (numpy, scipy) behind the adapters. An
    adapter whose description is not a literal is imported."""
    import ast
    import importlib
    import importlib.util

    module, _, cls = target.partition(":")
    spec = importlib.util.find_spec(f"kneecosim.fmus.{module}")
    if spec is not None and spec.origin:
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and node.name == cls:
                for item in node.body:
                    if isinstance(item, ast.Assign) and [
                        getattr(t, "id", None) for t in item.targets
                    ] == ["MODEL_DESCRIPTION"]:
                        try:
                            return str(ast.literal_eval(item.value))
                        except ValueError:
                            break
    return getattr(importlib.import_module(f"kneecosim.fmus.{module}"), cls).MODEL_DESCRIPTION


def fmu_descriptions() -> dict[str, str]:
    """Each kneecosim FMU's description, read from its adapter (no build needed)."""
    from kneecosim.fmus.build import ADAPTERS, NATIVE_SOURCES

    out = {}
    for name in sorted(ADAPTERS):
        text = " ".join(_model_description(ADAPTERS[name]).split())
        out[name] = f"Native C implementation. {text}" if name in NATIVE_SOURCES else text
    return out


def catalogue() -> dict[str, dict[str, str]]:
    """``{"scenarios": {name: description}, "sweeps": {...}, "fmus": {...}}``."""
    from kneecosim.resources import shipped_scenarios, shipped_sweeps

    return {
        "scenarios": {
            n: _toml_description(p, "simulation") for n, p in shipped_scenarios().items()
        },
        "sweeps": {n: _toml_description(p, "sweep") for n, p in shipped_sweeps().items()},
        "fmus": fmu_descriptions(),
    }


def format_catalogue(entries: dict[str, dict[str, str]]) -> str:
    width = max(len(n) for group in entries.values() for n in group) + 2
    lines = []
    for title, group in (
        ("Scenarios (kneecosim run NAME)", entries["scenarios"]),
        ("Sweeps (kneecosim sweep NAME)", entries["sweeps"]),
        ('FMUs (kneecosim info NAME; fmu = "NAME" in a scenario)', entries["fmus"]),
    ):
        lines.append(title)
        lines.extend(f"  {name:<{width}}{text}" for name, text in group.items())
        lines.append("")
    return "\n".join(lines).rstrip()


# -- info: FMUs --------------------------------------------------------------------------------
def fmu_variables(path: Path) -> tuple[dict[str, Any], list[VariableInfo]]:
    """(header, variables) of an FMU, read from its modelDescription.xml with fmpy."""
    from fmpy import read_model_description

    from kneecosim.orchestration.guard.safe_archive import check_archive

    check_archive(path)  # bounded before fmpy inflates modelDescription.xml
    md = read_model_description(str(path))
    variables = []
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables.append(
            VariableInfo(v.name, v.causality, v.type, unit, v.start, v.min, v.max, v.description)
        )
    rank = {c: i for i, c in enumerate(CAUSALITY_ORDER)}
    variables.sort(key=lambda v: rank.get(v.causality, len(rank)))  # stable: file order within
    interfaces = [
        k for k in ("coSimulation", "modelExchange", "scheduledExecution") if getattr(md, k, None)
    ]
    header = {
        "model": md.modelName,
        "file": str(path),
        "fmi_version": md.fmiVersion,
        "interfaces": interfaces,
        "description": " ".join((md.description or "").split()),
    }
    return header, variables


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    text = str(value)
    try:
        return f"{float(text):.6g}" if text.strip() else ""
    except ValueError:
        return text


def format_fmu(header: dict[str, Any], variables: list[VariableInfo]) -> str:
    lines = [
        f"{header['model']} (FMI {header['fmi_version']}, {', '.join(header['interfaces'])}): "
        f"{header['file']}",
    ]
    if header["description"]:
        lines.append(f"  {header['description']}")
    rows = [("name", "causality", "type", "unit", "start", "min", "max", "description")]
    rows += [
        (v.name, v.causality, v.type, v.unit or "", _cell(v.start), _cell(v.min), _cell(v.max),
         v.description or "")
        for v in variables
    ]  # fmt: skip
    widths = [max(len(r[i]) for r in rows) for i in range(7)]
    lines.append("")
    for r in rows:
        lines.append("  ".join(c.ljust(w) for c, w in zip(r[:7], widths)) + "  " + r[7])
    return "\n".join(line.rstrip() for line in lines)


# -- info: scenarios ---------------------------------------------------------------------------
def scenario_info(path: Path) -> dict[str, Any]:
    """A scenario's settings, components, connections, recorded variables and cases."""
    from kneecosim.orchestration.scenario.schema import load_scenario

    sc = load_scenario(path)
    return {
        "name": sc.name,
        "file": str(path),
        "description": sc.description,
        "simulation": {
            "start_time": sc.start_time,
            "stop_time": sc.stop_time,
            "step": sc.step,
            "algorithm": sc.algorithm,
        },
        "components": [
            {"name": c.name, "fmu": c.fmu, "step": c.step, "parameters": dict(c.parameters)}
            for c in sc.components.values()
        ],
        "connections": [f"{c.source} -> {c.target}" for c in sc.connections],
        "record": list(sc.record or []),
        "cases": [{"name": c.name, "label": c.display, "set": dict(c.set)} for c in sc.cases],
    }


def _value(value: Any) -> str:
    return f"{value:.6g}" if isinstance(value, float) else repr(value)


def format_scenario(info: dict[str, Any]) -> str:
    sim = info["simulation"]
    lines = [f"{info['name']}: {info['file']}"]
    if info["description"]:
        lines.append(f"  {info['description']}")
    lines += [
        "",
        f"simulation: {sim['start_time']:g} s to {sim['stop_time']:g} s, base step "
        f"{sim['step']:g} s, {sim['algorithm']}",
        "",
        "components:",
    ]
    width = max((len(c["name"]) for c in info["components"]), default=0) + 2
    fmu_width = max((len(c["fmu"]) for c in info["components"]), default=0) + 2
    for c in info["components"]:
        step = f"step {c['step']:g} s" if c["step"] is not None else "base step"
        params = ", ".join(f"{k} = {_value(v)}" for k, v in c["parameters"].items())
        lines.append(
            f"  {c['name']:<{width}}{c['fmu']:<{fmu_width}}{step}"
            + (f"; {params}" if params else "")
        )
    lines += ["", "connections:"] + [f"  {c}" for c in info["connections"]]
    if info["record"]:
        lines += ["", "recorded:"] + [f"  {r}" for r in info["record"]]
    if info["cases"]:
        lines += ["", "cases (one run each):"]
        for case in info["cases"]:
            sets = ", ".join(f"{k} = {_value(v)}" for k, v in case["set"].items())
            lines.append(f"  {case['name']} ({case['label']})" + (f": {sets}" if sets else ""))
    return "\n".join(lines)


# -- what a name is ----------------------------------------------------------------------------
def classify(target: str) -> tuple[str, str | Path]:
    """("fmu", name-or-path) or ("scenario", path) for ``target``.

    Raises
    ------
    CatalogueError
        One line listing what is known.
    """
    from kneecosim.fmus.build import ADAPTERS
    from kneecosim.resources import shipped_scenarios

    path = Path(target)
    if target.endswith(".fmu"):
        if not path.is_file():
            raise CatalogueError(f"{target}: no such FMU file")
        return "fmu", path
    if target.endswith(".toml"):
        if not path.is_file():
            raise CatalogueError(f"{target}: no such scenario file")
        return "scenario", path
    if target in ADAPTERS:
        return "fmu", target
    scenarios = shipped_scenarios()
    if target in scenarios:
        return "scenario", scenarios[target]
    raise CatalogueError(
        f"'{target}' is not a kneecosim FMU ({', '.join(sorted(ADAPTERS))}), a shipped scenario "
        f"({', '.join(scenarios)}), nor a .fmu or .toml file"
    )


def _cmd_list(args: argparse.Namespace) -> int:
    entries = catalogue()
    print(json.dumps(entries, indent=2) if args.json else format_catalogue(entries))
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from kneecosim.app.resolve import fmu_resolver
    from kneecosim.errors import UsageError

    try:
        kind, what = classify(args.target)
    except CatalogueError as exc:
        raise UsageError(str(exc)) from None
    if kind == "scenario":
        info = scenario_info(Path(what))  # a bad scenario file: ScenarioError, exit 2
        print(json.dumps(info, indent=2, default=str) if args.json else format_scenario(info))
        return 0
    path = what if isinstance(what, Path) else fmu_resolver(args.build_dir)(str(what))
    try:
        header, variables = fmu_variables(Path(path))
    except Exception as exc:  # noqa: BLE001 - fmpy raises many types for an unreadable FMU
        raise UsageError(f"{path}: cannot read the model description: {exc}") from None
    if args.json:
        print(json.dumps({**header, "variables": [asdict(v) for v in variables]}, indent=2))
    else:
        print(format_fmu(header, variables))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("list", help="list the shipped scenarios and sweeps and the kneecosim FMUs")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser(
        "info", help="variables of an FMU, or components and connections of a scenario"
    )
    p.add_argument(
        "target", help="kneecosim FMU name, shipped scenario name, or a .fmu / .toml file"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.set_defaults(func=_cmd_info)
