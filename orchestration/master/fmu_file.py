"""FMU files: the model description read once (:class:`FmuFile`), and what the master needs to
know of each variable (:class:`Variable`: type, causality, bounds, array size).

Within one process an FMU file is read and extracted once: runs that open the same file again
(same path, size, modification time and inode; a rebuilt file is a new one) reuse its parsed
model description and its extracted folder. A folder no run uses any more stays in a small pool
(:data:`IDLE_FOLDERS`) and is removed when evicted, by :func:`remove_extracted` or at exit.
"""

from __future__ import annotations

import atexit
import os
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable, ValidationError
from lxml import etree

from kneecosim.orchestration.guard.safe_archive import check_archive, extract_archive

REAL_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = (
    "Integer",
    "Int8",
    "UInt8",
    "Int16",
    "UInt16",
    "Int32",
    "UInt32",
    "Int64",
    "UInt64",
)


@dataclass(frozen=True)
class Variable:
    """What the master needs to know of one model variable."""

    name: str
    vr: int
    kind: str  # "real" | "integer" | "boolean" | "string"
    causality: str
    variability: str
    unit: str | None
    start: Any
    min: float | None
    max: float | None
    description: str | None
    fmi_type: str = "Real"  # the type element: Real/Integer/... (FMI 2), Float64/Int32/... (FMI 3)
    size: int = 1  # number of elements: 1 for a scalar, the product of the dimensions of an array
    is_array: bool = False  # an FMI 3 array (recorded element-wise as name[1], name[2], ...)


def _kind(var: ScalarVariable) -> str:
    if var.type in REAL_TYPES:
        return "real"
    if var.type in INTEGER_TYPES or var.type == "Enumeration":
        return "integer"
    if var.type == "Boolean":
        return "boolean"
    if var.type == "String":
        return "string"
    return var.type.lower()


def _to_float(value: Any) -> float | None:
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def _array_size(var: ScalarVariable, by_vr: dict[int, ScalarVariable]) -> int:
    """Number of elements of an FMI 3 array: the product of its dimensions, each a fixed
    ``start`` or the start value of a structural parameter."""
    size = 1
    for dim in var.dimensions:
        if dim.start is not None:
            size *= int(dim.start)
        else:
            size *= int(by_vr[dim.valueReference].start)
    return size


def _variable(var: ScalarVariable, by_vr: dict[int, ScalarVariable]) -> Variable:
    unit = var.declaredType.unit if var.unit is None and var.declaredType is not None else var.unit
    dims = getattr(var, "dimensions", None)
    return Variable(
        name=var.name,
        vr=var.valueReference,
        kind=_kind(var),
        causality=var.causality or "local",
        variability=var.variability or "continuous",
        unit=unit,
        start=var.start,
        min=_to_float(var.min),
        max=_to_float(var.max),
        description=var.description,
        fmi_type=var.type,
        size=_array_size(var, by_vr) if dims else 1,
        is_array=bool(dims),
    )


#: Extracted folders kept for reuse while no run uses them (per process).
IDLE_FOLDERS = 16
_PARSED: dict[tuple, tuple[ModelDescription, dict[str, Variable], dict]] = {}
_FOLDERS: dict[tuple, list] = {}  # file identity -> [folder, number of FmuFiles using it]


def _identity(path: Path) -> tuple:
    st = os.stat(path)
    return (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)


def remove_extracted() -> None:
    """Remove every extracted folder of this process (also run at exit)."""
    for folder, _ in _FOLDERS.values():
        shutil.rmtree(folder, ignore_errors=True)
    _FOLDERS.clear()


atexit.register(remove_extracted)


def _evict_idle() -> None:
    idle = [key for key, (_, users) in _FOLDERS.items() if users == 0]
    for key in idle[: max(0, len(idle) - IDLE_FOLDERS)]:  # oldest first (insertion order)
        shutil.rmtree(_FOLDERS.pop(key)[0], ignore_errors=True)


