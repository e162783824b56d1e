"""The one FMI layer of the master: load any FMI 2.0 / 3.0 co-simulation FMU through fmpy.

Everything the master does to an FMU goes through :class:`Slave`; nothing here knows what the FMU
models. FMI 2.0 calls go straight to the ctypes functions fmpy loaded (preallocated value-reference
and value buffers), which keeps the master's overhead per call small.
"""

from __future__ import annotations

import ctypes
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL, FMI_PENDING = range(6)
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

REAL_TYPES = ("Real", "Float64")  # FMI 3 Float32 is kind "float32": not connectable (no buffer)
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


MAX_MESSAGES = 200  # logger messages kept per instance
_FAULT_PREFIXES = ("[Discard]", "[Error]", "[Fatal]")
#: pythonfmu's log categories for non-OK statuses (pythonfmu.Fmi2Slave.log_categories).
PYTHONFMU_FAULT_CATEGORIES = (
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
)


class FmiError(RuntimeError):
    """An FMU call failed; carries the instance, the call and the FMI status."""

    def __init__(self, instance: str, call: str, status: int, message: str = "") -> None:
        self.instance, self.call, self.status, self.detail = instance, call, status, message
        detail = f": {message}" if message else ""
        super().__init__(
            f"FMU instance '{instance}': {call} returned {STATUS_NAMES.get(status, status)}{detail}"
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


def _kind(var: ScalarVariable) -> str:
    if getattr(var, "dimensions", None):  # an FMI 3 array: not a scalar the master can move
        return "array"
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


def _variable(var: ScalarVariable) -> Variable:
    unit = var.declaredType.unit if var.unit is None and var.declaredType is not None else var.unit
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
    )


