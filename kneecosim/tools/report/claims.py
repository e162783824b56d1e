"""Claims: what the papers claim, graded by our runs, each shown falsifiable by a perturbation.

A claim (a scenario's ``[[report.claims]]``) names the checks that decide it: criteria of its
cases (``metric@case``) and cross-run comparisons. Its verdict is ``reproduced`` when every
paper-law check holds, ``reproduced_with_extension`` when only its extension checks do, else
``not_reproduced``. Its ``falsified_by`` perturbation (a weaker gain, a heavier shank, ...) is
re-run and the claim graded again with that case's metrics in place of the original ones; its
fragility scans re-run a chosen value over a few points and give the interval over which the
claim holds. Re-runs use the blocks' native C twins (bit-exact with the Python FMUs) and the
compiled stepping kernel, so a scan costs a fraction of the Python run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kneecosim.orchestration.outputs.metrics import passes
from kneecosim.orchestration.scenario.report_tables import Claim
from kneecosim.tools.report.checks import fmt
from kneecosim.tools.report.run import ReportContext, comparison_value

VERDICTS = ("reproduced", "reproduced_with_extension", "not_reproduced")
#: a chosen value whose interval of validity is narrower than this share of it either side
KNIFE_EDGE = 0.10

#: metric lookup: (report run, metric, case) -> value (None: not measured)
Lookup = Callable[[str, str, str | None], float | None]


@dataclass
class ClaimSpec:
    """A declared claim with where it lives (its scenario's file and report runs)."""

    claim: Claim
    scenario: Path
    scenario_model: Any
    runs: dict[str | None, str]  # case (None: a plain run) -> the report run that runs it


@dataclass
class Graded:
    verdict: str
    checks: list[dict[str, Any]] = field(default_factory=list)


def claim_specs(ctx: ReportContext, experiments: set[str]) -> list[ClaimSpec]:
    """The claims of the selected experiments, in report order."""
    from kneecosim.orchestration.scenario.schema import load_scenario

    order = [e.key for e in ctx.registry.experiments]
    found: list[ClaimSpec] = []
    for path in sorted({e.scenario for e in ctx.registry.experiments}):
        scenario = load_scenario(path)
        runs: dict[str | None, str] = {}
        for name, spec in ctx.registry.runs.items():
            if spec.scenario != path:
                continue
            for case in spec.cases or [c.name for c in scenario.cases] or [None]:
                runs.setdefault(case, name)
        for claim in scenario.report.claims if scenario.report else []:
            if claim.experiment in experiments:
                found.append(ClaimSpec(claim, path, scenario, runs))
    return sorted(found, key=lambda c: order.index(c.claim.experiment))


def _criteria_of(spec: ClaimSpec, metric: str, case: str | None) -> list[Any]:
    return [
        c
        for c in spec.scenario_model.criteria
        if c.metric == metric and (c.cases is None or case in c.cases)
    ]


def check_value(spec: ClaimSpec, ref: str, lookup: Lookup) -> dict[str, Any]:
    """One check of a claim: its value, bound and whether it holds."""
    metric, at, case_name = ref.partition("@")
    case = case_name if at else None
    if not at and metric in _comparisons(spec):  # a cross-run comparison
        comp = _comparisons(spec)[metric]
        values = [lookup(run, comp.metric, _first_case(spec, run)) for run in comp.runs]
        value = comparison_value(comp.kind, values)
        ok = passes(value, comp.min, comp.max, comp.strict)
        return {"check": ref, "value": value, "min": comp.min, "max": comp.max, "holds": ok}
    run = spec.runs.get(case)
    value = lookup(run, metric, case) if run else None
    crits = _criteria_of(spec, metric, case)
    ok = bool(crits) and all(passes(value, c.min, c.max) for c in crits)
    lo = max((c.min for c in crits if c.min is not None), default=None)
    hi = min((c.max for c in crits if c.max is not None), default=None)
    return {"check": ref, "value": value, "min": lo, "max": hi, "holds": ok}


def _comparisons(spec: ClaimSpec) -> dict[str, Any]:
    report = spec.scenario_model.report
    return {c.name: c for c in report.comparisons} if report else {}


def _first_case(spec: ClaimSpec, run: str) -> str | None:
    return next((case for case, name in spec.runs.items() if name == run), None)


def grade(spec: ClaimSpec, lookup: Lookup) -> Graded:
    """The claim's verdict with the values of its checks."""
    paper = [check_value(spec, ref, lookup) for ref in spec.claim.checks]
    ext = [check_value(spec, ref, lookup) for ref in spec.claim.extension_checks]
    if all(c["holds"] for c in paper):
        verdict = "reproduced"
    elif ext and all(c["holds"] for c in ext):
        verdict = "reproduced_with_extension"
    else:
        verdict = "not_reproduced"
    return Graded(
        verdict, [{**c, "law": "paper"} for c in paper] + [{**c, "law": "extension"} for c in ext]
    )


def _holds(spec: ClaimSpec, case: str | None, lookup: Lookup) -> bool:
    """Whether the claim holds for the law of ``case``: every paper-law check when the case is
    one of the paper's law, every extension check when it is an extension."""
    law = next((c.law for c in spec.scenario_model.cases if c.name == case), None)
    ext = law not in (None, "paper") and bool(spec.claim.extension_checks)
    refs = spec.claim.extension_checks if ext else spec.claim.checks
    return all(check_value(spec, ref, lookup)["holds"] for ref in refs)


def perturbed_lookup(
    spec: ClaimSpec, ctx: ReportContext, out: Path, changes: dict[str | None, dict[str, Any]]
) -> Lookup:
    """The report's metric lookup with each case of ``changes`` re-run (native twins) with
    its changes."""
    rerun_metrics = {
        (spec.runs.get(case), case): rerun(spec, ctx, out / (case or "run"), case, changed)
        for case, changed in changes.items()
    }

    def lookup(name: str, metric: str, at: str | None) -> float | None:
        if (name, at) in rerun_metrics:
            value = rerun_metrics[(name, at)].get(metric)
            return None if value is None else float(value)
        return ctx.results.metric(name, metric, at)

    return lookup


def rerun(
    spec: ClaimSpec, ctx: ReportContext, out: Path, case: str | None, changes: dict[str, Any]
) -> dict[str, float]:
    """Metrics of one case of the claim's scenario re-run with the report run's overrides and
    ``changes``, every block as its native twin; {} when the run fails."""
    from kneecosim.app.native import native_scenario
    from kneecosim.orchestration.runner import run_scenario

    scenario = spec.scenario_model
    run = ctx.registry.runs[spec.runs[case]]
    if case is not None:
        scenario = scenario.model_copy(
            update={"cases": [c for c in scenario.cases if c.name == case]}
        )
    scenario, _ = native_scenario(scenario)
    overrides = {**run.overrides, **changes}
    overrides = {k: v for k, v in overrides.items() if not k.endswith("measure_solve_time")}
    try:
        summary = run_scenario(scenario, out, ctx.resolve, overrides, figure=False)
    except Exception:  # noqa: BLE001 - a failed re-run grades as not measured
        return {}
    entry = (summary.get("cases") or [summary])[0]
    return dict(entry.get("metrics", {})) if entry.get("status") == "ok" else {}


def fragility(spec: ClaimSpec, ctx: ReportContext, out: Path, base: Lookup) -> list[dict[str, Any]]:
    """Each scan of the claim: where the claim holds around the chosen value, knife-edge flag."""
    found = []
    for n, scan in enumerate(spec.claim.fragility):
        points = {scan.chosen: _holds(spec, scan.case, base)}
        for i, value in enumerate(scan.values):
            folder = out / f"{n}_{i}"
            look = perturbed_lookup(spec, ctx, folder, {scan.case: {scan.parameter: value}})
            points[value] = _holds(spec, scan.case, look)
        found.append(interval(scan.parameter, scan.chosen, points))
    return found


def interval(parameter: str, chosen: float, points: dict[float, bool]) -> dict[str, Any]:
    """The scanned interval around ``chosen`` over which the claim holds (the outermost scan
    points that still hold), knife-edge when narrower than ±10 % of the chosen value."""
    values = sorted(points)
    i = values.index(chosen)
    lo = hi = None
    if points[chosen]:
        a = b = i
        while a > 0 and points[values[a - 1]]:
            a -= 1
        while b < len(values) - 1 and points[values[b + 1]]:
            b += 1
        lo, hi = values[a], values[b]
    margin = KNIFE_EDGE * abs(chosen)
    knife = lo is None or lo > chosen - margin or hi < chosen + margin
    return {
        "parameter": parameter,
        "chosen": chosen,
        "holds_from": lo,
        "holds_to": hi,
        "knife_edge": knife,
        "scanned": [{"value": v, "holds": points[v]} for v in values],
    }


def evaluate_claims(
    ctx: ReportContext,
    experiments: set[str],
    out: Path,
    log: Callable[[str], None],
    scans: bool = True,
) -> list[dict[str, Any]]:
    """Every claim of the selected experiments graded, re-run perturbed and (``scans``) its
    chosen values scanned."""
    graded = []
    base: Lookup = ctx.results.metric
    for spec in claim_specs(ctx, experiments):
        claim = spec.claim
        mine = grade(spec, base)
        log(f"claim {claim.name}: {mine.verdict}; re-running {claim.falsified_by.label}")
        pert = claim.falsified_by
        changes = {pert.case: dict(pert.set), **{k: dict(v) for k, v in pert.others.items()}}
        look = perturbed_lookup(spec, ctx, out / "falsify" / claim.name, changes)
        turned = grade(spec, look)
        scanned = fragility(spec, ctx, out / "fragility" / claim.name, base) if scans else []
        graded.append(
            {
                "name": claim.name,
                "scenario": spec.scenario.name,
                "experiment": claim.experiment,
                "figure": claim.figure,
                "statement": claim.statement,
                "paper": claim.paper,
                "ours": ours_text(mine),
                "tolerance": claim.tolerance,
                "tolerance_source": claim.tolerance_source,
                "law": "extension" if mine.verdict == "reproduced_with_extension" else "paper",
                "verdict": mine.verdict,
                "checks": mine.checks,
                "falsified_by": {
                    "perturbation": pert.label,
                    "case": pert.case,
                    "set": dict(pert.set),
                    "others": {k: dict(v) for k, v in pert.others.items()},
                    "verdict": turned.verdict,
                    "turns_verdict": turned.verdict != mine.verdict,
                    "checks": turned.checks,
                },
                "fragility": scanned,
            }
        )
    return graded


def ours_text(graded: Graded) -> str:
    """The checks' values, as the report shows them."""
    parts = []
    for c in graded.checks:
        bound = " and ".join(
            ([f">= {fmt(c['min'])}"] if c["min"] is not None else [])
            + ([f"<= {fmt(c['max'])}"] if c["max"] is not None else [])
        )
        mark = "holds" if c["holds"] else "fails"
        law = " [extension]" if c["law"] == "extension" else ""
        parts.append(f"{c['check']}{law} = {fmt(c['value'])} ({bound}: {mark})")
    return "; ".join(parts)


def headline(claims: list[dict[str, Any]]) -> str:
    """'N of M claims reproduced by the paper's law, K more only with an extension, J not'."""
    count = {v: sum(c["verdict"] == v for c in claims) for v in VERDICTS}
    return (
        f"{count['reproduced']} of {len(claims)} claims reproduced by the paper's law, "
        f"{count['reproduced_with_extension']} more only with an extension, "
        f"{count['not_reproduced']} not reproduced"
    )


def runs_claims_read(specs: list[ClaimSpec]) -> list[str]:
    """The report runs whose metrics the claims' checks read."""
    needed: list[str] = []
    for spec in specs:
        comparisons = _comparisons(spec)
        for ref in spec.claim.checks + spec.claim.extension_checks:
            metric, at, case = ref.partition("@")
            if not at and metric in comparisons:
                names = comparisons[metric].runs
            else:
                names = [spec.runs[case if at else None]]
            needed += [n for n in names if n not in needed]
    return needed
