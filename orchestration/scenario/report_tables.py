"""``[report]``: how ``kneecosim report`` runs and shows a scenario (the one experiment registry).

A scenario lists the runs the report makes of it (``[[report.runs]]``: overrides, which of the
scenario's criteria hold for that run), the experiments (sections) drawn from those runs
(``[[report.experiments]]``) and cross-run comparisons (``[[report.comparisons]]``: a metric of
one run against another's, "MPC settles faster than pole placement"), evaluated by the same
evaluator as the criteria of ``run``.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Literal

from pydantic import Field, model_validator

from kneecosim.orchestration.scenario.base import (
    FileModel,
    PlainName,
    Real,
    Value,
    VariableRef,
    fail,
)

_ISSUE = re.compile(r"\bissues?\s*#?\d|MODELS\.md", re.IGNORECASE)

if TYPE_CHECKING:
    from kneecosim.orchestration.scenario.schema import Scenario


class ReportRun(FileModel):
    """``[[report.runs]]``: one run of the scenario, in DIR/runs/<name>/."""

    name: PlainName = Field(description="unique over all scenarios; the run's folder")
    label: str = Field(description="legend label in overlaid figures")
    set: dict[VariableRef, Value] = Field(default_factory=dict, description="start values")
    criteria: list[str] | None = Field(
        None,
        description="the scenario's criteria (metric names) that hold for this run; default all",
    )
    cases: list[str] | None = Field(
        None, description="the scenario's [[cases]] this run runs (names); default all"
    )


class Comparison(FileModel):
    """``[[report.comparisons]]``: a bound on one metric of one run, or of two runs together."""

    name: PlainName = Field(description="unique within the scenario")
    kind: Literal["value", "difference", "ratio"] = Field(
        description="value: the metric of runs[0]; difference: runs[0] - runs[1]; "
        "ratio: runs[0] / runs[1]"
    )
    metric: str = Field(description="a metric of this scenario")
    runs: list[PlainName] = Field(min_length=1, max_length=2, description="report runs compared")
    min: Real | None = Field(None, description="lowest value that passes")
    max: Real | None = Field(None, description="highest value that passes")
    strict: bool = Field(False, description="open bounds (< and >)")
    label: str = Field(description="what it checks, for a reader")
    source: str = Field(description="a paper section or docs/physics.md §N")

    @model_validator(mode="after")
    def _shape(self) -> Comparison:
        if self.min is None and self.max is None:
            raise fail(f"comparison '{self.name}' needs min or max")
        if (len(self.runs) == 2) != (self.kind != "value"):
            count = 1 if self.kind == "value" else 2
            raise fail(f"comparison '{self.name}': kind {self.kind} takes {count} runs")
        return self


class ReportExperiment(FileModel):
    """``[[report.experiments]]``: one section of the report."""

    key: PlainName = Field(description="unique over all scenarios; --only takes it")
    order: int = Field(description="position in the report (ascending)")
    title: str
    what: str = Field(description="what is run, one paragraph")
    runs: list[PlainName] = Field(description="report runs of this scenario it shows")
    figure: list[PlainName] = Field(default_factory=list, description="runs drawn in its figure")
    labels: dict[str, str] = Field(default_factory=dict, description="legend labels by run")
    comparisons: list[str] = Field(default_factory=list, description="its comparisons (names)")
    measure: Literal["master_overhead"] | None = Field(
        None, description="a timing measurement the report makes (not a run)"
    )


class Perturbation(FileModel):
    """A physical change to one case that the claim's verdict must be able to turn on."""

    case: PlainName | None = Field(None, description="the case re-run (None: the plain run)")
    set: dict[VariableRef, Value] = Field(min_length=1, description="start values changed")
    label: str = Field(description="the perturbation, for a reader (a weaker gain, ...)")
    others: dict[PlainName, dict[VariableRef, Value]] = Field(
        default_factory=dict,
        description="further cases re-run with their own changes as part of the same perturbation",
    )


class FragilityScan(FileModel):
    """A one-parameter scan of a chosen value the claim's verdict depends on."""

    parameter: VariableRef = Field(description="the chosen start value scanned")
    case: PlainName | None = Field(None, description="the case re-run (None: the plain run)")
    chosen: Real = Field(description="the value the scenario runs (parameters.py: chosen)")
    values: list[Real] = Field(min_length=2, description="the scan points besides the chosen")


