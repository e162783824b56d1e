"""Before a run with live inputs: every stream an ``LslInlet`` reads must exist (bad input, exit 2).

The inlet itself waits for its stream at initialisation and fails the run if it never comes;
the command line checks first, so that a stream that is not there is bad input named in one
line (the scenario, the instance, the stream and how long it waited), not a failed run.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from kneecosim.errors import UsageError

if TYPE_CHECKING:  # the schema loads only for a run (quick commands stay quick)
    from kneecosim.orchestration.scenario.schema import Scenario

INLET_FMUS = ("LslInlet",)


def _parameter(comp: Any, name: str, default: Any) -> Any:
    return comp.parameters.get(name, default)


Inlet = tuple[str, str, str, float]


def inlet_streams(scenario: Scenario, overrides: dict[str, Any]) -> list[Inlet]:
    """(instance, stream name, stream type, wait) of every LSL inlet, in each case's values."""
    from kneecosim.fmus.lsl_inlet import LslInlet
    from kneecosim.orchestration.scenario.schema import apply_overrides

    defaults = {v.name: v.start for v in LslInlet.VARIABLES}
    variants = [apply_overrides(scenario, case.set) for case in scenario.cases] or [scenario]
    found: dict[tuple[str, str, str], float] = {}
    for variant in variants:
        variant = apply_overrides(variant, overrides)
        for name, comp in variant.components.items():
            if str(comp.fmu) not in INLET_FMUS:
                continue
            key = (
                name,
                str(_parameter(comp, "stream_name", defaults["stream_name"])),
                str(_parameter(comp, "stream_type", defaults["stream_type"])),
            )
            wait = float(_parameter(comp, "connect_timeout", defaults["connect_timeout"]))
            found[key] = max(wait, found.get(key, 0.0))
    return [(*key, wait) for key, wait in found.items()]


def check_streams(scenario: Scenario, overrides: dict[str, Any]) -> None:
    """Raise UsageError naming the first inlet whose stream does not appear within its wait."""
    streams = inlet_streams(scenario, overrides)
    if not streams:
        return
    from kneecosim.fmus.lsl_link import StreamNotFound, find_stream

    for instance, name, stream_type, wait in streams:
        try:
            find_stream(name, wait, stream_type)
        except StreamNotFound as exc:
            raise UsageError(f"{scenario.where}: instance '{instance}': {exc}") from None
