"""Every report figure as a reviewer needs it: in each panel every line has its own colour and
style (the paper's law solid, extensions dashed, no colour repeated), a panel holds at most
six lines (more runs become small multiples), and no title, legend or panel box overlaps
another. Checked on the matplotlib Figure of each experiment, drawn with each case's laws and
labels from the scenario files (synthetic signals: the layout does not depend on the values)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_hex

from kneecosim.orchestration.outputs.plotting import MAX_LINES, draw_runs
from kneecosim.orchestration.scenario.schema import load_scenario
from kneecosim.tools.report.registry import load_registry

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
REGISTRY = load_registry(SCENARIOS)
FIGURES = [e for e in REGISTRY.experiments if e.figure]


def _synthetic(scenario, k: int) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, scenario.simulation.stop_time, 400)
    columns = {c for p in scenario.plot.layout()["panels"] for c in p["signals"]}
    return {"time": t, **{c: np.sin(t + 0.3 * k) + 0.1 * k for c in columns}}


def figure_of(exp):
    """The experiment's figure as the report draws it: one run's cases, or several runs."""
    runs, k = [], 0
    for name in exp.figure:
        spec = REGISTRY.runs[name]
        scenario = load_scenario(spec.scenario)
        cases = [c for c in scenario.cases if spec.cases is None or c.name in spec.cases]
        for case in cases or [None]:
            label = case.display if case and (len(exp.figure) == 1 or len(cases) > 1) else None
            label = label or exp.labels.get(name, spec.label)
            runs.append((label, _synthetic(scenario, k), (case.law if case else None) or "paper"))
            k += 1
    layout = load_scenario(REGISTRY.runs[exp.figure[0]].scenario).plot.layout()
    if len(exp.figure) > 1:
        layout["title"] = exp.title
    return draw_runs(layout, runs), runs


def overlaps(fig) -> list[str]:
    """Pairs of boxes (panels, legends, titles) that overlap."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [(f"panel {i}", ax.get_window_extent(r)) for i, ax in enumerate(fig.axes)]
    for i, ax in enumerate(fig.axes):
        if ax.get_legend() is not None:
            boxes.append((f"legend {i}", ax.get_legend().get_window_extent(r)))
        if ax.title.get_text():
            boxes.append((f"title {i}", ax.title.get_window_extent(r)))
    for i, legend in enumerate(fig.legends):
        boxes.append((f"figure legend {i}", legend.get_window_extent(r)))
    if fig._suptitle is not None:
        boxes.append(("figure title", fig._suptitle.get_window_extent(r)))
    found = []
    for (a, box_a), (b, box_b) in itertools.combinations(boxes, 2):
        if box_a.width and box_b.width and box_a.overlaps(box_b):
            found.append(f"{a} / {b}")
    return found


@pytest.mark.parametrize("exp", FIGURES, ids=[e.key for e in FIGURES])
def test_every_line_is_distinguishable_and_nothing_overlaps(exp):
    import matplotlib.pyplot as plt

    fig, runs = figure_of(exp)
    try:
        laws = {label: law for label, _, law in runs}
        for ax in fig.axes:
            lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
            assert len(lines) <= MAX_LINES + 1, (exp.key, len(lines))  # + a shared set point
            looks = [(to_hex(ln.get_color()), ln.get_linestyle()) for ln in lines]
            assert len(set(looks)) == len(looks), (exp.key, looks)
            colours = [c for c, _ in looks]
            assert len(set(colours)) == len(colours), (exp.key, colours)
            for ln in lines:
                label = ln.get_label()
                own = (lab for lab in laws if label == lab or label.endswith(f"({lab})"))
                run = next(own, None)
                if run is not None:
                    want = "-" if laws[run] == "paper" else "--"
                    assert ln.get_linestyle() == want, (exp.key, label)
        assert overlaps(fig) == [], exp.key
    finally:
        plt.close(fig)


def test_a_crowded_figure_becomes_small_multiples_and_overlap_is_detected():
    """Thirteen runs (nine of the paper's law, four extensions) are split, never mixed; a
    legend moved onto a panel is caught."""
    import matplotlib.pyplot as plt

    t = np.linspace(0, 1, 50)
    laws = ["paper"] * 9 + ["extension"] * 4
    runs = [(f"r{k}", {"time": t, "a.x": t * k}, law) for k, law in enumerate(laws)]
    fig = draw_runs({"panels": [{"signals": ["a.x"]}]}, runs)
    try:
        counts = [len(ax.get_lines()) for ax in fig.axes]
        assert len(fig.axes) == 3 and max(counts) <= MAX_LINES and sum(counts) == 13
        styles = [{ln.get_linestyle() for ln in ax.get_lines()} for ax in fig.axes]
        assert styles == [{"-"}, {"-"}, {"--"}]
        assert overlaps(fig) == []
        fig.axes[0].legend(loc="upper right")
        assert overlaps(fig)
    finally:
        plt.close(fig)
