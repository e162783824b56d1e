"""Shared machinery of the pythonfmu adapters: declared variables, guarded hooks, whole-state save.

An adapter lists its interface once, as :class:`Var` declarations (name, causality, start, SI
unit, description, bounds, direct-feedthrough dependencies). The same list registers the pythonfmu
variables and, at build time, completes the modelDescription.xml (units, bounds, dependencies), so
the two cannot drift. Physics stays in ``kneecosim.models``; an adapter holds state and calls it.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

DIMENSIONLESS = "1"


@dataclass(frozen=True)
class Var:
    """One FMU variable as declared by an adapter (SI units; "1" declares it dimensionless)."""

    name: str
    causality: str  # "parameter" | "input" | "output"
    start: float | int | bool | str
    unit: str = DIMENSIONLESS
    description: str = ""
    min: float | None = None
    max: float | None = None
    tunable: bool = False  # parameters only: may change between steps
    depends_on: tuple[str, ...] = ()  # outputs only: inputs it depends on directly

    @property
    def kind(self) -> str:
        if isinstance(self.start, bool):
            return "boolean"
        if isinstance(self.start, int):
            return "integer"
        if isinstance(self.start, str):
            return "string"
        return "real"

    @property
    def variability(self) -> str:
        if self.causality == "parameter":
            return "tunable" if self.tunable else "fixed"
        return "continuous" if self.kind == "real" else "discrete"


_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "continuous": Fmi2Variability.continuous,
    "discrete": Fmi2Variability.discrete,
}
_PYTHONFMU_TYPE = {"real": Real, "integer": Integer, "boolean": Boolean, "string": String}


def _pythonfmu_variable(var: Var) -> Any:
    cls = _PYTHONFMU_TYPE[var.kind]
    kwargs: dict[str, Any] = dict(
        causality=_CAUSALITY[var.causality],
        variability=_VARIABILITY[var.variability],
        description=var.description or None,
    )
    if var.causality == "output":
        kwargs["initial"] = Fmi2Initial.calculated  # computed at exitInitializationMode
    return cls(var.name, **kwargs)


class BlockAdapter(Fmi2Slave):
    """Base of every kneecosim FMU: declare ``VARIABLES``, implement ``setup`` and ``advance``."""

    VARIABLES: ClassVar[tuple[Var, ...]] = ()
    MODEL_DESCRIPTION: ClassVar[str] = ""
    author = "kneecosim"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.description = self.MODEL_DESCRIPTION
        for var in self.VARIABLES:
            setattr(self, var.name, var.start)
            self.register_variable(_pythonfmu_variable(var))
        self._initialized = False
        self._setup_key: tuple[Any, ...] = ()
        self._outputs = tuple(v.name for v in self.VARIABLES if v.causality == "output")
        self._inputs = tuple(v.name for v in self.VARIABLES if v.causality == "input")

    # -- hooks for adapters ----------------------------------------------------------------
    def setup(self) -> None:
        """Build the model objects from the parameters (called at exitInitializationMode)."""

    def initial_outputs(self) -> None:
        """Set the outputs from parameters and inputs before the first step."""

    def advance(self, t: float, h: float) -> None:
        """Advance the block from t to t+h with the inputs held."""
        raise NotImplementedError

    def internal_state(self) -> dict[str, Any]:
        """JSON-able state beyond the FMU variables (integrators, filters, warm starts)."""
        return {}

    def restore_internal_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`internal_state`."""

    # -- pythonfmu callbacks, guarded so every failure is logged with its cause -------------
    def _fail(self, where: str, exc: BaseException) -> None:
        self.log(
            f"{self.instance_name}: {where} failed: {type(exc).__name__}: {exc}",
            Fmi2Status.error,
        )

    def enter_initialization_mode(self) -> None:
        pass

    def exit_initialization_mode(self) -> None:
        try:
            self.setup()
            self._initialized, self._setup_key = True, self._parameter_key()
            self.initial_outputs()
        except Exception as exc:
            self._fail("exitInitializationMode", exc)
            raise

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self.advance(current_time, step_size)
        except Exception as exc:
            self._fail(f"doStep at t={current_time:.6g} s", exc)
            return False
        return True

    # -- whole-state save and restore (FMI get/set FMU state) -------------------------------
    # pythonfmu keeps the dict returned here as the fmi2FMUstate and hands the same object back
    # to every fmi2SetFMUstate, so both directions deep-copy: neither the live block nor a later
    # restore may mutate a saved state. ``__initialized__`` lets a state (e.g. deserialised in
    # another process) be set into an instance whose model objects were never built, or were
    # built from other parameters: setup() runs again before the internal state is restored.
    def _parameter_key(self) -> tuple[Any, ...]:
        return tuple(getattr(self, v.name) for v in self.VARIABLES if v.causality == "parameter")

    def _get_fmu_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {v.name: getattr(self, v.name) for v in self.VARIABLES}
        state["__initialized__"] = self._initialized
        state["__internal__"] = copy.deepcopy(self.internal_state()) if self._initialized else {}
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        state = copy.deepcopy(state)
        for var in self.VARIABLES:
            if var.name in state:
                setattr(self, var.name, state[var.name])
        if not state.get("__initialized__", True):
            return
        if not self._initialized or self._setup_key != self._parameter_key():
            self.setup()
            self._initialized, self._setup_key = True, self._parameter_key()
        self.restore_internal_state(state.get("__internal__", {}))

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        """fmi2SerializeFMUstate: exact JSON (floats by repr; numpy arrays and tuples tagged)."""
        return json.dumps(encode_state(state), allow_nan=True).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        return decode_state(json.loads(data.decode("utf-8")))


