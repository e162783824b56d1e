"""Shared machinery of the pythonfmu adapters: declared variables, guarded hooks, whole-state save.

An adapter lists its interface once, as :class:`Var` declarations (name, causality, start, SI
unit, description, bounds, direct-feedthrough dependencies). The same list registers the pythonfmu
variables and, at build time, completes the modelDescription.xml (units, bounds, dependencies), so
the two cannot drift. Physics stays in ``kneecosim.models``; an adapter holds state and calls it.
"""

from __future__ import annotations

import copy
import functools
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real, String

DIMENSIONLESS = "1"
F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class Var:
    """One FMU variable as declared by an adapter (SI units; "1" declares it dimensionless, ""
    declares no unit: a live stream's channel carries its source's)."""

    name: str
    causality: str  # "parameter" | "input" | "output"
    start: float | int | bool | str
    unit: str = DIMENSIONLESS
    description: str = ""
    min: float | None = None
    max: float | None = None
    tunable: bool = False  # parameters only: may change between steps
    #: Outputs only: the inputs it depends on directly, i.e. that fmi2GetReal recomputes it from.
    #: BlockAdapter's getters return the values of the last step (sample-and-hold), so an
    #: adapter declares none unless it overrides the getter; tests/test_dependencies.py checks.
    depends_on: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        """The FMI type of the variable, from its start value.

        Returns
        -------
        str
            ``"boolean"``, ``"integer"``, ``"real"`` or ``"string"``.
        """
        if isinstance(self.start, bool):
            return "boolean"
        if isinstance(self.start, int):
            return "integer"
        if isinstance(self.start, str):
            return "string"
        return "real"

    @property
    def variability(self) -> str:
        """The FMI variability: ``tunable`` or ``fixed`` for a parameter, else by type.

        Returns
        -------
        str
            ``"tunable"``, ``"fixed"``, ``"continuous"`` (reals) or ``"discrete"``.
        """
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


def _guarded(call: str, fallback: Callable[..., Any] | None = None) -> Callable[[F], F]:
    """Make a pythonfmu callback log and remember any exception instead of raising it.

    ``fallback(*args)`` gives the value returned after a failure (getters: NaN, 0, ...).
    """

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def guarded(self: BlockAdapter, *args: Any) -> Any:
            try:
                return fn(self, *args)
            except BaseException as exc:  # noqa: B036, BLE001 - the block reports its own failures
                self._callback_failed(call, exc)
                return None if fallback is None else fallback(*args)

        return guarded  # type: ignore[return-value]

    return wrap