class FmuFile:
    """An FMU archive read once: its model description and an extracted copy to instantiate."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.description: ModelDescription = fmpy.read_model_description(str(self.path))
        if self.description.coSimulation is None:
            raise ValueError(f"{self.path}: the FMU does not support co-simulation")
        self.fmi_version = self.description.fmiVersion
        self.variables: dict[str, Variable] = {
            v.name: _variable(v) for v in self.description.modelVariables
        }
        self.dependencies: dict[str, list[str] | None] = {}
        for unknown in self.description.outputs:
            deps = unknown.dependencies
            self.dependencies[unknown.variable.name] = (
                None if deps is None else [d.name for d in deps]
            )
        self._unzipdir: str | None = None

    @property
    def model_identifier(self) -> str:
        return self.description.coSimulation.modelIdentifier

    def unzip(self) -> str:
        if self._unzipdir is None:
            self._unzipdir = fmpy.extract(str(self.path))
        return self._unzipdir

    def cleanup(self) -> None:
        if self._unzipdir is not None:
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


def _hold_gil_library(unzipdir: str, identifier: str) -> ctypes.PyDLL | None:
    """For kneecosim's own Python FMUs (their loader holds ``resources/kneecosim_loader.txt``):
    the FMU library through ``ctypes.PyDLL``, whose calls keep the GIL. The loader then takes
    it back at no cost (PyGILState_Ensure in the thread that holds it) instead of the release
    and re-acquire ctypes.CDLL makes around every call. None for any other FMU."""
    if not Path(unzipdir, "resources", "kneecosim_loader.txt").is_file():
        return None
    library = Path(unzipdir, "binaries", "linux64", identifier + ".so")
    return ctypes.PyDLL(str(library)) if library.is_file() else None


class Slave:
    """One instantiated co-simulation FMU with fast, status-checked access."""

    def __init__(self, fmu: FmuFile, instance_name: str, logger: Any = None) -> None:
        self.fmu = fmu
        self.name = instance_name
        self.messages: list[str] = []
        self.worst_status = FMI_OK  # worst status an FMI call returned (decides how to free)
        unzipdir = fmu.unzip()
        kwargs = dict(
            guid=fmu.description.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=fmu.model_identifier,
            instanceName=instance_name,
        )
        self._fmi3 = fmu.fmi_version.startswith("3")
        if self._fmi3:
            from fmpy.fmi3 import FMU3Slave

            self._slave = FMU3Slave(**kwargs)
            self._instantiate(loggingOn=True, logMessage=self._fmi3_logger)
        else:
            from fmpy.fmi2 import (
                FMU2Slave,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            self._slave = FMU2Slave(**kwargs)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = fmi2CallbackLoggerTYPE(self._fmi2_logger)
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            try:  # formats the FMU's printf-style messages; optional in fmpy
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(callbacks))
            except Exception:  # noqa: BLE001 - unformatted messages are still messages
                pass
            self._callbacks = callbacks
            # loggingOn: without it pythonfmu forwards no message at all, not even the Fatal one.
            self._instantiate(callbacks=callbacks, loggingOn=True)
            if (fmu.description.generationTool or "").startswith("PythonFMU"):
                # Keep its OK-level chatter out; "" is the category of pythonfmu's own errors.
                self._slave.setDebugLogging(True, [*PYTHONFMU_FAULT_CATEGORIES, ""])
            fns = self._slave._functions
            self._component = self._slave.component
            self._get_real = fns["fmi2GetReal"]
            self._set_real = fns["fmi2SetReal"]
            self._do_step = fns["fmi2DoStep"]
            fast = _hold_gil_library(unzipdir, fmu.model_identifier)
            if fast is not None:  # the same functions of the same library, GIL kept
                for name in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"):
                    fn = getattr(fast, name)
                    fn.argtypes, fn.restype = fns[name].argtypes, ctypes.c_int
                self._get_real = fast.fmi2GetReal
                self._set_real = fast.fmi2SetReal
                self._do_step = fast.fmi2DoStep
        self._freed = False

    def _instantiate(self, **kwargs: Any) -> None:
        try:
            self._slave.instantiate(**kwargs)
        except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception
            detail = self.fault_message()
            raise RuntimeError(f"{exc}{': ' + detail if detail else ''}") from None

    # -- logging ---------------------------------------------------------------------------
    def _log(self, status: int, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace").strip() if message else ""
        self.messages.append(f"[{STATUS_NAMES.get(status, status)}] {text}")
        if len(self.messages) > MAX_MESSAGES:  # a chatty FMU must not fill the memory
            del self.messages[: MAX_MESSAGES // 2]

    def _fmi2_logger(self, component, instance, status, category, message) -> None:
        self._log(status, message)

    def _fmi3_logger(self, env, status, category, message) -> None:
        self._log(status, message)

    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""

    def fault_message(self) -> str:
        """The FMU's newest Discard/Error/Fatal message (else its newest message), one line."""
        for text in reversed(self.messages):
            if text.startswith(_FAULT_PREFIXES):
                break
        else:
            text = self.last_message()
        return " ".join(text.split())

    def _check(self, call: str, status: int) -> None:
        if status > FMI_WARNING:
            self.worst_status = max(self.worst_status, status)
            raise FmiError(self.name, call, status, self.fault_message())

    def _guard(self, call: str, fn, *args):
        try:
            return fn(*args)
        except fmpy.fmi1.FMICallException as exc:
            self.worst_status = max(self.worst_status, exc.status)
            raise FmiError(self.name, call, exc.status, self.fault_message()) from None

    # -- life cycle ------------------------------------------------------------------------
    def setup(self, start_time: float, stop_time: float) -> None:
        if self._fmi3:
            self._guard(
                "enterInitializationMode",
                self._slave.enterInitializationMode,
                None,
                start_time,
                stop_time,
            )
        else:
            self._guard("setupExperiment", self._slave.setupExperiment, None, start_time, stop_time)
            self._guard("enterInitializationMode", self._slave.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._guard("exitInitializationMode", self._slave.exitInitializationMode)

    def free(self) -> None:
        """Terminate and free the instance, as far as the FMI state machine allows.

        After Error only fmi2FreeInstance is allowed; after Fatal no call at all (FMI 2.0
        section 2.1.3), so such an instance is left to the end of the process. (pythonfmu has
        already released the Python object then; freeing it again would touch freed memory.)
        """
        if self._freed:
            return
        self._freed = True
        if self.worst_status >= FMI_FATAL:
            return
        try:
            if self.worst_status < FMI_ERROR:
                self._slave.terminate()
        except Exception:  # noqa: BLE001 - freeing must go on whatever the FMU says
            pass
        try:
            self._slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass

    # -- values ----------------------------------------------------------------------------
    def real_buffer(self, vrs: list[int]) -> RealBuffer:
        return RealBuffer(vrs)

    def raw_fmi2(self) -> tuple | None:
        """(component, fmi2SetReal, fmi2GetReal, fmi2DoStep, check) for the master's hot loop,
        or None for an FMI 3 slave; ``check(call, status)`` raises the FmiError of a bad status."""
        if self._fmi3:
            return None
        return self._component, self._set_real, self._get_real, self._do_step, self._check

    def get_reals(self, buf: RealBuffer) -> None:
        """Fill buf.values with the current values of buf's value references."""
        if self._fmi3:
            buf.values[:] = self._guard("getFloat64", self._slave.getFloat64, list(buf.vrs))
            return
        status = self._get_real(self._component, buf.vrs, buf.n, buf.values)
        if status > FMI_WARNING:
            self._check("fmi2GetReal", status)

    def set_reals(self, buf: RealBuffer) -> None:
        if self._fmi3:
            self._guard("setFloat64", self._slave.setFloat64, list(buf.vrs), list(buf.values))
            return
        status = self._set_real(self._component, buf.vrs, buf.n, buf.values)
        if status > FMI_WARNING:
            self._check("fmi2SetReal", status)

    def do_step(self, t: float, h: float) -> None:
        if self._fmi3:
            # (eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime); with
            # eventModeUsed and earlyReturnAllowed false only terminateSimulation can matter.
            result = self._guard("fmi3DoStep", self._slave.doStep, t, h)
            if result and result[1]:
                raise FmiError(
                    self.name,
                    "fmi3DoStep",
                    FMI_DISCARD,
                    f"the FMU asked to terminate the simulation at t={t + h:.6g} s "
                    f"{self.fault_message()}".strip(),
                )
            return
        status = self._do_step(self._component, t, h, 1)
        if status > FMI_WARNING:
            self._check("fmi2DoStep", status)

    def set_value(self, var: Variable, value: Any) -> None:
        """Set one variable of any type (start values, events, overrides)."""
        s = self._slave
        if var.kind == "real":
            fn = s.setFloat64 if self._fmi3 else s.setReal
            self._guard("setReal", fn, [var.vr], [float(value)])
        elif var.kind == "integer":
            fn = getattr(s, f"set{self._int_type(var)}") if self._fmi3 else s.setInteger
            self._guard("setInteger", fn, [var.vr], [int(value)])
        elif var.kind == "boolean":
            self._guard("setBoolean", s.setBoolean, [var.vr], [bool(value)])
        elif var.kind == "string":
            self._guard("setString", s.setString, [var.vr], [str(value)])
        else:
            raise ValueError(f"variable '{var.name}' has unsupported type {var.kind}")

    def get_value(self, var: Variable) -> Any:
        s = self._slave
        if var.kind == "real":
            fn = s.getFloat64 if self._fmi3 else s.getReal
            return self._guard("getReal", fn, [var.vr])[0]
        if var.kind == "integer":
            fn = getattr(s, f"get{self._int_type(var)}") if self._fmi3 else s.getInteger
            return self._guard("getInteger", fn, [var.vr])[0]
        if var.kind == "boolean":
            return bool(self._guard("getBoolean", s.getBoolean, [var.vr])[0])
        if var.kind == "string":
            value = self._guard("getString", s.getString, [var.vr])[0]
            return value.decode("utf-8") if isinstance(value, bytes) else value
        raise ValueError(f"variable '{var.name}' has unsupported type {var.kind}")

    @staticmethod
    def _int_type(var: Variable) -> str:
        """fmpy's FMI 3 accessor suffix for an integer variable (enumerations are Int64)."""
        return "Int64" if var.fmi_type == "Enumeration" else var.fmi_type

    # -- FMU state (rollback); FMI 2 spells it FMUstate, FMI 3 FMUState ----------------------
    def get_state(self) -> Any:
        if self._fmi3:
            return self._guard("fmi3GetFMUState", self._slave.getFMUState)
        return self._guard("getFMUstate", self._slave.getFMUstate)

    def set_state(self, state: Any) -> None:
        if self._fmi3:
            self._guard("fmi3SetFMUState", self._slave.setFMUState, state)
            return
        self._guard("setFMUstate", self._slave.setFMUstate, state)

    def free_state(self, state: Any) -> None:
        if self._fmi3:
            self._guard("fmi3FreeFMUState", self._slave.freeFMUState, state)
            return
        self._guard("freeFMUstate", self._slave.freeFMUstate, state)


class RealBuffer:
    """Preallocated ctypes arrays for a fixed list of Real value references."""

    __slots__ = ("vrs", "values", "n")

    def __init__(self, vrs: list[int]) -> None:
        self.n = len(vrs)
        self.vrs = (ctypes.c_uint32 * self.n)(*vrs)
        self.values = (ctypes.c_double * self.n)()
