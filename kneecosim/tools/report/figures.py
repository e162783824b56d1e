"""An experiment's figure: a run's own figure.png, or its runs overlaid in one layout."""

from __future__ import annotations

from pathlib import Path

from kneecosim.tools.report.registry import Experiment
from kneecosim.tools.report.run import ReportContext


def experiment_figure(exp: Experiment, ctx: ReportContext, out: Path) -> tuple[Path | None, str]:
    """(figure path or None, a note when runs are missing from it)."""
    results = ctx.results
    if len(exp.figure) == 1:
        run = results.runs[exp.figure[0]]
        path = run.summary.get("figure")
        if path and Path(path).exists():
            target = out / "figures" / f"{exp.key}.png"
            target.write_bytes(Path(path).read_bytes())
            return target, ""
        return None, f"no figure: {run.error or run.summary.get('message', 'run failed')}"
    from kneecosim.orchestration.outputs.plotting import plot_runs  # matplotlib: only when drawing

    runs = figure_runs(exp, ctx)
    if not runs:
        return None, "no figure: the runs failed"
    layout = results.runs[exp.figure[0]].scenario.plot.layout()
    layout["title"] = exp.title
    target = plot_runs(layout, runs, out / "figures" / f"{exp.key}.png")
    every = sum(len(results.runs[n].cases) for n in exp.figure if n in results.runs)
    note = "" if len(runs) == every else "some runs failed and are not drawn"
    return target, note


def figure_runs(exp: Experiment, ctx: ReportContext) -> list[tuple[str, dict, str]]:
    """(label, data, law) of every case of the runs the experiment's figure overlays: a run of
    one case under its report label, a run of several under each case's label."""
    found = []
    for name in exp.figure:
        result = ctx.results.runs.get(name)
        cases = [c for c in result.cases if c.status == "ok"] if result else []
        for c in cases:
            data = c.data()
            if len(data["time"]) <= 1:
                continue
            own = exp.labels.get(name, ctx.registry.label(name))
            label = c.label if len(result.cases) > 1 else own
            found.append((label, data, c.law or "paper"))
    return found
