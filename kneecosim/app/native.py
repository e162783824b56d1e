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


# -- command line: the --native option of build, run and export-ssp ------------------------------
NATIVE_HELP = {
    "build": "build the native C FMUs (every block's twin; with NAMES, the twins of those)",
    "run": "run every block that has a native C twin as that twin (no Python in those FMUs)",
    "export-ssp": "package the native C twins in place of the Python FMUs",
}


def add_native_argument(parser: Any, command: str) -> None:
    """``--native`` for ``build``, ``run`` or ``export-ssp``."""
    parser.add_argument("--native", action="store_true", help=NATIVE_HELP[command])


def native_build_names(names: list[str]) -> list[str]:
    """``build --native [NAMES]``: the twins of NAMES (a twin's own name stays), or all."""
    return [native_name(n) for n in names] if names else native_names()


def apply_native(scenario: Any, native: bool) -> Any:
    """``run --native`` / ``export-ssp --native``: the scenario with the twins swapped in (one
    line on stderr says which), or the scenario itself."""
    import sys

    if not native:
        return scenario
    scenario, swapped = native_scenario(scenario)
    print(describe(swapped), file=sys.stderr)
    return scenario
