"""The one FMI layer of the master: load any FMI 2.0 / 3.0 co-simulation FMU through fmpy.

Everything the master does to an FMU goes through :class:`Slave`; nothing here knows what the FMU
models. FMI 2.0 calls go straight to the ctypes functions fmpy loaded (preallocated value-reference
and value buffers), which keeps the master's overhead per call small.
"""

from __future__ import annotations

import ctypes
import math
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

import fmpy

from kneecosim.orchestration.master.fmu_file import (  # noqa: F401 - the FMI layer's names, in one place
    INTEGER_TYPES,
    REAL_TYPES,
    AssumedFeedthrough,
    FmuFile,
    Variable,
)

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL, FMI_PENDING = range(6)
FMI2_TRUE = ctypes.c_int(1)  # fmi2Boolean true, as the untyped hot-path calls take it
STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}

MAX_MESSAGES = 200  # logger messages kept per instance
_FAULT_PREFIXES = ("[Discard]", "[Error]", "[Fatal]")
#: pythonfmu's log categories for non-OK statuses (pythonfmu.Fmi2Slave.log_categories).
PYTHONFMU_FAULT_CATEGORIES = (
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
)


#: fmpy's accessor suffix (``get<suffix>`` / ``set<suffix>``) of each FMI type, per FMI version.
FMI2_ACCESSORS = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}
FMI3_ACCESSORS = {
    **{t: t for t in ("Float64", "Float32", *INTEGER_TYPES[1:], "Boolean", "String", "Binary")},
    "Enumeration": "Int64",
}


class TerminationRequest(Exception):
    """An FMU asked to end the simulation (FMI 2 fmi2Terminated, FMI 3 terminateSimulation).

    Not a failure: the master ends the run normally at ``sim_time``, the time the instance
    reached.
    """

    def __init__(self, instance: str, sim_time: float) -> None:
        self.instance, self.sim_time = instance, sim_time
        super().__init__(f"terminated by instance {instance} at t={sim_time:.6g} s")


class FmiError(RuntimeError):
    """An FMU call failed; carries the instance, the call and the FMI status."""

    def __init__(self, instance: str, call: str, status: int, message: str = "") -> None:
        self.instance, self.call, self.status, self.detail = instance, call, status, message
        detail = f": {message}" if message else ""
        super().__init__(
            f"FMU instance '{instance}': {call} returned {STATUS_NAMES.get(status, status)}{detail}"
        )


def _hold_gil_library(unzipdir: str, identifier: str) -> ctypes.PyDLL | None:
    """For kneecosim's own Python FMUs (their loader holds ``resources/kneecosim_loader.txt``):
    the FMU library through ``ctypes.PyDLL``, whose calls keep the GIL. The loader then takes
    it back at no cost (PyGILState_Ensure in the thread that holds it) instead of the release
    and re-acquire ctypes.CDLL makes around every call. None for any other FMU."""
    if not Path(unzipdir, "resources", "kneecosim_loader.txt").is_file():
        return None
    library = Path(unzipdir, "binaries", "linux64", identifier + ".so")
    return ctypes.PyDLL(str(library)) if library.is_file() else None


def _untyped(library: ctypes.CDLL, name: str) -> Any:
    """A new function object for ``name`` of ``library`` (returning an FMI status), without
    argtypes: the caller passes ctypes objects of the FMI types (see :meth:`Slave.raw_fmi2`)."""
    fn = library[name]  # __getitem__: a new object, not fmpy's typed attribute
    fn.restype = ctypes.c_int
    return fn


#: Live slaves by instance name (weak), for routing messages of a shared logger.
_SLAVES_BY_NAME: dict[str, weakref.ref] = {}


