"""``--params FILE``: start values for a scenario's components, e.g. written by ``identify``.

The file is TOML of ``"instance.variable" = value`` lines, or ``[instance]`` tables of
``variable = value``::

    "knee.J" = 0.1682
    [estimator]
    "muscle_1.f_max" = 1200.0     # a dotted variable name, quoted
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field, RootModel

from kneecosim.orchestration.scenario.base import (
    InstanceName,
    ScenarioError,
    Value,
    read_toml,
    validate,
)
from kneecosim.orchestration.scenario.schema import Scenario


class ParamsFile(RootModel[dict[InstanceName, dict[str, Value]]]):
    """A ``--params`` file: ``"instance.variable" = value`` or ``[instance] variable = value``."""

    root: dict[InstanceName, dict[str, Value]] = Field(
        description='``"instance.variable" = value`` lines or ``[instance]`` tables'
    )


def _flatten(data: dict[str, Any]) -> dict[str, Any]:
    """``{"knee": {"J": 1}}`` and ``{"knee.J": 1}`` (a quoted dotted key) both -> ``knee.J``."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            for variable, v in value.items():
                flat[f"{key}.{variable}"] = v
        else:
            flat[key] = value
    return flat


def load_params_file(path: Path, scenario: Scenario) -> dict[str, Any]:
    """The start values of ``path`` for components of ``scenario``; one-line ScenarioError."""
    where = f"--params {path}"
    data = read_toml(Path(path), "parameter")
    # quoted "instance.variable" keys: split before validating the instance names
    nested: dict[str, Any] = {}
    for key, value in data.items():
        instance, dot, variable = key.partition(".")
        if dot and not isinstance(value, dict):
            nested.setdefault(instance, {})
            if not isinstance(nested[instance], dict):
                raise ScenarioError(f"{where}: {key}: given twice")
            nested[instance][variable] = value
        elif isinstance(value, dict):
            nested.setdefault(key, {}).update(value)
        else:
            nested[key] = value
    for key, value in nested.items():
        if not isinstance(value, dict):
            raise ScenarioError(
                f"{where}: {key}: write 'instance.variable' = value or an [instance] table"
            )
    validated = validate(ParamsFile, nested, where).root
    flat = _flatten(validated)
    for key in flat:
        instance = key.split(".", 1)[0]
        if instance not in scenario.components:
            raise ScenarioError(
                f"{where}: {key}: not 'instance.variable' of a component of "
                f"{scenario.where} (components: {', '.join(scenario.components)})"
            )
    return flat
