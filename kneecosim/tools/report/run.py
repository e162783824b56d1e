"""Running the report: every registered run through ``run``'s runner, its checks, report.json.

The criteria of a run are the ones ``run_scenario`` evaluated (the same evaluator as ``kneecosim
run``); the comparisons of an experiment are its scenario's ``[[report.comparisons]]``, bounds
checked by the same :func:`kneecosim.orchestration.outputs.metrics.passes`.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from kneecosim.tools.report.checks import Check, Row, bound_text, check, fmt
from kneecosim.tools.report.registry import Experiment, Registry, RunSpec, load_registry


@dataclass
class CaseResult:
    name: str | None
    label: str
    law: str
    status: str
    message: str
    metrics: dict[str, float]
    criteria: list[dict[str, Any]]
    loop_wall: float | None
    real_time_factor: float | None
    folder: Path
    _data: dict[str, np.ndarray] | None = None

    def data(self) -> dict[str, np.ndarray]:
        if self._data is None:
            from kneecosim.orchestration.outputs.recorder import read_results

            self._data = read_results(self.folder / "results.csv")
        return self._data


@dataclass
class RunResult:
    spec: RunSpec
    scenario: Any  # as run: with the report run's overrides
    summary: dict[str, Any]
    wall: float  # s, the whole run_scenario call (loading, stepping, writing, figure)
    cases: list[CaseResult]
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and all(c.status == "ok" for c in self.cases)


class Results:
    """The runs done so far, by run name."""

    def __init__(self) -> None:
        self.runs: dict[str, RunResult] = {}

    def case(self, run: str, case: str | None = None) -> CaseResult | None:
        result = self.runs.get(run)
        for c in result.cases if result else []:
            if c.name == case or case is None:
                return c
        return None

    def metric(self, run: str, name: str, case: str | None = None) -> float | None:
        c = self.case(run, case)
        if c is None or c.status != "ok" or c.metrics.get(name) is None:
            return None
        return float(c.metrics[name])

    def data(self, run: str) -> dict[str, np.ndarray] | None:
        c = self.case(run)
        return None if c is None or c.status != "ok" else c.data()


@dataclass
class ReportContext:
    results: Results
    registry: Registry
    resolve: Callable[[str], Path]
    scenarios: Path
    bench_repeat: int
    measured: dict[str, Any] = field(default_factory=dict)


def execute_run(
    spec: RunSpec, ctx: ReportContext, out: Path, figure: bool, native: bool = False
) -> RunResult:
    """One ``run_scenario`` call (``native``: every block as its C twin); a failure is
    recorded, never raised."""
    from kneecosim.orchestration.guard import crash_guard
    from kneecosim.orchestration.runner import run_scenario
    from kneecosim.orchestration.scenario.schema import apply_overrides, load_scenario

    folder = out / "runs" / spec.name
    t0 = time.perf_counter()
    scenario = load_scenario(spec.scenario)
    if spec.cases is not None:  # the report run's cases only
        chosen = [c for c in scenario.cases if c.name in spec.cases]
        scenario = scenario.model_copy(update={"cases": chosen})
    if native:
        from kneecosim.app.native import native_scenario

        scenario, _ = native_scenario(scenario)
    error = None
    try:  # in a supervised child: an FMU that crashes fails this run, not the report
        summary = crash_guard.call_supervised(
            lambda: run_scenario(scenario, folder, ctx.resolve, dict(spec.overrides), figure=figure)
        )
    except crash_guard.ChildEnded:
        try:
            summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            summary = {"status": "failed", "message": "the run's process crashed"}
        error = str(summary.get("message"))
    except Exception as exc:  # noqa: BLE001 - shown as FAIL in the report
        error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        summary = {"status": "failed", "message": error}
    wall = time.perf_counter() - t0
    cases = []
    case_specs = scenario.cases or [None]
    entries = summary.get("cases") or [summary] * len(case_specs)
    for entry, case in zip(entries, case_specs):
        cases.append(
            CaseResult(
                name=case.name if case else None,
                label=case.display if case else spec.label,
                law=(case.law or "") if case else "",
                status=entry.get("status", "failed"),
                message=str(entry.get("message", "")),
                metrics=dict(entry.get("metrics", {})),
                criteria=list(entry.get("criteria", [])),
                loop_wall=entry.get("wall_time"),
                real_time_factor=entry.get("real_time_factor"),
                folder=folder / case.name if case else folder,
            )
        )
    shown = apply_overrides(scenario, dict(spec.overrides))
    return RunResult(spec, shown, summary, wall, cases, error)


def criteria_checks(result: RunResult, experiment: str) -> list[Check]:
    """The scenario's [[criteria]] agreed for one run, as ``run`` evaluated them."""
    out = []
    for c in result.cases:
        prefix = result.spec.name + (f"/{c.name}" if c.name else "")
        by_metric = {crit["metric"]: crit for crit in c.criteria}
        for spec in result.scenario.criteria:
            if result.spec.agreed is not None and spec.metric not in result.spec.agreed:
                continue
            if spec.cases is not None and c.name not in spec.cases:
                continue  # a criterion of the scenario's other cases
            got = by_metric.get(spec.metric)
            why = None if got else f"not measured ({result.error or f'{c.status}: {c.message}'})"
            out.append(
                Check(
                    f"{prefix}.{spec.metric}",
                    spec.label or spec.metric,
                    spec.source or "",
                    got["value"] if got else None,
                    bound_text(spec.min, spec.max),
                    bool(got and got["passed"]),
                    c.label,
                    why,
                    experiment,
                    c.name or "",
                    c.law,
                    spec.metric,
                    ref=f"{spec.metric}@{c.name}" if c.name else spec.metric,
                )
            )
    return out