def _route_fmi2_message(component, instance, status, category, message) -> None:
    """The one FMI 2.0 logger of every Slave: the message goes to the live slave it names (else
    to the newest live slave, as before), else it is printed as fmpy prints it."""
    name = instance.decode("utf-8", "replace") if isinstance(instance, bytes) else None
    ref = _SLAVES_BY_NAME.get(name) if name else None
    target = ref() if ref is not None else None
    if target is None and _NEWEST_SLAVE is not None:
        target = _NEWEST_SLAVE()
    if target is not None:
        target._log(status, message)
    else:
        from fmpy.fmi1 import printLogMessage

        printLogMessage(component, instance, status, category, message or b"")


_FMI2_LOGGER: Any = None  # the ctypes callback of _route_fmi2_message, made once
_NEWEST_SLAVE: weakref.ref | None = None


def _fmi2_logger() -> Any:
    """fmpy's logger proxy (fmpy.logging.addLoggerProxy) keeps ONE process-wide pointer to the
    last logger given to it, also for the FMUs fmpy instantiates later. A callback per Slave was
    freed with its Slave and left that pointer dangling: fmpy.simulate_fmu in the same process
    then crashed (SIGSEGV) at the FMU's first message. This one lives as long as the module."""
    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_route_fmi2_message)
    return _FMI2_LOGGER


