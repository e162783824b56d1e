"""What every user-written file shares: frozen pydantic models, safe names, one-line errors.

The scenario (:mod:`~kneecosim.orchestration.scenario.schema`), sweep
(:mod:`~kneecosim.orchestration.sweep.schema`) and ``--params``
(:mod:`~kneecosim.orchestration.scenario.params_file`) files, and the SSP annotation, are
pydantic v2
models built on :class:`FileModel`: unknown keys are refused, values are not coerced (``"1"`` is
not a number), and a validated object is frozen. :func:`one_line` turns pydantic's report into
the single line the user sees, ``FILE: metrics[1].strat: unknown key``.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from kneecosim.orchestration.scenario.errors import ScenarioError


class FileModel(BaseModel):
    """A table of a user's file: unknown keys refused, no coercion, frozen once validated."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, strict=True, arbitrary_types_allowed=True
    )

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        fields = cls.model_fields
        allowed = set(fields) | {f.alias for f in fields.values() if f.alias}
        for key in data:
            if key not in allowed:
                shown = sorted(
                    (f.alias or name)
                    for name, f in fields.items()
                    if not (f.json_schema_extra or {}).get("internal")
                )
                raise PydanticCustomError(
                    "unknown_key",
                    "unknown key (expected: {expected})",
                    {"key": str(key), "expected": ", ".join(shown)},
                )
        return data


def fail(message: str) -> PydanticCustomError:
    """An error for a model validator, shown as is (no 'Value error,' prefix)."""
    return PydanticCustomError("kneecosim", message)


_FORBIDDEN_IN_INSTANCE = re.compile(r"[.,;\"'`\\/\s\x00-\x1f\x7f]")


def _instance_name(name: str) -> str:
    if not name:
        raise fail("an instance name must not be empty")
    bad = _FORBIDDEN_IN_INSTANCE.search(name)
    if bad:
        raise fail(
            f"instance name {name!r} contains {bad.group()!r}; use letters, digits, '_' or '-' "
            "(names become CSV columns 'instance.variable')"
        )
    return name


def _plain_name(name: str) -> str:
    """A single plain path component: results go to OUT/<name>/, never elsewhere."""
    bad = (
        not name
        or name in (".", "..")
        or name.startswith((".", "-", " "))
        or name.endswith((" ", "."))
        or len(name) > 120
        or re.search(r"[/\\:*?\"<>|\x00-\x1f\x7f]", name)
    )
    if bad:
        raise fail(
            f"name {name!r} must be one plain folder name (letters, digits, '_', '-', '.', "
            "spaces inside; no '/', '\\', '..', ':' or leading '.'), since results are "
            "written under --out/<name>"
        )
    return name


def _variable_ref(text: str) -> str:
    instance, dot, variable = text.partition(".")
    if not dot or not instance or not variable:
        raise fail(f"'{text}' must be written 'instance.variable'")
    _instance_name(instance)
    if re.search(r"[,\"\x00-\x1f\x7f]", variable):
        raise fail(f"variable name in '{text}' contains a comma, quote or control character")
    return text


#: a component instance (``knee``): no '.', ',', quotes, spaces or control characters
InstanceName = Annotated[str, AfterValidator(_instance_name)]
#: a name that becomes a folder (scenario, case, sweep): one plain path component
PlainName = Annotated[str, AfterValidator(_plain_name)]
#: ``instance.variable``
VariableRef = Annotated[str, AfterValidator(_variable_ref)]
#: a finite number
Real = Annotated[float, Field(allow_inf_nan=False)]
#: a finite number > 0
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
#: a start value: number, boolean or string
Value = bool | int | float | str


def _location(loc: tuple[Any, ...]) -> str:
    text = ""
    for part in loc:
        if isinstance(part, int):
            text += f"[{part}]"
        elif part == "[key]":
            continue
        elif part.startswith(("function-", "json-or-python", "lax-or-strict")) or part in (
            "str",
            "int",
            "float",
            "bool",
            "list[str]",
        ):
            continue  # pydantic's names of union branches, not the user's keys
        else:
            text += f".{part}" if text else str(part)
    return text


_TYPE_WORDS = {
    "dict_type": "must be a table",
    "model_type": "must be a table",
    "model_attributes_type": "must be a table",
    "list_type": "must be a list",
    "string_type": "must be a string",
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "bool_type": "must be true or false",
}


def _message(error: dict[str, Any]) -> str:
    kind, msg = error["type"], error["msg"]
    if kind == "missing":
        return "missing (required)"
    if kind in _TYPE_WORDS or kind == "literal_error":
        shown = repr(error.get("input"))
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        what = _TYPE_WORDS.get(kind) or msg.replace("Input should be", "must be").rstrip(".")
        return f"{what}, got {shown}"
    return msg.removeprefix("Value error, ").replace("Input should be", "must be")


def one_line(exc: ValidationError, where: str) -> str:
    """``where: path.to[1].key: what is wrong`` from the first error (and how many more)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for error in exc.errors(include_url=False):
        loc = _location(error["loc"])
        if error["type"] == "unknown_key":
            key = error["ctx"]["key"]
            loc = f"{loc}.{key}" if loc else key
        groups.setdefault(loc, []).append(error)
    loc, errors = next(iter(groups.items()))
    if len(errors) > 1 and all(e["type"] in _TYPE_WORDS for e in errors):  # a union's branches
        kinds = dict.fromkeys(_TYPE_WORDS[e["type"]].removeprefix("must be ") for e in errors)
        shown = repr(errors[0].get("input"))
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        message = f"must be {' or '.join(kinds)}, got {shown}"
    else:
        message = _message(errors[0])
    more = len(groups) - 1
    tail = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    head = f"{where}: {loc}: " if loc else f"{where}: "
    return " ".join(f"{head}{message}{tail}".split())


def validate(model: type[BaseModel], data: Any, where: str, **context: Any) -> Any:
    """``model.model_validate(data)`` or a one-line :class:`ScenarioError` naming ``where``."""
    try:
        return model.model_validate(data, context=context or None)
    except ValidationError as exc:
        raise ScenarioError(one_line(exc, where)) from None
    except RecursionError:
        raise ScenarioError(f"{where}: nested too deeply") from None


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)$")


def toml_error_line(path: Path | str, exc: tomllib.TOMLDecodeError) -> str:
    """``file:line:column: TOML syntax error: ...`` from tomllib's message."""
    message = str(exc)
    found = _TOML_POSITION.search(message)
    if found is None:  # e.g. "at end of document"
        return f"{path}: TOML syntax error: {message}"
    line, column = found.groups()
    return f"{path}:{line}:{column}: TOML syntax error: {message[: found.start()]}"


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The TOML document at ``path`` (a ``what`` file), or a one-line :class:`ScenarioError`."""
    if not path.exists():
        raise ScenarioError(f"{path}: no such {what} file")
    if not path.is_file():
        raise ScenarioError(f"{path}: not a file (a {what} file is TOML text)")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {what} file: {exc.strerror or exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(toml_error_line(path, exc)) from None
    except RecursionError:
        raise ScenarioError(f"{path}: TOML nested too deeply") from None


#: the most base steps a run may take (a bound, so step arithmetic cannot overflow)
MAX_STEPS = 10**9


def steps_in(duration: float, step: float) -> int | None:
    """``duration / step`` when it is a whole number from 1 to MAX_STEPS, else None."""
    ratio = duration / step
    if not math.isfinite(ratio) or ratio > MAX_STEPS + 0.5:
        return None
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        return None
    return n
