"""Load a scenario's FMUs: one :class:`Component` (FMU file + instantiated slave) per instance.

Also the lookups and value checks every later check uses: :func:`find_variable`,
:func:`check_value`. Errors are :class:`ScenarioError` lines naming file, instance and variable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneecosim.orchestration.guard.safe_archive import FULL
from kneecosim.orchestration.master.fmi import FmuFile, Slave, Variable
from kneecosim.orchestration.master.fmu_file import is_unreadable_fmu
from kneecosim.orchestration.master.instances import acquire
from kneecosim.orchestration.master.ports import INT_RANGES, Ports
from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError

FmuResolver = Callable[[str], Path]


@dataclass
class Component:
    """One instance of the system: its FMU, its slave, its step multiple and its ports."""

    name: str
    fmu: FmuFile
    slave: Slave
    multiple: int
    ports: Ports = field(default_factory=Ports)

    @property
    def fmi3(self) -> bool:
        """Whether the component's FMU is an FMI 3.0 one."""
        return self.fmu.fmi_version.startswith("3")


def load_components(
    scenario: Scenario, resolve_fmu: FmuResolver, files: dict[Path, FmuFile]
) -> dict[str, Component]:
    """Read each FMU once (into ``files``) and instantiate one slave per component.

    On an error the slaves made so far are freed by the caller (through ``files`` and the
    components it gets back, so pass a dict it can clean up).
    """
    sc = scenario
    from kneecosim.orchestration.guard import crash_guard

    components: dict[str, Component] = {}
    try:
        for index, comp in enumerate(sc.components.values()):
            path = fmu_path(sc, comp.name, comp.fmu, resolve_fmu)
            fmu = read_fmu(sc, comp.name, path, files)
            step = comp.step if comp.step is not None else sc.step
            multiple = max(1, round(step / sc.step))
            crash_guard.in_fmi_call(crash_guard.INSTANTIATING, index)  # named if it crashes
            try:
                slave = acquire(fmu, comp.name)  # new, or reused in a sweep worker
            except Exception as exc:  # noqa: BLE001 - fault boundary: foreign code instantiates
                if isinstance(exc, OSError) and exc.errno in FULL:  # a full temporary folder
                    raise
                raise ScenarioError(
                    f"{sc.where}: component '{comp.name}': cannot instantiate {path.name}: {exc}"
                ) from None
            components[comp.name] = Component(comp.name, fmu, slave, multiple)
        crash_guard.STEP_CELL[1] = crash_guard.IN_LOADING
    except BaseException:
        for done in components.values():
            done.slave.free()
        raise
    return components


def read_fmu(sc: Scenario, name: str, path: Path, files: dict[Path, FmuFile]) -> FmuFile:
    """Component ``name``'s FMU file read (once: ``files`` keeps it), or a one-line error."""
    if path not in files:
        try:
            files[path] = FmuFile(path)
        except Exception as exc:
            if not is_unreadable_fmu(exc):
                raise  # a bug of the master, not bad input
            reason = str(exc).removeprefix(f"{path}: ")  # an ArchiveError names it
            raise ScenarioError(
                f"{sc.where}: component '{name}': cannot read FMU {path}: {reason}"
            ) from None
    return files[path]


def fmu_path(sc: Scenario, name: str, reference: str, resolve_fmu: FmuResolver) -> Path:
    """The FMU file of component ``name`` (a path in the scenario, or a name resolved)."""
    try:
        path = sc.resolve_fmu(reference) or resolve_fmu(reference)
    except ScenarioError as exc:
        raise ScenarioError(f"{sc.where}: component '{name}': {exc}") from None
    path = Path(path).resolve()
    if not path.is_file():
        raise ScenarioError(f"{sc.where}: component '{name}': FMU file {path} does not exist")
    return path


def find_variable(
    scenario: Scenario, components: dict[str, Component], name: str, where: str
) -> tuple[Component, Variable]:
    """The component and variable of ``"instance.variable"``, or a ScenarioError saying which
    part is unknown."""
    instance, var_name = name.split(".", 1)
    comp = components.get(instance)
    if comp is None:
        raise ScenarioError(
            f"{scenario.where}: {where} '{name}': no component '{instance}' "
            f"(components: {', '.join(components)})"
        )
    var = comp.fmu.variables.get(var_name)
    if var is None:
        raise ScenarioError(
            f"{scenario.where}: {where} '{name}': FMU {comp.fmu.path.name} of instance "
            f"'{instance}' has no variable '{var_name}'"
        )
    return comp, var


def check_value(loc: str, var: Variable, value: Any) -> Any:
    """``value`` checked against ``var``'s type and declared bounds (``loc`` prefixes errors);
    returns it converted to that type (a Real's int becomes a float)."""
    if var.is_array:
        raise ScenarioError(f"{loc}: is an array of {var.size} values; set its elements in the FMU")
    if var.kind == "real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{loc}: expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise ScenarioError(f"{loc}: {value} does not fit a 64-bit float") from None
        if not math.isfinite(value):
            raise ScenarioError(f"{loc}: value {value} is not finite")
        _check_bounds(loc, var, value, "")
    elif var.kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{loc}: expected an integer, got {value!r}")
        _check_bounds(loc, var, value, "g")
        low, high = INT_RANGES.get(var.fmi_type, INT_RANGES["Integer"])  # Enumeration: 32-bit
        if not low <= value <= high:
            bits = "32-bit FMI Integer" if var.fmi_type == "Integer" else f"FMI {var.fmi_type}"
            raise ScenarioError(f"{loc}: {value} does not fit a {bits}")
    elif var.kind == "boolean":
        if not isinstance(value, bool):
            raise ScenarioError(f"{loc}: expected true or false, got {value!r}")
    elif var.kind == "string":
        if not isinstance(value, str):
            raise ScenarioError(f"{loc}: expected a string, got {value!r}")
    return value


def _check_bounds(loc: str, var: Variable, value: float, fmt: str) -> None:
    if var.min is not None and value < var.min:
        raise ScenarioError(f"{loc}: {value} is below the declared minimum {var.min:{fmt}}")
    if var.max is not None and value > var.max:
        raise ScenarioError(f"{loc}: {value} is above the declared maximum {var.max:{fmt}}")


def required(var: Variable) -> bool:
    """An input the FMU gives no usable default: no start value, or a NaN start value."""
    if var.start is None:
        return True
    if var.kind == "real":
        try:
            return not math.isfinite(float(var.start))
        except (TypeError, ValueError):
            return True
    return False