def comparison_value(kind: str, values: list[float | None]) -> float | None:
    """A comparison's value from its runs' metric values: the first run's (``value``), their
    ``difference`` or ``ratio``; None when a value is missing (or the ratio divides by 0)."""
    a = values[0]
    if kind == "value":
        return a
    b = values[1]
    if a is None or b is None:
        return None
    if kind == "difference":
        return a - b
    return None if b == 0 else a / b


def comparison_checks(exp: Experiment, ctx: ReportContext) -> list[Check]:
    """The experiment's declared comparisons: a metric of one run, or of two runs together."""
    out = []
    for comp in exp.comparisons:
        values = [ctx.results.metric(run, comp.metric) for run in comp.runs]
        labels = [ctx.registry.label(run) for run in comp.runs]
        value = comparison_value(comp.kind, values)
        if comp.kind == "value":
            shown, where = None, labels[0]
        else:
            shown = f"{fmt(value)} ({labels[0]} {fmt(values[0])}, {labels[1]} {fmt(values[1])})"
            where = ""
        c = check(
            f"{exp.key}.{comp.name}",
            comp.label,
            comp.source,
            value,
            lo=comp.min,
            hi=comp.max,
            strict=comp.strict,
            where=where,
            shown=shown,
        )
        cases = [ctx.results.case(run) for run in comp.runs]
        c.experiment, c.metric, c.ref = exp.key, comp.metric, comp.name
        c.case = " vs ".join(
            f"{run}/{k.name}" if k and k.name else run for run, k in zip(comp.runs, cases)
        )
        c.law = " vs ".join(sorted({k.law for k in cases if k and k.law}))
        out.append(c)
    return out


def mark_kinds(sections: list[dict[str, Any]], claims: list[dict[str, Any]]) -> None:
    """Each check's kind (an invariant of its scenario's ``[report] invariants``, else a claim's
    check) and the claims it decides."""
    from kneecosim.orchestration.scenario.schema import load_scenario

    invariants: dict[Path, dict[str, str]] = {}
    deciding: dict[tuple[str, str], list[str]] = {}
    for claim in claims:
        for c in claim["checks"]:
            deciding.setdefault((claim["scenario"], c["check"]), []).append(claim["name"])
    for s in sections:
        path = s["exp"].scenario
        if path not in invariants:
            report = load_scenario(path).report
            invariants[path] = dict(report.invariants) if report else {}
        for c in s["checks"]:
            ref = c.ref or c.key.rsplit(".", 1)[-1]
            reason = invariants[path].get(ref.partition("@")[0])
            if reason is not None:
                c.kind, c.source = "invariant", f"{reason} ({c.source})" if c.source else reason
            c.claims = tuple(deciding.get((path.name, ref), ()))


