"""Figures from a scenario's ``[plot]`` layout: stacked panels of recorded signals against time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

Arrays = dict[str, np.ndarray]


def plot_runs(layout: dict[str, Any], runs: list[tuple[str, Arrays]], path: Path) -> Path:
    """Draw every panel of ``layout`` for each (label, data) run and save a PNG.

    Panel keys: ``signals`` (columns), ``labels``, ``scale`` (one factor or one per signal),
    ``ylabel``, ``ylim``, ``styles`` (matplotlib format strings), ``title``.
    """
    panels = layout.get("panels") or []
    if not panels:
        raise ValueError("the scenario has no [[plot.panels]] to draw")
    fig, axes = plt.subplots(
        len(panels), 1, sharex=True, figsize=(7.0, 1.0 + 2.1 * len(panels)), squeeze=False
    )
    multi = len(runs) > 1
    for ax, panel in zip(axes[:, 0], panels):
        signals = panel["signals"]
        labels = panel.get("labels", signals)
        scales = panel.get("scale", 1.0)
        scales = scales if isinstance(scales, list) else [scales] * len(signals)
        styles = panel.get("styles", [None] * len(signals))
        for r, (run_label, data) in enumerate(runs):
            t = data["time"]
            for i, (sig, lab, sc) in enumerate(zip(signals, labels, scales)):
                if sig not in data:
                    continue
                shared = panel.get("shared", [])  # signals equal in every run: draw once
                default = "k--" if sig in shared else "-"
                style = styles[i] if i < len(styles) and styles[i] else default
                if multi and sig in shared and r > 0:
                    continue
                name = lab if not multi or sig in shared else f"{lab} ({run_label})"
                ax.plot(t, data[sig] * sc, style, label=name, lw=1.0 if sig in shared else 1.2)
        ax.set_ylabel(panel.get("ylabel", ""))
        if "ylim" in panel:
            ax.set_ylim(*panel["ylim"])
        if panel.get("title"):
            ax.set_title(panel["title"], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc=panel.get("legend", "best"))
    axes[-1, 0].set_xlabel("time (s)")
    if layout.get("title"):
        fig.suptitle(layout["title"], fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=int(layout.get("dpi", 150)))
    plt.close(fig)
    return path
