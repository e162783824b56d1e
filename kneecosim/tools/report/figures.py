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

    runs = []
    for name in exp.figure:
        data = results.data(name)
        if data is not None and len(data["time"]) > 1:
            runs.append((exp.labels.get(name, ctx.registry.label(name)), data))
    if not runs:
        return None, "no figure: the runs failed"
    layout = results.runs[exp.figure[0]].scenario.plot.layout()
    layout["title"] = exp.title
    target = plot_runs(layout, runs, out / "figures" / f"{exp.key}.png")
    note = "" if len(runs) == len(exp.figure) else "some runs failed and are not drawn"
    return target, note
