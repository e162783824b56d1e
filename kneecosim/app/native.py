"""``--native``: run a scenario with every block's native C twin in place of its Python FMU.

Each component whose ``fmu`` names a kneecosim block with a native twin
(:func:`kneecosim.fmus.native_twins.native_swaps`: Stimulator -> StimulatorC, ...,
KneeJoint -> KneeJointC) gets the twin instead; components given as a path to a .fmu, or
whose block has no twin yet, stay as they are. The twins have the same variables, so the
connections, start values, recordings and criteria of the scenario apply unchanged.
"""

from __future__ import annotations

from typing import Any


def native_names() -> list[str]:
    """Every native FMU ``kneecosim build --native`` builds, sorted."""
    from kneecosim.fmus.native_twins import native_swaps

    return sorted(set(native_swaps().values()))


def native_name(fmu: str) -> str:
    """The native twin of a kneecosim FMU name (the name itself if it has none)."""
    from kneecosim.fmus.native_twins import native_swaps

    return native_swaps().get(fmu, fmu)


def native_scenario(scenario: Any) -> tuple[Any, dict[str, str]]:
    """(the scenario with the twins swapped in, {instance: twin} of what was swapped)."""
    components = dict(scenario.components)
    swapped: dict[str, str] = {}
    for instance, comp in components.items():
        twin = native_name(comp.fmu)
        if twin != comp.fmu:
            components[instance] = comp.model_copy(update={"fmu": twin})
            swapped[instance] = twin
    new = scenario.model_copy(update={"components": components})
    new._run_name = scenario._run_name
    return new, swapped


def describe(swapped: dict[str, str]) -> str:
    """One line saying which instances run natively."""
    if not swapped:
        return "native: no component of this scenario has a native twin"
    return "native: " + ", ".join(f"{inst} -> {twin}" for inst, twin in swapped.items())
