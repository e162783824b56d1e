"""The one experiment registry: the scenario files' ``[report]`` tables.

Every scenario with a ``[report]`` table says which runs the report makes of it (overrides and
the criteria that hold for each), which experiments (sections) show them and which cross-run
comparisons decide PASS/FAIL. This module only collects them, in the experiments' order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kneecosim.orchestration.scenario.report_tables import Comparison, ReportExperiment, ReportRun
from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError, load_scenario


@dataclass(frozen=True)
class RunSpec:
    """One ``run_scenario`` call: a scenario file with the report run's overrides."""

    name: str
    scenario: Path
    label: str
    overrides: dict[str, Any]
    agreed: tuple[str, ...] | None  # the scenario criteria (metric names) for it; None: all
    cases: tuple[str, ...] | None = None  # the scenario's cases it runs; None: all


@dataclass(frozen=True)
class Experiment:
    """A report section, as declared in its scenario's ``[[report.experiments]]``."""

    key: str
    title: str
    what: str
    runs: tuple[str, ...]
    figure: tuple[str, ...]
    labels: dict[str, str]
    comparisons: tuple[Comparison, ...]
    measure: str | None
    scenario: Path

    @classmethod
    def of(cls, spec: ReportExperiment, scenario: Scenario, path: Path) -> Experiment:
        by_name = {c.name: c for c in scenario.report.comparisons}
        return cls(
            spec.key,
            spec.title,
            spec.what,
            tuple(spec.runs),
            tuple(spec.figure),
            dict(spec.labels),
            tuple(by_name[n] for n in spec.comparisons),
            spec.measure,
            path,
        )


@dataclass(frozen=True)
class Registry:
    experiments: tuple[Experiment, ...]
    runs: dict[str, RunSpec]

    def select(self, only: list[str] | None) -> list[Experiment]:
        """The experiments named (all by default), in report order; ValueError for unknown."""
        if not only:
            return list(self.experiments)
        known = [e.key for e in self.experiments]
        unknown = [k for k in only if k not in known]
        if unknown:
            raise ValueError(
                f"unknown experiment(s) {', '.join(unknown)} (known: {', '.join(known)})"
            )
        return [e for e in self.experiments if e.key in only]

    def label(self, run: str) -> str:
        return self.runs[run].label


def _run_spec(run: ReportRun, path: Path) -> RunSpec:
    agreed = None if run.criteria is None else tuple(run.criteria)
    cases = None if run.cases is None else tuple(run.cases)
    return RunSpec(run.name, path, run.label, dict(run.set), agreed, cases)


def load_registry(folder: Path) -> Registry:
    """Every ``[report]`` of the ``*.toml`` scenarios in ``folder`` (one-line ScenarioError)."""
    found: list[tuple[int, Experiment]] = []
    runs: dict[str, RunSpec] = {}
    for path in sorted(Path(folder).glob("*.toml")):
        scenario = load_scenario(path)
        if scenario.report is None:
            continue
        for run in scenario.report.runs:
            if run.name in runs:
                raise ScenarioError(
                    f"{path}: report run '{run.name}' is also declared by "
                    f"{runs[run.name].scenario.name}"
                )
            runs[run.name] = _run_spec(run, path)
        for spec in scenario.report.experiments:
            if any(e.key == spec.key for _, e in found):
                raise ScenarioError(f"{path}: report experiment '{spec.key}' is declared twice")
            found.append((spec.order, Experiment.of(spec, scenario, path)))
    found.sort(key=lambda item: (item[0], item[1].key))
    return Registry(tuple(e for _, e in found), runs)
