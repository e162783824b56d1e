"""kneecosim: FMI co-simulation components for restoring knee movement.

Sub-packages (each mapped from a top-level folder of the repository):

- ``kneecosim.models``: physics and control laws, plain numpy/scipy, no FMI.
- ``kneecosim.fmus``: thin pythonfmu adapters, one per block, and the FMU builder.
- ``kneecosim.orchestration``: the FMI master algorithm, scenarios, recording, CLI.
"""

__version__ = "0.1.0"
