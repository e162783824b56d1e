"""The format reference of every file a user writes, generated from the schema.

``python -m kneecosim.orchestration.scenario.format_doc docs/scenario_format.md`` writes it;
``--check`` exits 1 when the file differs from what the schema gives (tests/test_schema.py
runs the same comparison).
"""

from __future__ import annotations

import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from kneecosim.orchestration.scenario.base import (
    MAX_STEPS,
    InstanceName,
    PlainName,
    Positive,
    Real,
    Value,
    VariableRef,
)
from kneecosim.orchestration.scenario.metric_tables import KIND_KEYS, Criterion, Metric
from kneecosim.orchestration.scenario.params_file import ParamsFile
from kneecosim.orchestration.scenario.report_tables import (
    Claim,
    Comparison,
    FragilityScan,
    Perturbation,
    ReportExperiment,
    ReportRun,
    ReportSpec,
)
from kneecosim.orchestration.scenario.schema import Scenario
from kneecosim.orchestration.scenario.tables import (
    Case,
    Component,
    Connection,
    Event,
    Panel,
    Plot,
    Simulation,
)
from kneecosim.orchestration.sweep.schema import (
    MAX_RUNS,
    Grid,
    Normal,
    SensitivityTable,
    SweepFigure,
    SweepParameter,
    SweepSpec,
    SweepTable,
    Uniform,
)

_NAMED = [
    (InstanceName, "instance name"),
    (PlainName, "plain name"),
    (VariableRef, "instance.variable"),
    (Positive, "number > 0"),
    (Real, "number"),
    (Value, "number, boolean or string"),
]


def type_text(annotation: Any) -> str:
    """A reader's name of a field type: ``list of instance.variable``, ``number > 0``, ..."""
    for alias, name in _NAMED:
        if annotation == alias:
            return name
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Literal:
        return " or ".join(f'`"{a}"`' for a in args)
    if origin in (Union, types.UnionType):
        parts = [type_text(a) for a in args if a is not type(None)]
        return " or ".join(dict.fromkeys(parts))
    if origin is typing.Annotated:
        return type_text(args[0])
    if origin is list:
        return f"list of {type_text(args[0])}"
    if origin is dict:
        return f"table of {type_text(args[1])}"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"table ({annotation.__name__})"
    return {str: "string", int: "integer", float: "number", bool: "boolean"}.get(
        annotation, str(annotation)
    )


_VALIDATORS = {
    "_instance_name": "instance name",
    "_plain_name": "plain name",
    "_variable_ref": "instance.variable",
}


def field_type(field: Any) -> str:
    """:func:`type_text` of a model field (pydantic moves a top-level Annotated into metadata)."""
    for item in field.metadata:
        name = getattr(getattr(item, "func", None), "__name__", "")
        if name in _VALIDATORS:
            return _VALIDATORS[name]
    text = type_text(field.annotation)
    bounds = [f"> {m.gt}" for m in field.metadata if getattr(m, "gt", None) is not None]
    bounds += [f">= {m.ge}" for m in field.metadata if getattr(m, "ge", None) is not None]
    return f"{text} {' '.join(bounds)}" if bounds else text


def _default(field: Any) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        return "empty"
    value = field.default
    if value is None or value is PydanticUndefined:
        return "none"
    return f"`{value!r}`".replace("'", '"')


def model_table(model: type[BaseModel], title: str) -> list[str]:
    """``### title``, the model's docstring and one row per key."""
    lines = [f"### {title}", "", (model.__doc__ or "").strip().replace("``", "`"), ""]
    lines += ["| key | type | default | meaning |", "|---|---|---|---|"]
    for name, field in model.model_fields.items():
        if (field.json_schema_extra or {}).get("internal"):
            continue
        key = field.alias or name
        text = (field.description or "").replace("|", "\\|").replace("``", "`")
        lines.append(f"| `{key}` | {field_type(field)} | {_default(field)} | {text} |")
    return lines + [""]


def _kinds() -> list[str]:
    lines = ["### Metric kinds", "", "| kind | needs | also takes |", "|---|---|---|"]
    words = {
        "ref": "`reference` or `target`",
        "band": "`band`",
        "bound": "`lower` or `upper`",
        "period": "`period`",
    }
    for kind, (required, allowed) in KIND_KEYS.items():
        needs = ", ".join(["`signal`"] + [words[r] for r in sorted(required)])
        lines.append(f"| `{kind}` | {needs} | {', '.join(f'`{a}`' for a in sorted(allowed))} |")
    lines.append("| `ratio` | `numerator`, `denominator` (earlier metrics) | |")
    return lines + [""]


