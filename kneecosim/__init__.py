"""kneecosim: FMI co-simulation components for restoring knee movement.

The Python API (see :mod:`kneecosim.api`)::

    import kneecosim
    result = kneecosim.run("fes_step", stop_time=3)   # a shipped scenario, or a file
    result.to_pandas(); result.metrics; result.criteria; result.plot()
    kneecosim.build(); kneecosim.sweep("fes_patients"); kneecosim.scenarios()

Layers (each sub-package mapped from a top-level folder of the repository), each importing only
those below it:

- ``kneecosim.models``: physics and control laws, plain numpy/scipy, no FMI.
- ``kneecosim.fmus``: thin pythonfmu adapters, one per block, and the FMU builder.
- ``kneecosim.orchestration``: the FMI master (algorithm, observers, manipulators), scenarios,
  recording, metrics. It knows FMI, not knees.
- the app layer: ``kneecosim.api`` (this API), ``kneecosim.cli`` (the command line),
  ``kneecosim.app`` (commands, run options, FMU resolution), ``kneecosim.errors``.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_API = ("run", "build", "sweep", "scenarios", "Result")


def __getattr__(name: str) -> Any:
    """``kneecosim.run`` etc., imported on first use (``import kneecosim`` stays light)."""
    if name in _API:
        from kneecosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'kneecosim' has no attribute {name!r}")


__all__ = [*_API, "__version__"]
