"""Helpers of the scenario acceptance tests: run a repository scenario, list failed criteria."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def run_named(name: str, resolve, **overrides: Any) -> tuple[dict, dict]:
    """Run scenarios/<name>.toml with start-value overrides; assert it completed."""
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    scenario = apply_overrides(scenario, overrides)
    summary, data = run_single(scenario, None, resolve)
    assert summary["status"] == "ok", summary["message"]
    return summary, data


def failed_criteria(summary: dict) -> list[str]:
    """'label: value' of every criterion the run did not pass."""
    return [f"{c['label']}: {c['value']}" for c in summary["criteria"] if not c["passed"]]


def run_case(name: str, case: str, resolve, **overrides: Any) -> tuple[dict, dict]:
    """Run one named [[cases]] entry of scenarios/<name>.toml (its overrides and criteria)."""
    from kneecosim.orchestration.outputs.metrics import criteria_for_case

    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    chosen = [c for c in scenario.cases if c.name == case]
    assert chosen, f"{name}.toml has no case '{case}'"
    scenario = apply_overrides(scenario, chosen[0].set)
    scenario = apply_overrides(scenario, overrides)
    scenario = scenario.model_copy(
        update={"cases": [], "criteria": criteria_for_case(scenario.criteria, case)}
    )
    summary, data = run_single(scenario, None, resolve)
    assert summary["status"] == "ok", summary["message"]
    return summary, data