def finite(*values: float) -> bool:
    """True when every value is a finite float (the adapters' sensor-input check)."""
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def dataclass_from_vars(adapter: Any, cls: type, **extra: Any) -> Any:
    """Build a parameter dataclass from the adapter's same-named variables (plus ``extra``)."""
    from dataclasses import fields

    values = {f.name: getattr(adapter, f.name) for f in fields(cls) if hasattr(adapter, f.name)}
    values.update(extra)
    return cls(**values)


_TAG = "__kneecosim_type__"


def encode_state(obj: Any) -> Any:
    """A JSON-able image of an FMU state that :func:`decode_state` turns back bit-identically.

    Python floats go through JSON by ``repr`` (exact, NaN and infinities included); numpy arrays
    and scalars keep their dtype and shape, tuples stay tuples, non-string dict keys survive.
    """
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, np.ndarray):
        return {
            _TAG: "ndarray",
            "dtype": obj.dtype.str,
            "shape": list(obj.shape),
            "data": [encode_state(x) for x in obj.ravel().tolist()],
        }
    if isinstance(obj, np.generic):
        return {_TAG: "npscalar", "dtype": obj.dtype.str, "value": obj.item()}
    if isinstance(obj, tuple):
        return {_TAG: "tuple", "items": [encode_state(x) for x in obj]}
    if isinstance(obj, list):
        return [encode_state(x) for x in obj]
    if isinstance(obj, dict):
        if all(isinstance(k, str) for k in obj) and _TAG not in obj:
            return {k: encode_state(v) for k, v in obj.items()}
        return {_TAG: "dict", "items": [[encode_state(k), encode_state(v)] for k, v in obj.items()]}
    raise TypeError(f"FMU state: cannot serialise a {type(obj).__name__} ({obj!r:.80})")


def decode_state(obj: Any) -> Any:
    """Inverse of :func:`encode_state`."""
    if isinstance(obj, list):
        return [decode_state(x) for x in obj]
    if not isinstance(obj, dict):
        return obj
    kind = obj.get(_TAG)
    if kind is None:
        return {k: decode_state(v) for k, v in obj.items()}
    if kind == "ndarray":
        flat = np.array(obj["data"], dtype=np.dtype(obj["dtype"]))
        return flat.reshape(obj["shape"])
    if kind == "npscalar":
        return np.dtype(obj["dtype"]).type(obj["value"])
    if kind == "tuple":
        return tuple(decode_state(x) for x in obj["items"])
    if kind == "dict":
        return {decode_state(k): decode_state(v) for k, v in obj["items"]}
    raise ValueError(f"FMU state: unknown tagged value {kind!r}")
