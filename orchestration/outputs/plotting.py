"""Figures from a scenario's ``[plot]`` layout: stacked panels of recorded signals against time."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402

Arrays = dict[str, np.ndarray]


#: Panel ``legend`` values: beside the panel on the right (default), below it, or none. A legend
#: never sits inside the axes, so it cannot cover a curve.
LEGEND_PLACES = ("right", "below", "none")


def _has_colour(style: str) -> bool:
    """Whether a matplotlib format string names a colour ("k--", "C1-"; markers use no colour
    letters)."""
    return bool(re.search(r"[bgrcmykw]|C\d", style))


def _legend(ax: Any, place: str, earlier: list[set[tuple[str, str]]]) -> None:
    """A legend beside the panel, unless it only repeats an earlier panel's (same labels and
    colours, e.g. one curve per case in every panel)."""
    if place not in LEGEND_PLACES:
        raise ValueError(
            f"legend = '{place}': choose one of {', '.join(LEGEND_PLACES)} "
            "(legends are kept off the data)"
        )
    handles, labels = ax.get_legend_handles_labels()
    if place == "none" or not handles:
        return
    entries = {(lab, to_hex(h.get_color())) for h, lab in zip(handles, labels)}
    if any(entries <= seen for seen in earlier):
        return
    earlier.append(entries)
    if place == "right":
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    else:
        ax.legend(
            fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, borderaxespad=0.0
        )


def draw_runs(layout: dict[str, Any], runs: list[tuple[str, Arrays]]) -> Any:
    """Draw every panel of ``layout`` for each (label, data) run; return the matplotlib Figure.

    Panel keys: ``signals`` (columns), ``labels``, ``scale`` (one factor or one per signal),
    ``ylabel``, ``ylim``, ``styles`` (matplotlib format strings), ``title``, ``shared`` (signals
    equal in every run, drawn once) and ``legend`` (one of :data:`LEGEND_PLACES`).
    """
    panels = layout.get("panels") or []
    if not panels:
        raise ValueError("the scenario has no [[plot.panels]] to draw")
    fig, axes = plt.subplots(
        len(panels), 1, sharex=True, figsize=(7.0, 1.0 + 2.1 * len(panels)), squeeze=False
    )
    multi = len(runs) > 1
    legends: list[set[tuple[str, str]]] = []
    for ax, panel in zip(axes[:, 0], panels):
        signals = panel["signals"]
        shared = panel.get("shared", [])  # signals equal in every run: drawn once
        # one own signal per panel and several runs: one colour and one legend entry per run
        per_run = multi and len([s for s in signals if s not in shared]) == 1
        labels = panel.get("labels", signals)
        scales = panel.get("scale", 1.0)
        scales = scales if isinstance(scales, list) else [scales] * len(signals)
        styles = panel.get("styles", [None] * len(signals))
        for r, (run_label, data) in enumerate(runs):
            t = data["time"]
            for i, (sig, lab, sc) in enumerate(zip(signals, labels, scales)):
                if sig not in data:
                    continue
                default = "k--" if sig in shared else "-"
                style = styles[i] if i < len(styles) and styles[i] else default
                if multi and sig in shared and r > 0:
                    continue
                kw: dict[str, Any] = {"lw": 1.0 if sig in shared else 1.2}
                if sig in shared or not multi:
                    name = lab
                elif per_run:
                    name = run_label
                    if not _has_colour(style):
                        kw["color"] = f"C{r % 10}"
                else:
                    name = f"{lab} ({run_label})"
                ax.plot(t, data[sig] * sc, style, label=name, **kw)
        ax.set_ylabel(panel.get("ylabel", ""))
        if "ylim" in panel:
            ax.set_ylim(*panel["ylim"])
        if panel.get("title"):
            ax.set_title(panel["title"], fontsize=10)
        ax.grid(True, alpha=0.3)
        _legend(ax, panel.get("legend", "right"), legends)
    axes[-1, 0].set_xlabel("time (s)")
    if layout.get("title"):
        fig.suptitle(layout["title"], fontsize=11)
    fig.tight_layout()
    return fig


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