def report_json(
    sections: list[dict[str, Any]], claims: list[dict[str, Any]] | None = None
) -> dict[str, Any]:
    """DIR/report.json: the claims with their verdicts, and every row (experiment, case, law,
    metric, value, bound, passed, kind: claim or invariant)."""
    from kneecosim.tools.report.claims import VERDICTS, headline

    def number(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return str(value)
        return value

    rows = [
        {
            "key": c.key,
            "experiment": s["exp"].key,
            "run": c.where,
            "case": c.case,
            "law": c.law,
            "metric": c.metric,
            "label": c.label,
            "value": number(c.value),
            "bound": c.bound,
            "passed": c.passed,
            "source": c.source,
            "kind": c.kind,
            "claims": list(c.claims),
        }
        for s in sections
        for c in s["checks"]
    ]
    claims = [_numbers(c, number) for c in claims or []]
    counts = {v: sum(c["verdict"] == v for c in claims) for v in VERDICTS}
    invariant_rows = [r for r in rows if r["kind"] == "invariant"]
    return {
        "headline": headline(claims),
        "verdicts": counts,
        "claims": claims,
        "rows": rows,
        "invariants": {
            "passed": sum(r["passed"] for r in invariant_rows),
            "total": len(invariant_rows),
        },
    }


def _numbers(value: Any, number: Callable[[Any], Any]) -> Any:
    """``value`` with every non-finite float as a string (JSON has no inf or NaN)."""
    if isinstance(value, dict):
        return {k: _numbers(v, number) for k, v in value.items()}
    if isinstance(value, list):
        return [_numbers(v, number) for v in value]
    return number(value)


def run_report(
    out: Path,
    only: list[str] | None = None,
    build_dir: Path | None = None,
    scenarios: Path | None = None,
    bench_repeat: int = 3,
    log: Callable[[str], None] = lambda s: None,
    sensitivity: list[Path] = (),
) -> dict[str, Any]:
    """Run the selected experiments (all by default), write index.html and report.json;
    ``sensitivity``: sweep folders whose sensitivity.json gets a section each."""
    from kneecosim.app.resolve import fmu_resolver
    from kneecosim.resources import scenarios_dir
    from kneecosim.tools.report.analysis import analyse
    from kneecosim.tools.report.claims import evaluate_claims
    from kneecosim.tools.report.figures import experiment_figure
    from kneecosim.tools.report.render import render
    from kneecosim.tools.report.sensitivity import sensitivity_section

    t_start, started, load_at_start = time.perf_counter(), datetime.now(UTC), None
    load_at_start = os.getloadavg()
    folder = Path(scenarios or scenarios_dir())
    registry = load_registry(folder)
    experiments = registry.select(only)
    ctx = ReportContext(Results(), registry, fmu_resolver(build_dir), folder, bench_repeat)
    (out / "figures").mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()  # build (or check) every FMU the selected runs use
    fmus = sorted(
        {
            c.fmu
            for run in {registry.runs[n].scenario for e in experiments for n in e.runs}
            | {e.scenario for e in experiments if e.measure}
            for c in _components(run)
            if not c.fmu.endswith(".fmu")
        }
    )
    for name in fmus:
        ctx.resolve(name)
    build_time = time.perf_counter() - t0
    log(f"FMUs ready ({', '.join(fmus)}) in {build_time:.1f} s")

    own_figure = {e.figure[0] for e in experiments if len(e.figure) == 1}
    sections, shown_runs = [], set()
    for exp in experiments:
        t0 = time.perf_counter()
        new_runs = []
        for name in exp.runs:
            if name not in ctx.results.runs:
                log(f"{exp.key}: running {name}")
                spec = registry.runs[name]
                ctx.results.runs[name] = execute_run(spec, ctx, out, name in own_figure)
                new_runs.append(name)
        rows, extra, measured = analyse(exp, ctx, log)
        figure, figure_note = experiment_figure(exp, ctx, out) if exp.figure else (None, "")
        checks = [
            c
            for n in exp.runs
            if n not in shown_runs
            for c in criteria_checks(ctx.results.runs[n], exp.key)
        ]
        for c in extra:
            c.experiment = exp.key
        shown_runs.update(exp.runs)
        sections.append(
            {
                "exp": exp,
                "rows": rows,
                "checks": checks + comparison_checks(exp, ctx) + extra,
                "figure": figure,
                "figure_note": figure_note,
                "measured": measured,
                "new_runs": new_runs,
                "time": time.perf_counter() - t0,
            }
        )
    claims = evaluate_claims(ctx, {e.key for e in experiments}, out / "runs" / "claims", log)
    mark_kinds(sections, claims)
    total = time.perf_counter() - t_start
    extra = [sensitivity_section(Path(folder)) for folder in sensitivity]
    page = render(
        sections, ctx, started, total, build_time, fmus, load_at_start, extra, claims=claims
    )
    (out / "index.html").write_text(page, encoding="utf-8")
    table = report_json(sections, claims)
    (out / "report.json").write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    every = [c for s in sections for c in s["checks"]]
    return {
        "index": out / "index.html",
        "json": out / "report.json",
        "claims": claims,
        "headline": table["headline"],
        "checks": every,
        "passed": sum(c.passed for c in every),
        "failed": [c for c in every if not c.passed],
        "runs_failed": [n for n, r in ctx.results.runs.items() if not r.ok],
        "time": total,
    }


def _components(path: Path) -> list[Any]:
    from kneecosim.orchestration.scenario.schema import load_scenario

    return list(load_scenario(path).components.values())


__all__ = ["CaseResult", "ReportContext", "Results", "Row", "RunResult", "run_report"]