class BlockAdapter(Fmi2Slave):
    """Base of every kneecosim FMU: declare ``VARIABLES``, implement ``setup`` and ``advance``."""

    VARIABLES: ClassVar[tuple[Var, ...]] = ()
    MODEL_DESCRIPTION: ClassVar[str] = ""
    #: False for a block that must be stepped at one fixed period (canHandleVariable...=false).
    VARIABLE_STEP: ClassVar[bool] = True
    author = "kneecosim"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.description = self.MODEL_DESCRIPTION
        for var in self.VARIABLES:
            setattr(self, var.name, var.start)
            self.register_variable(_pythonfmu_variable(var))
        self._initialized = False
        self._fault = None  # an instance attribute: read by every doStep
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

    #: Attribute holding the block's model object (with get_state/set_state), if any.
    STATE_OWNER: ClassVar[str | None] = None

    def internal_state(self) -> dict[str, Any]:
        """State beyond the FMU variables (integrators, filters, warm starts): by default the
        ``get_state()`` of the model object named by ``STATE_OWNER``."""
        owner = getattr(self, self.STATE_OWNER, None) if self.STATE_OWNER else None
        return owner.get_state() if owner is not None else {}

    def restore_internal_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`internal_state`."""
        owner = getattr(self, self.STATE_OWNER, None) if self.STATE_OWNER else None
        if owner is not None and state:
            owner.set_state(state)

    # -- slave callbacks, guarded: each failure is logged with the block's own words ----------
    # The loader (fmus/native/pyfmu_core.c) turns an exception escaping a callback into an
    # Error status with its text; the guards here say more: every callback catches, logs the
    # cause through the FMI logger (status error) and returns normally, and the loader answers
    # Error because an error was logged. A failure in doStep returns False (Error with the
    # cause). A failed setupExperiment / initialisation / terminate also keeps the failure in
    # ``_fault``: every later doStep refuses with the cause. (Values bypass get_real/set_real:
    # the loader reads and writes the declared attributes directly; these wrappers serve
    # pythonfmu's own to_xml.)
    _fault: str | None = None

    def _fail(self, where: str, exc: BaseException) -> str:
        cause = f"{self.instance_name}: {where} failed: {type(exc).__name__}: {exc}"
        self.log(cause, Fmi2Status.error)
        return cause

    def _callback_failed(self, call: str, exc: BaseException) -> None:
        cause = self._fail(call, exc)
        if self._fault is None:
            self._fault = cause

    @_guarded("setupExperiment")
    def setup_experiment(self, start_time: float, stop_time: Any, tolerance: Any) -> None:
        """fmi2SetupExperiment: keep the start time (pythonfmu's own handling)."""
        super().setup_experiment(start_time, stop_time, tolerance)

    @_guarded("enterInitializationMode")
    def enter_initialization_mode(self) -> None:
        """fmi2EnterInitializationMode: nothing to do; inputs and parameters may be set after it."""
        pass

    @_guarded("exitInitializationMode")
    def exit_initialization_mode(self) -> None:
        """fmi2ExitInitializationMode: build the block (:meth:`setup`), set its initial outputs."""
        self.setup()
        self._initialized, self._setup_key = True, self._parameter_key()
        self.initial_outputs()

    def do_step(self, current_time: float, step_size: float) -> bool:
        """fmi2DoStep: advance the block from ``current_time`` by ``step_size``.

        A block that failed once refuses every later step. An exception in :meth:`advance` is
        logged with the instance and the time and answered with a failed step, never raised
        into the host.

        Parameters
        ----------
        current_time : float
            The communication point the step starts at, s.
        step_size : float
            The communication step, s.

        Returns
        -------
        bool
            True if the step succeeded.
        """
        if self._fault is not None:
            self.log(
                f"{self.instance_name}: doStep at t={current_time:.6g} s refused after an "
                f"earlier failure: {self._fault}",
                Fmi2Status.error,
            )
            return False
        try:
            self.advance(current_time, step_size)
        except BaseException as exc:  # noqa: B036, BLE001 - the block reports its own failures
            self._fail(f"doStep at t={current_time:.6g} s", exc)
            return False
        return True

    @_guarded("terminate")
    def terminate(self) -> None:
        """fmi2Terminate."""
        super().terminate()

    @_guarded("fmi2GetReal", lambda vrs: [math.nan] * len(vrs))
    def get_real(self, vrs: list[int]) -> list[float]:
        """fmi2GetReal: the values of the last step (sample-and-hold); NaN if the call fails."""
        return super().get_real(vrs)

    @_guarded("fmi2GetInteger", lambda vrs: [0] * len(vrs))
    def get_integer(self, vrs: list[int]) -> list[int]:
        """fmi2GetInteger: the values of the last step; 0 if the call fails."""
        return super().get_integer(vrs)

    @_guarded("fmi2GetBoolean", lambda vrs: [False] * len(vrs))
    def get_boolean(self, vrs: list[int]) -> list[bool]:
        """fmi2GetBoolean: the values of the last step; False if the call fails."""
        return super().get_boolean(vrs)

    @_guarded("fmi2GetString", lambda vrs: [""] * len(vrs))
    def get_string(self, vrs: list[int]) -> list[str]:
        """fmi2GetString: the values of the last step; empty if the call fails."""
        return super().get_string(vrs)

    @_guarded("fmi2SetReal")
    def set_real(self, vrs: list[int], values: list[float]) -> None:
        """fmi2SetReal: set inputs or tunable parameters by value reference."""
        super().set_real(vrs, values)

    @_guarded("fmi2SetInteger")
    def set_integer(self, vrs: list[int], values: list[int]) -> None:
        """fmi2SetInteger: set inputs or tunable parameters by value reference."""
        super().set_integer(vrs, values)

    @_guarded("fmi2SetBoolean")
    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        """fmi2SetBoolean: set inputs or tunable parameters by value reference."""
        super().set_boolean(vrs, values)

    @_guarded("fmi2SetString")
    def set_string(self, vrs: list[int], values: list[str]) -> None:
        """fmi2SetString: set inputs or tunable parameters by value reference."""
        super().set_string(vrs, values)

    # -- whole-state save and restore (FMI get/set FMU state) -------------------------------
    # pythonfmu keeps the dict returned here as the fmi2FMUstate and hands the same object back
    # to every fmi2SetFMUstate, so both directions deep-copy: neither the live block nor a later
    # restore may mutate a saved state. ``__initialized__`` lets a state (e.g. deserialised in
    # another process) be set into an instance whose model objects were never built, or were
    # built from other parameters: setup() runs again before the internal state is restored.
    def _parameter_key(self) -> tuple[Any, ...]:
        return tuple(getattr(self, v.name) for v in self.VARIABLES if v.causality == "parameter")

    @_guarded("fmi2GetFMUstate", lambda: {})
    def _get_fmu_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {v.name: getattr(self, v.name) for v in self.VARIABLES}
        state["__initialized__"] = self._initialized
        state["__internal__"] = copy.deepcopy(self.internal_state()) if self._initialized else {}
        return state

    @_guarded("fmi2SetFMUstate")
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


def attribute_setter(names: Sequence[str]) -> Callable[[Any, Iterable[Any]], None]:
    """``set(obj, values)``: ``obj.<name> = value`` for each name, in one unpacking assignment
    compiled once (a step's outputs without a setattr loop, and without touching
    ``obj.__dict__``, which would turn off CPython's fast instance attributes)."""
    if not names or not all(n.isidentifier() for n in names):
        raise ValueError(f"attribute names must be identifiers: {list(names)}")
    targets = ", ".join(f"obj.{n}" for n in names)
    namespace: dict[str, Any] = {}
    exec(f"def set(obj, values):\n    {targets}, = values", namespace)  # noqa: S102
    return namespace["set"]


def finite(*values: float) -> bool:
    """True when every value is a finite float (the adapters' sensor-input check)."""
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def knee_parameter_vars(knee: Any, role: str = "") -> tuple[Var, ...]:
    """J, tau_g, B, K, phi_r (docs/physics.md §1), with ``knee``'s values; ``role`` starts
    each description (e.g. "Model: " for a controller's model of the subject)."""

    def text(what: str) -> str:
        full = role + what
        return full[:1].upper() + full[1:]

    return (
        Var(
            "J",
            "parameter",
            knee.J,
            "kg.m2",
            text("inertia of the shank about the knee"),
            1e-4,
            100,
        ),
        Var(
            "tau_g",
            "parameter",
            knee.tau_g,
            "N.m",
            text("gravity torque amplitude m*g*l_c"),
            0,
            1e3,
        ),
        Var("B", "parameter", knee.B, "N.m.s/rad", text("viscous damping of the joint"), 0, 1e3),
        Var("K", "parameter", knee.K, "N.m/rad", text("elasticity of the joint"), 0, 1e4),
        Var("phi_r", "parameter", knee.phi_r, "rad", text("rest angle of the elastic term"), -1, 3),
    )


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