class Claim(FileModel):
    """``[[report.claims]]``: what a figure or table of a paper claims, graded by our runs."""

    name: PlainName = Field(description="unique over all scenarios")
    experiment: PlainName = Field(description="the report experiment (section) showing it")
    figure: str = Field(description="the paper's figure, table or section")
    statement: str = Field(description="what the paper claims, in its words")
    paper: str = Field(description="the paper's number, or its words where it gives none")
    tolerance: str = Field(description="how close ours must be, declared before the run")
    tolerance_source: str = Field(description="where the tolerance comes from (paper text)")
    checks: list[str] = Field(
        min_length=1,
        description="what decides it by the paper's law: metric@case (the scenario's criterion "
        "on that metric for that case; metric alone for a plain run) or a comparison's name; "
        "all hold: reproduced",
    )
    extension_checks: list[str] = Field(
        default_factory=list,
        description="the same on labelled extension cases; all hold where checks do not: "
        "reproduced_with_extension (else not_reproduced)",
    )
    falsified_by: Perturbation = Field(description="a physical change that turns the verdict")
    fragility: list[FragilityScan] = Field(
        default_factory=list, description="scans of the chosen values the verdict depends on"
    )


class ReportSpec(FileModel):
    """``[report]`` of a scenario."""

    runs: list[ReportRun] = Field(min_length=1)
    experiments: list[ReportExperiment] = Field(default_factory=list)
    comparisons: list[Comparison] = Field(default_factory=list)
    claims: list[Claim] = Field(default_factory=list)
    invariants: dict[str, str] = Field(
        default_factory=dict,
        description="criteria (metric names) and comparisons that hold by construction, with "
        "why: shown as implementation invariants, never counted as reproduction",
    )

    def check(self, scenario: Scenario) -> None:
        """Names refer to this scenario's runs, metrics, criteria and components."""
        runs = [r.name for r in self.runs]
        metrics = {m.name for m in scenario.metrics}
        criteria = {c.metric for c in scenario.criteria}
        for i, run in enumerate(self.runs):
            if runs.count(run.name) > 1:
                raise fail(f"report.runs[{i}].name: '{run.name}' is declared twice")
            for key in run.set:
                if key.split(".", 1)[0] not in scenario.components:
                    raise fail(f"report.runs[{i}].set: '{key}': no such component")
            for name in run.criteria or []:
                if name not in criteria:
                    raise fail(f"report.runs[{i}].criteria: no criterion on '{name}'")
            for name in run.cases or []:
                if name not in {c.name for c in scenario.cases}:
                    raise fail(f"report.runs[{i}].cases: no case '{name}'")
        for i, comp in enumerate(self.comparisons):
            if _ISSUE.search(comp.source):
                raise fail(
                    f"report.comparisons[{i}].source: cite a paper section or docs/physics.md §N"
                )
        names = [c.name for c in self.comparisons]
        for i, comp in enumerate(self.comparisons):
            if names.count(comp.name) > 1:
                raise fail(f"report.comparisons[{i}].name: '{comp.name}' is declared twice")
            if comp.metric not in metrics:
                raise fail(f"report.comparisons[{i}].metric: no metric '{comp.metric}'")
            for run in comp.runs:
                if run not in runs:
                    raise fail(f"report.comparisons[{i}].runs: no report run '{run}'")
        cases = {c.name for c in scenario.cases}
        keys = {e.key for e in self.experiments}
        for i, claim in enumerate(self.claims):
            if claim.experiment not in keys:
                raise fail(f"report.claims[{i}] ({claim.name}): no experiment '{claim.experiment}'")
            for ref in claim.checks + claim.extension_checks:
                metric, at, case = ref.partition("@")
                if at and (metric not in criteria or case not in cases):
                    raise fail(f"report.claims[{i}] ({claim.name}): no criterion '{ref}'")
                if not at and ref not in names and ref not in criteria:
                    raise fail(f"report.claims[{i}] ({claim.name}): no check '{ref}'")
                if metric in self.invariants:
                    raise fail(f"report.claims[{i}] ({claim.name}): '{ref}' is an invariant")
            named = [w.case for w in (claim.falsified_by, *claim.fragility)]
            for case in [*named, *claim.falsified_by.others]:
                if case is not None and case not in cases:
                    raise fail(f"report.claims[{i}] ({claim.name}): no case '{case}'")
        for i, exp in enumerate(self.experiments):
            for run in exp.runs + exp.figure + list(exp.labels):
                if run not in runs:
                    raise fail(f"report.experiments[{i}] ({exp.key}): no report run '{run}'")
            for comp in exp.comparisons:
                if comp not in names:
                    raise fail(f"report.experiments[{i}] ({exp.key}): no comparison '{comp}'")
