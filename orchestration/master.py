"""The fixed-step co-simulation master, in libcosim's shape (this module names its parts).

- :class:`~kneecosim.orchestration.system.System` wires a scenario's components to
- an :class:`~kneecosim.orchestration.algorithm.Algorithm` (Gauss–Seidel or Jacobi, multirate by
  decimation),
- :mod:`~kneecosim.orchestration.observers` (recording, progress),
- :mod:`~kneecosim.orchestration.manipulators` (scheduled events, overrides);
- :mod:`~kneecosim.orchestration.loading` and :mod:`~kneecosim.orchestration.wiring` load the
  FMUs and check the scenario against them (a new, frozen :class:`Wiring`; the scenario is not
  changed); :mod:`~kneecosim.orchestration.ports` says which FMI type may drive which.

FMI 2.0 / 3.0 co-simulation: load each FMU once, instantiate one slave per component, apply
start values, initialise (enter and exit initialisation mode, then pass outputs through the
connections twice so that chains of direct feedthrough settle), then step on a base grid ``h``:
a component with step ``m*h`` steps at every m-th grid point.
"""

from __future__ import annotations

from kneecosim.orchestration.algorithm import ALGORITHMS, Algorithm, GaussSeidel, Jacobi
from kneecosim.orchestration.guard import RunGuard, StepTimeout
from kneecosim.orchestration.loading import Component, FmuResolver
from kneecosim.orchestration.manipulators import Manipulator, Overrides, ScheduledEvents
from kneecosim.orchestration.observers import Observer, Progress, Sampler
from kneecosim.orchestration.outcome import MAX_LOGGED, RunFailure, RunResult
from kneecosim.orchestration.system import System
from kneecosim.orchestration.wiring import Wiring

__all__ = [
    "ALGORITHMS",
    "MAX_LOGGED",
    "Algorithm",
    "Component",
    "FmuResolver",
    "GaussSeidel",
    "Jacobi",
    "Manipulator",
    "Observer",
    "Overrides",
    "Progress",
    "RunFailure",
    "RunGuard",
    "RunResult",
    "Sampler",
    "ScheduledEvents",
    "StepTimeout",
    "System",
    "Wiring",
]