SECTIONS: list[tuple[str, list[tuple[type[BaseModel], str]]]] = [
    (
        "Scenario files (`scenarios/*.toml`, or the JSON annotation of an `.ssp`)",
        [
            (Scenario, "Top level"),
            (Simulation, "[simulation]"),
            (Component, "[components.NAME]"),
            (Connection, "connections entries"),
            (Event, "[[events]]"),
            (Metric, "[[metrics]]"),
            (Criterion, "[[criteria]]"),
            (Plot, "[plot]"),
            (Panel, "[[plot.panels]]"),
            (Case, "[[cases]]"),
            (ReportSpec, "[report]"),
            (ReportRun, "[[report.runs]]"),
            (ReportExperiment, "[[report.experiments]]"),
            (Comparison, "[[report.comparisons]]"),
            (Claim, "[[report.claims]]"),
            (Perturbation, "falsified_by = {...}"),
            (FragilityScan, "[[report.claims.fragility]]"),
        ],
    ),
    (
        "Sweep files (`sweeps/*.toml`)",
        [
            (SweepSpec, "Top level"),
            (SweepTable, "[sweep]"),
            (SweepParameter, "[[parameters]]"),
            (Grid, "grid = {...}"),
            (Normal, "normal = {...}"),
            (Uniform, "uniform = {...}"),
            (SweepFigure, "[figure]"),
            (SensitivityTable, "[sensitivity]"),
        ],
    ),
    ("Parameter files (`kneecosim run --params FILE`)", [(ParamsFile, "Top level")]),
]

RULES = f"""\
Rules every file follows (checked when the file is read, before any FMU is loaded):

- An unknown key is refused with its path, e.g. `metrics[1].strat: unknown key`.
- Values are not converted: `"1.0"` is not a number, `1` is not a string.
- An instance name has no `.`, `,`, quote, space or control character (it becomes a CSV
  column `instance.variable`). A plain name (`[simulation] name`, `[[cases]] name`,
  `[sweep] name`, report runs and experiments) is one folder name: no `/`, `\\\\`, `..`, `:`,
  leading `.`; results are written under `--out/<name>` and nowhere else.
- `stop_time - start_time` is a whole number of the base step (at most {MAX_STEPS:.0e} steps), of
  every component's step (no step overshoots the stop time) and of `output_interval` (the state
  at the stop time is recorded). Events lie within `[start_time, stop_time]`.
- `order` lists every component exactly once; case, metric, report-run and comparison names are
  unique; a criterion names a declared metric and has `min` or `max`; a criterion's `source`
  cites a paper section or `docs/physics.md §N`.
- Metric, plot and figure signals must be recorded (checked against `record`, or, without it,
  against the recorded outputs once the FMUs are loaded, still before the first step).
- A case with `law = "extension"` or `"hypothesis"` needs a `note` (reason and source).
- A sweep expands to at most {MAX_RUNS} runs.

Bad input exits with status 2 and one line naming the file, the path in it and what is wrong.
"""


def reference() -> str:
    """The whole docs/scenario_format.md text."""
    lines = [
        "# File formats: scenario, sweep, parameters",
        "",
        "Generated from the schema (kneecosim.orchestration.scenario, sweep.schema) by "
        "`python -m kneecosim.orchestration.scenario.format_doc docs/scenario_format.md`; "
        "do not edit.",
        "",
        RULES,
    ]
    for title, models in SECTIONS:
        lines += [f"## {title}", ""]
        for model, heading in models:
            lines += model_table(model, heading)
            if model is Metric:
                lines += _kinds()
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str]) -> int:
    """Write the scenario format reference to FILE, or with ``--check`` compare it.

    Parameters
    ----------
    argv : list of str
        ``[--check] FILE``.

    Returns
    -------
    int
        0 when written or current, 1 when ``--check`` finds it stale, 2 for a usage error.
    """
    check = "--check" in argv
    paths = [a for a in argv if a != "--check"]
    if len(paths) != 1:
        print(
            "usage: python -m kneecosim.orchestration.scenario.format_doc [--check] FILE",
            file=sys.stderr,
        )
        return 2
    path, text = Path(paths[0]), reference()
    if check:
        current = path.read_text(encoding="utf-8") if path.is_file() else ""
        if current != text:
            print(f"{path} is not current: regenerate it", file=sys.stderr)
            return 1
        return 0
    path.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
