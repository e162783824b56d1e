"""Stepping order from the connection graph, and algebraic-loop detection.

An edge ``a -> b`` exists when an output of ``a`` drives an input of ``b``. Gauss–Seidel steps a
component after the components that feed it wherever the graph allows; a cycle (a feedback loop
through states, e.g. muscle <-> knee) is broken at the component declared first in the scenario,
so the declaration order is the user's say in where the loop is cut. A cycle made only of
*direct-feedthrough* paths (output depends on input within the same instant, per the FMUs'
ModelStructure) is an algebraic loop, which a fixed-step master cannot resolve: it is reported,
never silently stepped. An FMU whose ModelStructure gives no ``dependencies`` is assumed to feed
every input through (FMI 2.0 default), but a loop that closes only through such assumed paths is
a warning (:class:`AlgebraicLoopWarning`), not an error: many tools omit the attribute although
their outputs are states, and refusing every feedback loop with them would refuse valid systems.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any, TypeVar

from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError

C = TypeVar("C")


class AlgebraicLoopWarning(UserWarning):
    """A loop closes through outputs whose FMUs do not declare their dependencies."""


def _declared_only(feedthrough: Callable[[str, str], list[str]]) -> Callable[[str, str], list[str]]:
    def declared(instance: str, output: str) -> list[str]:
        deps = feedthrough(instance, output)
        return deps if getattr(deps, "declared", True) else []

    return declared


def _edges(scenario: Scenario) -> dict[str, set[str]]:
    preds: dict[str, set[str]] = {name: set() for name in scenario.components}
    for con in scenario.connections:
        if con.source_instance != con.target_instance:
            preds[con.target_instance].add(con.source_instance)
    return preds


def find_algebraic_loop(
    scenario: Scenario, feedthrough: Callable[[str, str], list[str]]
) -> list[str] | None:
    """Return a cycle of 'instance.variable' ports joined by feedthrough, or None."""
    # Port graph: target input -> (its component's outputs that depend on it) -> their targets.
    drives: dict[str, list[str]] = {}
    for con in scenario.connections:
        drives.setdefault(con.source, []).append(con.target)
    outputs_of: dict[str, list[str]] = {}
    for con in scenario.connections:
        outputs_of.setdefault(con.source_instance, [])
        if con.source not in outputs_of[con.source_instance]:
            outputs_of[con.source_instance].append(con.source)
    graph: dict[str, list[str]] = {}
    for src, targets in drives.items():
        graph.setdefault(src, []).extend(targets)
        for tgt in targets:
            inst, inp = tgt.split(".", 1)
            for out in outputs_of.get(inst, []):
                if inp in feedthrough(inst, out.split(".", 1)[1]):
                    graph.setdefault(tgt, []).append(out)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in graph.get(node, []):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def stepping_order(
    scenario: Scenario,
    components: dict[str, C],
    feedthrough: Callable[[str, str], list[str]],
) -> list[C]:
    """Gauss–Seidel order of the components (or scenario.order when it is given)."""
    loop = find_algebraic_loop(scenario, _declared_only(feedthrough))
    if loop:
        raise ScenarioError(
            f"{scenario.where}: algebraic loop through direct-feedthrough ports "
            f"{' -> '.join(loop)}; a fixed-step master cannot resolve it (break the loop with "
            "a block that has no direct feedthrough, e.g. a delay)"
        )
    loop = find_algebraic_loop(scenario, feedthrough)
    if loop:
        warnings.warn(
            f"{scenario.where}: possible algebraic loop {' -> '.join(loop)}: an FMU on it does "
            "not declare its output dependencies, so the master assumes direct feedthrough; "
            "it steps the loop with a one-step delay where it cuts it",
            AlgebraicLoopWarning,
            stacklevel=2,
        )
    if scenario.order:
        return [components[name] for name in scenario.order]
    preds = _edges(scenario)
    declared = list(scenario.components)
    placed: list[str] = []
    remaining = list(declared)
    while remaining:
        ready = [n for n in remaining if not (preds[n] - set(placed))]
        pick = ready[0] if ready else remaining[0]  # a loop: break it at the first declared
        placed.append(pick)
        remaining.remove(pick)
    return [components[name] for name in placed]


def describe_order(order: list[Any]) -> str:
    """A stepping order as text, ``"a -> b -> c"``, for messages."""
    return " -> ".join(getattr(c, "name", str(c)) for c in order)
