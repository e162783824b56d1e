"""The report page: a Jinja2 template (package data) filled from the sections' data."""

from __future__ import annotations

import base64
import fnmatch
import os
from datetime import datetime
from importlib.resources import files
from typing import Any

import jinja2

from kneecosim.tools.report.analysis import NOTES
from kneecosim.tools.report.checks import Check, Row, fill_note, fmt
from kneecosim.tools.report.muscle_table import fibre_length_report
from kneecosim.tools.report.provenance import parameter_tables, run_parameters, software_versions
from kneecosim.tools.report.run import ReportContext

TEMPLATE = "report.html.j2"


def _template() -> jinja2.Template:
    text = (files("kneecosim.tools.report") / "templates" / TEMPLATE).read_text(encoding="utf-8")
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    return env.from_string(text)


def shown(c: Check) -> str:
    """A check's measured value as the page shows it."""
    return c.shown if c.shown is not None else fmt(c.value, digits=4)


def _mark(passed: bool | None) -> str:
    return "n/a" if passed is None else "PASS" if passed else "FAIL"


def _listed(checks: list[Check]) -> str:
    """Several checks' values in one cell: 'label [run]: value; ...'."""
    if len(checks) == 1:
        return shown(checks[0])
    same_label = len({c.label for c in checks}) == 1
    return "; ".join(
        f"{c.where if same_label else c.label + (f' [{c.where}]' if c.where else '')}: {shown(c)}"
        for c in checks
    )


def _rows(rows: list[Row], checks: list[Check]) -> list[dict[str, str]]:
    out = []
    for r in rows:
        linked = [c for c in checks if r.check and fnmatch.fnmatchcase(c.key, r.check)]
        ours = r.ours if r.ours is not None else (_listed(linked) if linked else "not measured")
        mark = _mark(all(c.passed for c in linked)) if linked else _mark(None)
        out.append(
            {"quantity": r.quantity, "paper": r.paper, "ours": ours, "note": r.note, "mark": mark}
        )
    return out


def _runs(section: dict[str, Any], ctx: ReportContext) -> list[dict[str, Any]]:
    rows = []
    for name in section["exp"].runs:
        run = ctx.results.runs[name]
        overrides = ", ".join(f"{k} = {v}" for k, v in run.spec.overrides.items()) or "none"
        for i, c in enumerate(run.cases):
            whole = fmt(run.wall, "s") + (
                f" (all {len(run.cases)} cases)" if len(run.cases) > 1 else ""
            )
            earlier = "" if name in section["new_runs"] else " (run for an earlier experiment)"
            law = next((k for k in run.scenario.cases if k.name == c.name), None)
            rows.append(
                {
                    "run": name + (f"/{c.name}" if c.name else ""),
                    "scenario": run.spec.scenario.name,
                    "overrides": overrides,
                    "law": (law.law or "")
                    + (f": {fill_note(law.note, c.metrics)}" if law and law.note else "")
                    if law
                    else "",
                    "status": c.status + ("" if c.status == "ok" else f": {c.message}"),
                    "loop": fmt(c.loop_wall, "s"),
                    "rtf": fmt(c.real_time_factor),
                    "whole": "" if i else whole + earlier,
                }
            )
        if run.error:
            rows.append(
                {
                    "run": name,
                    "scenario": run.spec.scenario.name,
                    "overrides": overrides,
                    "law": "",
                    "status": f"error: {run.error}",
                    "loop": "",
                    "rtf": "",
                    "whole": "",
                }
            )
    return rows


def _check_row(c: Check) -> dict[str, str]:
    return {
        "key": c.key,
        "label": c.label,
        "where": c.where,
        "source": c.source,
        "bound": c.bound,
        "value": shown(c),
        "mark": _mark(c.passed),
        "claims": ", ".join(c.claims),
    }


VERDICT_MARK = {
    "reproduced": "PASS",
    "reproduced_with_extension": "EXT",
    "not_reproduced": "FAIL",
}