class Slave:
    """One instantiated co-simulation FMU with fast, status-checked access."""

    def __init__(self, fmu: FmuFile, instance_name: str, logger: Any = None) -> None:
        self.fmu = fmu
        self.name = instance_name
        self.messages: list[str] = []
        _SLAVES_BY_NAME[instance_name] = weakref.ref(self)
        global _NEWEST_SLAVE
        _NEWEST_SLAVE = _SLAVES_BY_NAME[instance_name]
        self.worst_status = FMI_OK  # worst status an FMI call returned (decides how to free)
        unzipdir = fmu.unzip()
        kwargs = dict(
            guid=fmu.description.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=fmu.model_identifier,
            instanceName=instance_name,
        )
        self._fmi3 = fmu.fmi_version.startswith("3")
        self._pythonfmu = (fmu.description.generationTool or "").startswith("PythonFMU")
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
            )

            self._slave = FMU2Slave(**kwargs)
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = _fmi2_logger()
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
            try:  # formats the FMU's printf-style messages; optional in fmpy
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(callbacks))
            except ImportError:  # deliberate: unformatted messages are still messages
                pass
            self._callbacks = callbacks
            # loggingOn: without it pythonfmu forwards no message at all, not even the Fatal one.
            self._instantiate(callbacks=callbacks, loggingOn=True)
            if self._pythonfmu:
                # Keep its OK-level chatter out; "" is the category of pythonfmu's own errors.
                self._slave.setDebugLogging(True, [*PYTHONFMU_FAULT_CATEGORIES, ""])
            # The hot path calls the FMU's functions without ctypes argtypes: the arguments are
            # ctypes objects already (c_void_p component, c_uint32 / c_double arrays, c_size_t
            # counts, c_double times), which ctypes passes as they are. With argtypes, ctypes
            # converts every argument on every call (from_param): that conversion cost more
            # than the call itself (0.76 against 0.34 us for an fmi2GetReal of 2 values).
            library = _hold_gil_library(unzipdir, fmu.model_identifier) or self._slave.dll
            self._component = ctypes.c_void_p(self._slave.component)
            self._get_real = _untyped(library, "fmi2GetReal")
            self._set_real = _untyped(library, "fmi2SetReal")
            self._do_step = _untyped(library, "fmi2DoStep")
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

    def free(self, entering: Callable[[int], None] | None = None) -> None:
        """Terminate and free the instance, as far as the FMI state machine allows
        (``entering(call)`` is told each call first: 2 fmi2Terminate, 3 fmi2FreeInstance).

        After Error only fmi2FreeInstance is allowed; after Fatal no call at all (FMI 2.0
        section 2.1.3), so such an instance is left to the end of the process. (pythonfmu has
        already released the Python object then; freeing it again would touch freed memory.)
        """
        if self._freed:
            return
        self._freed = True
        if self.worst_status >= FMI_FATAL:
            return
        from fmpy.fmi1 import FMICallException

        try:
            if self.worst_status < FMI_ERROR:
                if entering is not None:
                    entering(2)
                self._slave.terminate()
        except FMICallException:  # deliberate: freeing goes on whatever status the FMU gives
            pass
        if entering is not None:
            entering(3)
        self._slave.freeInstance()  # returns nothing: no status to check

    def reset(self) -> bool:
        """Terminate and reset the instance (fmi2Reset / fmi3Reset: back to the state of a new
        instance, every variable at its start value) to reuse it; False, leaving it as it is,
        when it cannot be reused (freed, after an Error, or a call that fails)."""
        if self._freed or self.worst_status > FMI_WARNING:
            return False
        from fmpy.fmi1 import FMICallException

        try:
            self._slave.terminate()
            self._slave.reset()
        except FMICallException:
            return False
        self.messages.clear()
        return True

    def reused(self, fmu: FmuFile) -> None:
        """Taken again (after :meth:`reset`) for a new system reading ``fmu``, the same file."""
        global _NEWEST_SLAVE
        self.fmu = fmu
        self.messages.clear()
        _SLAVES_BY_NAME[self.name] = _NEWEST_SLAVE = weakref.ref(self)

    # -- values ----------------------------------------------------------------------------
    def real_buffer(self, vrs: list[int]) -> RealBuffer:
        return RealBuffer(vrs)

    def raw_fmi2(self) -> tuple | None:
        """(component, fmi2SetReal, fmi2GetReal, fmi2DoStep, check) for the master's hot loop,
        or None for an FMI 3 slave; ``check(call, status)`` raises the FmiError of a bad status.

        The functions have no ctypes argtypes: pass ctypes objects of the FMI types, as
        ``get_real(component, buf.vrs, buf.count, buf.values)`` and
        ``do_step(component, ctypes.c_double(t), ctypes.c_double(h), FMI2_TRUE)`` (a plain
        Python float or int would be passed as a C int)."""
        if self._fmi3:
            return None
        return self._component, self._set_real, self._get_real, self._do_step, self._check

    def get_reals(self, buf: RealBuffer) -> None:
        """Fill buf.values with the current values of buf's value references."""
        if self._fmi3:
            buf.values[:] = self._guard("getFloat64", self._slave.getFloat64, list(buf.vrs))
            return
        status = self._get_real(self._component, buf.vrs, buf.count, buf.values)
        if status > FMI_WARNING:
            self._check("fmi2GetReal", status)

    def set_reals(self, buf: RealBuffer) -> None:
        if self._fmi3:
            self._guard("setFloat64", self._slave.setFloat64, list(buf.vrs), list(buf.values))
            return
        status = self._set_real(self._component, buf.vrs, buf.count, buf.values)
        if status > FMI_WARNING:
            self._check("fmi2SetReal", status)

    def do_step(self, t: float, h: float) -> None:
        """One communication step from ``t`` to ``t + h``.

        Raises :class:`TerminationRequest` when the FMU asks to end the simulation (FMI 3
        terminateSimulation; FMI 2 fmi2Discard with fmi2Terminated), :class:`FmiError` when the
        step fails.
        """
        if self._fmi3:
            # (eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime); with
            # eventModeUsed and earlyReturnAllowed false only terminateSimulation can matter.
            result = self._guard("fmi3DoStep", self._slave.doStep, t, h)
            if result and result[1]:
                raise TerminationRequest(self.name, t + h)
            return
        status = self._do_step(self._component, ctypes.c_double(t), ctypes.c_double(h), FMI2_TRUE)
        if status > FMI_WARNING:
            self.step_failed(status, t)

    def step_failed(self, status: int, t: float) -> None:
        """Raise what an FMI 2 fmi2DoStep ``status`` above Warning from ``t`` means: the FMU's
        request to terminate (Discard with fmi2Terminated true) or an :class:`FmiError`."""
        error = FmiError(self.name, "fmi2DoStep", status, self.fault_message())
        if status == FMI_DISCARD and not self._fmi3:
            ended = self._terminated_at()
            if ended is not None:
                raise TerminationRequest(self.name, ended if ended > t else t)
        self.worst_status = max(self.worst_status, status)
        raise error

    def _terminated_at(self) -> float | None:
        """After an FMI 2 Discard: fmi2LastSuccessfulTime if fmi2Terminated is true, else None.

        An FMU that implements neither status function (many return fmi2Error) did not ask to
        terminate: the Discard stays a failure. So does a PythonFMU one: its runtime (cppfmu)
        answers fmi2Terminated = true after every step its slave failed, so the answer does not
        tell a request from a fault.
        """
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

        if self._pythonfmu:
            return None
        try:
            if not self._slave.getBooleanStatus(fmi2Terminated):
                return None
        except FMICallException:
            return None
        try:
            return float(self._slave.getRealStatus(fmi2LastSuccessfulTime))
        except FMICallException:
            return -math.inf  # terminated, time unknown: the start of the step

    def _accessor(self, var_type: str) -> str:
        table = FMI3_ACCESSORS if self._fmi3 else FMI2_ACCESSORS
        try:
            return table[var_type]
        except KeyError:
            raise ValueError(
                f"FMI {self.fmu.fmi_version} type {var_type} has no value access"
            ) from None

    def get_values(self, var_type: str, vrs: list[int], n_values: int | None = None) -> list:
        """Values of ``vrs`` of one FMI type (strings decoded); ``n_values`` for FMI 3 arrays."""
        suffix = self._accessor(var_type)
        fn = getattr(self._slave, f"get{suffix}")
        if self._fmi3:
            values = self._guard(f"fmi3Get{suffix}", fn, list(vrs), n_values)
        else:
            values = self._guard(f"fmi2Get{suffix}", fn, list(vrs))
        if suffix == "String":
            return [v.decode("utf-8") if isinstance(v, bytes) else v for v in values]
        if suffix == "Boolean":
            return [bool(v) for v in values]
        return list(values)

    def set_values(self, var_type: str, vrs: list[int], values: list) -> None:
        """Set ``vrs`` of one FMI type to ``values`` (fmpy encodes strings as UTF-8)."""
        suffix = self._accessor(var_type)
        prefix = "fmi3Set" if self._fmi3 else "fmi2Set"
        self._guard(f"{prefix}{suffix}", getattr(self._slave, f"set{suffix}"), list(vrs), values)

    def set_value(self, var: Variable, value: Any) -> None:
        """Set one scalar variable of any type (start values, events, overrides)."""
        if var.kind == "real":
            value = float(value)
        elif var.kind == "integer":
            value = int(value)
        elif var.kind == "boolean":
            value = bool(value)
        elif var.kind == "string":
            value = str(value)
        else:
            raise ValueError(f"variable '{var.name}' has unsupported type {var.kind}")
        self.set_values(var.fmi_type, [var.vr], [value])

    def get_value(self, var: Variable) -> Any:
        """The value of one scalar variable of any type."""
        if var.kind not in ("real", "integer", "boolean", "string"):
            raise ValueError(f"variable '{var.name}' has unsupported type {var.kind}")
        return self.get_values(var.fmi_type, [var.vr])[0]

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
    """Preallocated ctypes arrays for a fixed list of Real value references.

    ``view`` is a memoryview of ``values`` (the same memory): reading, writing and summing it
    from Python is several times faster than through the ctypes array. ``count`` is ``n`` as
    a ``c_size_t``, as the untyped FMI calls of the hot path take it.
    """

    __slots__ = ("vrs", "values", "n", "count", "view")

    def __init__(self, vrs: list[int]) -> None:
        self.n = len(vrs)
        self.count = ctypes.c_size_t(self.n)
        self.vrs = (ctypes.c_uint32 * self.n)(*vrs)
        self.values = (ctypes.c_double * self.n)()
        self.view = as_view(self.values)


def as_view(values: Any) -> Any:
    """A memoryview of doubles on a ctypes double array; anything else (a list) as it is."""
    if isinstance(values, ctypes.Array):
        return memoryview(values).cast("B").cast("d")
    return values
