"""Figures from a scenario's ``[plot]`` layout: stacked panels of recorded signals against time."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402

Arrays = dict[str, np.ndarray]


#: Panel ``legend`` values: beside the panel on the right (default), below the figure, or none.
#: A legend never sits inside the axes, so it cannot cover a curve.
LEGEND_PLACES = ("right", "below", "none")


#: lines one panel holds at most; beyond it the runs are drawn as small multiples (a column of
#: panels per group of runs, the paper's law apart from the extensions)
MAX_LINES = 6
#: the colours of the lines in a panel, none repeated (black is kept for shared signals)
COLOURS = tuple(f"C{i}" for i in range(10))


def line_style(law: str | None) -> str:
    """The paper's law solid, anything else (extension, hypothesis) dashed."""
    return "-" if law in (None, "", "paper") else "--"


def _legend(ax: Any, place: str, earlier: list[set[tuple[str, str, str]]]) -> None:
    """A legend beside the panel, unless it only repeats an earlier panel's of the same column
    (same labels, colours and styles, e.g. one curve per case in every panel)."""
    if place not in LEGEND_PLACES:
        raise ValueError(
            f"legend = '{place}': choose one of {', '.join(LEGEND_PLACES)} "
            "(legends are kept off the data)"
        )
    handles, labels = ax.get_legend_handles_labels()
    if place == "none" or not handles:
        return
    entries = {
        (lab, to_hex(h.get_color()), str(h.get_linestyle())) for h, lab in zip(handles, labels)
    }
    if any(entries <= seen for seen in earlier):
        return
    earlier.append(entries)
    if place == "right":
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    elif place == "below" and ax.get_gridspec().get_geometry()[1] == 1:
        # below the whole figure (under the time axis), never between two panels
        ax.figure.legend(handles, labels, fontsize=8, loc="outside lower center", ncol=2)
    else:  # small multiples: beside the panel, the column's width makes room for it
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def run_groups(laws: list[str | None], lines_per_run: int) -> list[list[int]]:
    """The runs (indices) of each column: all in one when a panel holds at most
    :data:`MAX_LINES` lines, else the paper's law apart from the rest, in groups that fit."""
    if len(laws) * lines_per_run <= MAX_LINES:
        return [list(range(len(laws)))]
    per = max(1, MAX_LINES // max(1, lines_per_run))
    groups: list[list[int]] = []
    for paper in (True, False):
        members = [i for i, law in enumerate(laws) if (line_style(law) == "-") == paper]
        n = -(-len(members) // per) if members else 0
        size = -(-len(members) // n) if n else 0  # even groups: 9 runs -> 5 + 4
        groups += [members[k : k + size] for k in range(0, len(members), size)] if n else []
    return groups


def draw_runs(layout: dict[str, Any], runs: list[tuple[Any, ...]]) -> Any:
    """Draw every panel of ``layout`` for each (label, data[, law]) run; return the Figure.

    Panel keys: ``signals`` (columns), ``labels``, ``scale`` (one factor or one per signal),
    ``ylabel``, ``ylim``, ``styles`` (matplotlib format strings), ``title``, ``shared`` (signals
    equal in every run, drawn once) and ``legend`` (one of :data:`LEGEND_PLACES`). Every line
    of a panel has its own colour; a run's law (``"paper"`` by default) is drawn solid, any
    other (an extension, a hypothesis) dashed. When a panel would hold more than
    :data:`MAX_LINES` lines, the runs are split into columns of panels (small multiples).
    """
    panels = layout.get("panels") or []
    if not panels:
        raise ValueError("the scenario has no [[plot.panels]] to draw")
    laws = [r[2] if len(r) > 2 else "paper" for r in runs]
    own = max(len([s for s in p["signals"] if s not in p.get("shared", [])]) for p in panels)
    groups = run_groups(laws, own)
    width = 7.0 if len(groups) == 1 else 4.6 * len(groups) + 1.5
    fig, axes = plt.subplots(
        len(panels),
        len(groups),
        sharex=True,
        sharey="row",
        figsize=(width, 1.0 + 2.1 * len(panels)),
        squeeze=False,
        layout="constrained",
    )
    multi = len(runs) > 1
    for col, group in enumerate(groups):
        legends: list[set[tuple[str, str, str]]] = []
        for ax, panel in zip(axes[:, col], panels):
            _draw_panel(ax, panel, [runs[i] for i in group], [laws[i] for i in group], multi)
            ax.set_ylabel(panel.get("ylabel", "") if col == 0 else "")
            if "ylim" in panel:
                ax.set_ylim(*panel["ylim"])
            if panel.get("title"):
                ax.set_title(panel["title"], fontsize=10)
            ax.grid(True, alpha=0.3)
            _legend(ax, panel.get("legend", "right"), legends)
        axes[-1, col].set_xlabel("time (s)")
        if len(groups) > 1:
            paper = all(line_style(laws[i]) == "-" for i in group)
            axes[0, col].set_title(
                "the paper's law" if paper else "extensions (dashed)", fontsize=10
            )
    if layout.get("title"):
        fig.suptitle(layout["title"], fontsize=11)
    return fig


def _draw_panel(
    ax: Any, panel: dict[str, Any], runs: list[tuple[Any, ...]], laws: list[str], multi: bool
) -> None:
    """One panel's lines: shared signals once in their own style, every other line in a colour
    of its own, solid for the paper's law and dashed otherwise."""
    signals = panel["signals"]
    shared = panel.get("shared", [])  # signals equal in every run: drawn once
    per_run = multi and len([s for s in signals if s not in shared]) == 1
    labels = panel.get("labels", signals)
    scales = panel.get("scale", 1.0)
    scales = scales if isinstance(scales, list) else [scales] * len(signals)
    styles = panel.get("styles", [None] * len(signals))
    colour = iter(COLOURS)
    for r, (run, law) in enumerate(zip(runs, laws)):
        run_label, data = run[0], run[1]
        t = data["time"]
        for i, (sig, lab, sc) in enumerate(zip(signals, labels, scales)):
            if sig not in data:
                continue
            if sig in shared:
                if r > 0:
                    continue
                style = styles[i] if i < len(styles) and styles[i] else "k:"
                ax.plot(t, data[sig] * sc, style, label=lab, lw=1.0)
                continue
            if not multi:
                name = lab
            elif per_run:
                name = run_label
            else:
                name = f"{lab} ({run_label})"
            ax.plot(t, data[sig] * sc, line_style(law), color=next(colour), label=name, lw=1.2)


def save_figure(fig: Any, path: Path, extra_formats: tuple[str, ...] = (), dpi: int = 150) -> Path:
    """Save ``fig`` as ``path`` (PNG) and beside it in each of ``extra_formats`` (svg, pdf).

    The bounding box is fitted to the drawing, so legends beside the panels are kept whole.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        for target, options in [(path, {"dpi": dpi})] + [
            (path.with_suffix(f".{fmt}"), {}) for fmt in extra_formats
        ]:  # each to a new file renamed over the target: never written through a link
            tmp = target.with_name(f".{target.stem}.{os.getpid()}.tmp{target.suffix}")
            fig.savefig(tmp, bbox_inches="tight", **options)
            os.replace(tmp, target)
    finally:
        plt.close(fig)
    return path


def plot_runs(
    layout: dict[str, Any],
    runs: list[tuple[str, Arrays]],
    path: Path,
    extra_formats: tuple[str, ...] = (),
) -> Path:
    """Draw ``layout`` (see :func:`draw_runs`) and save it as a PNG plus ``extra_formats``."""
    fig = draw_runs(layout, runs)
    return save_figure(fig, path, tuple(extra_formats), dpi=int(layout.get("dpi", 150)))