def claim_rows(claims: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The claims as the page shows them."""
    out = []
    for c in claims:
        f = c["falsified_by"]
        scans = [
            f"{s['parameter']} (chosen {fmt(s['chosen'])}): holds "
            + (
                f"over [{fmt(s['holds_from'])}, {fmt(s['holds_to'])}]"
                if s["holds_from"] is not None
                else "not at the chosen value"
            )
            + (" KNIFE-EDGE" if s["knife_edge"] else "")
            + " (scanned: "
            + ", ".join(
                f"{fmt(p['value'])} {'holds' if p['holds'] else 'fails'}" for p in s["scanned"]
            )
            + ")"
            for s in c["fragility"]
        ]
        out.append(
            {
                **c,
                "mark": VERDICT_MARK[c["verdict"]],
                "falsified": f"{f['perturbation']}"
                + (f" (case {f['case']})" if f["case"] else "")
                + f": {f['verdict']}"
                + ("" if f["turns_verdict"] else " (verdict NOT turned)"),
                "scans": scans,
            }
        )
    return out


def _section(s: dict[str, Any], ctx: ReportContext, claims: list[dict[str, Any]]) -> dict[str, Any]:
    exp, checks = s["exp"], [c for c in s["checks"] if c.kind == "claim"]
    figure = None
    if s["figure"] is not None:
        figure = "data:image/png;base64," + base64.b64encode(s["figure"].read_bytes()).decode()
    return {
        "key": exp.key,
        "title": exp.title,
        "what": exp.what,
        "rows": _rows(s["rows"], checks),
        "note": NOTES.get(exp.key, ""),
        "checks": [_check_row(c) for c in checks],
        "claims": claim_rows([c for c in claims if c["experiment"] == exp.key]),
        "figure": figure,
        "wants_figure": bool(exp.figure),
        "figure_note": s["figure_note"],
        "runs": _runs(s, ctx) if exp.runs else [],
        "parameters": [
            {
                "run": n,
                "scenario": ctx.results.runs[n].spec.scenario.name,
                "rows": run_parameters(ctx.results.runs[n], ctx.resolve),
            }
            for n in exp.runs
        ],
        "measure_error": (s["measured"] or {}).get("error"),
        "time": f"{s['time']:.1f}",
    }


def render(
    sections: list[dict[str, Any]],
    ctx: ReportContext,
    started: datetime,
    total: float,
    build_time: float,
    fmus: list[str],
    load_at_start: tuple[float, ...],
    sensitivity: list[dict[str, Any]] = (),
    claims: list[dict[str, Any]] | None = None,
) -> str:
    """The whole self-contained index.html."""
    from kneecosim.tools.report.claims import headline

    claims = claims or []
    checks = [c for s in sections for c in s["checks"]]
    invariants = [c for c in checks if c.kind == "invariant"]
    failed = [c for c in checks if not c.passed and c.kind == "claim"]
    timing = [["FMU build / up-to-date check", ", ".join(fmus), f"{build_time:.1f} s"]]
    timing += [
        [s["exp"].key, ", ".join(s["new_runs"]) or "-", f"{s['time']:.1f} s"] for s in sections
    ]
    timing.append(["total", "", f"{total:.1f} s"])
    return _template().render(
        figures=sum(1 for s in sections if s["figure"] is not None),
        started=started.strftime("%Y-%m-%d %H:%M UTC"),
        total=f"{total:.1f}",
        headline=headline(claims),
        claims=claim_rows(claims),
        not_reproduced=[c for c in claims if c["verdict"] != "reproduced"],
        invariants=[{**_check_row(c), "anchor": c.experiment} for c in invariants],
        invariants_passed=sum(c.passed for c in invariants),
        cpus=os.cpu_count(),
        load_start=f"{load_at_start[0]:.2f}",
        load_end=f"{os.getloadavg()[0]:.2f}",
        failed=[
            {
                "anchor": c.experiment,
                "key": c.key,
                "label": c.label,
                "value": shown(c),
                "bound": c.bound,
            }
            for c in failed
        ],
        sections=[_section(s, ctx, claims) for s in sections],
        parameter_tables=parameter_tables(),
        fibre_table=fibre_length_report(),
        software=software_versions(),
        timing=timing,
        sensitivity=list(sensitivity),
    )