class FmuFile:
    """An FMU archive read once: its model description and an extracted copy to instantiate."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._key = _identity(self.path)
        self._unzipdir: str | None = None
        parsed = _PARSED.get(self._key)
        if parsed is not None:
            self.description, variables, dependencies = parsed
            self.fmi_version = self.description.fmiVersion
            self.variables, self.dependencies = dict(variables), dict(dependencies)
            return
        check_archive(self.path)  # bounded before fmpy inflates modelDescription.xml
        self.description: ModelDescription = fmpy.read_model_description(str(self.path))
        if str(self.description.fmiVersion).startswith("1."):
            raise ValueError(
                f"FMI {self.description.fmiVersion} is not supported (FMI 2.0 and 3.0 "
                "co-simulation FMUs are)"
            )
        if self.description.coSimulation is None:
            raise ValueError(f"{self.path}: the FMU does not support co-simulation")
        self.fmi_version = self.description.fmiVersion
        by_vr = {v.valueReference: v for v in self.description.modelVariables}
        self.variables: dict[str, Variable] = {
            v.name: _variable(v, by_vr) for v in self.description.modelVariables
        }
        self.dependencies: dict[str, list[str] | None] = {}
        for unknown in self.description.outputs:
            deps = unknown.dependencies
            self.dependencies[unknown.variable.name] = (
                None if deps is None else [d.name for d in deps]
            )
        _PARSED[self._key] = (self.description, dict(self.variables), dict(self.dependencies))

    @property
    def model_identifier(self) -> str:
        """The FMU's co-simulation model identifier (its binary's name)."""
        return self.description.coSimulation.modelIdentifier

    def unzip(self) -> str:
        """The extracted folder (shared by every FmuFile of the same file in this process)."""
        if self._unzipdir is None:
            entry = _FOLDERS.get(self._key)
            if entry is None or not os.path.isdir(entry[0]):
                folder = str(extract_archive(self.path, prefix="kneecosim_fmu_"))
                entry = _FOLDERS[self._key] = [folder, 0]
            entry[1] += 1
            self._unzipdir = entry[0]
        return self._unzipdir

    def cleanup(self) -> None:
        """Release the extracted folder (kept for reuse while idle, see :data:`IDLE_FOLDERS`)."""
        if self._unzipdir is not None:
            entry = _FOLDERS.get(self._key)
            if entry is not None and entry[0] == self._unzipdir:
                entry[1] = max(0, entry[1] - 1)
                _evict_idle()
            else:
                shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def feedthrough(self, output: str) -> list[str]:
        """Inputs an output depends on directly. If the FMU does not say (no ``dependencies``
        in ModelStructure), all its inputs, as an :class:`AssumedFeedthrough` list."""
        deps = self.dependencies.get(output)
        if deps is None:
            return AssumedFeedthrough(
                n for n, v in self.variables.items() if v.causality == "input"
            )
        return [d for d in deps if self.variables.get(d) and self.variables[d].causality == "input"]


class AssumedFeedthrough(list):
    """Feedthrough the FMU did not declare, assumed to be total (``declared`` is False)."""

    declared = False


#: What :class:`FmuFile` raises for a file that is not a readable FMU: an archive refused
#: (safe_archive's ArchiveError, a ValueError) or not a zip (BadZipFile, OSError), a model
#: description fmpy rejects (ValidationError, lxml's parse errors, KeyError for a missing member)
#: or one kneecosim cannot run (ValueError).
_UNREADABLE = (
    OSError,
    zipfile.BadZipFile,
    ValidationError,
    etree.LxmlError,
    KeyError,
    ValueError,
)


def is_unreadable_fmu(exc: BaseException) -> bool:
    """Whether an exception from :class:`FmuFile` means the file is not a readable FMU.

    Such a file is bad input (exit status 2); any other exception is a bug of the master and
    must not be reported as bad input.

    Parameters
    ----------
    exc : BaseException
        What ``FmuFile(path)`` raised.

    Returns
    -------
    bool
        True for the errors of a broken or unsupported file; fmpy also raises a bare
        ``Exception`` (that class exactly, no subclass) for an unsupported model description.
    """
    return isinstance(exc, _UNREADABLE) or type(exc) is Exception
