"""Shared machinery of the pythonfmu adapters: declared variables, guarded hooks, whole-state save.

An adapter lists its interface once, as :class:`Var` declarations (name, causality, start, SI
unit, description, bounds, direct-feedthrough dependencies). The same list registers the pythonfmu
variables and, at build time, completes the modelDescription.xml (units, bounds, dependencies), so
the two cannot drift. Physics stays in ``kneecosim.models``; an adapter holds state and calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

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
    def _get_fmu_state(self) -> dict[str, Any]:
        state = {v.name: getattr(self, v.name) for v in self.VARIABLES}
        state["__internal__"] = self.internal_state()
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        for var in self.VARIABLES:
            if var.name in state:
                setattr(self, var.name, state[var.name])
        self.restore_internal_state(state.get("__internal__", {}))


def finite(*values: float) -> bool:
    """True when every value is a finite float (the adapters' sensor-input check)."""
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
