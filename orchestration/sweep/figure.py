"""The sweep figure: envelope of one recorded signal over the runs, histograms of the metrics."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np


def _trajectory(results: Path, signal: str) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        with open(results, encoding="utf-8") as f:
            names = f.readline().strip().split(",")
        column = names.index(signal)
        data = np.loadtxt(results, delimiter=",", skiprows=1, usecols=(0, column), ndmin=2)
    except (OSError, ValueError):
        return None
    return data[:, 0], data[:, 1]


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def plot_sweep(
    path: Path,
    runs_dir: Path,
    header: list[str],
    rows: list[list[str]],
    groups: list[str],
    signal: str,
    scale: float,
    ylabel: str,
    reference: str | None,
    percentiles: tuple[float, float],
    metrics: list[str],
    title: str,
    metric_labels: dict[str, str] | None = None,
    signal_label: str | None = None,
) -> Path:
    """Envelope (min/max, percentile band, median) of ``signal`` over the successful runs, one
    colour per grid point (up to 6, else all together), and a histogram of each metric."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    status = header.index("status")
    if len(set(groups)) > 6:
        groups = [""] * len(groups)
    labels = list(dict.fromkeys(groups))
    group_of = {r[0]: g for r, g in zip(rows, groups)}
    ok_rows = [r for r in rows if r[status] == "ok"]
    cols = 3
    metrics = [m for m in metrics if m in header]
    hist_rows = math.ceil(len(metrics) / cols)
    fig = plt.figure(figsize=(11, 4.2 + 2.6 * hist_rows))
    grid = fig.add_gridspec(1 + hist_rows, cols, height_ratios=[1.6] + [1.0] * hist_rows)
    ax = fig.add_subplot(grid[0, :])
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    t_ref = ref_data = None
    for k, label in enumerate(labels):
        members = [r for r in ok_rows if group_of[r[0]] == label]
        curves, t_common = [], None
        for r in members:
            tr = _trajectory(runs_dir / r[0] / "results.csv", signal)
            if tr is None:
                continue
            t, y = tr
            if t_common is None:
                t_common = t
            curves.append(np.interp(t_common, t, y) * scale)
            if reference and t_ref is None:
                ref_data = _trajectory(runs_dir / r[0] / "results.csv", reference)
                t_ref = t if ref_data is not None else None
        if not curves:
            continue
        y = np.vstack(curves)
        c = colours[k % len(colours)]
        name = label or "all runs"
        lo, hi = np.percentile(y, percentiles, axis=0)
        ax.fill_between(t_common, y.min(axis=0), y.max(axis=0), color=c, alpha=0.15, lw=0)
        ax.fill_between(
            t_common,
            lo,
            hi,
            color=c,
            alpha=0.35,
            lw=0,
            label=f"{name}: {percentiles[0]:g}-{percentiles[1]:g} % ({len(curves)} runs)",
        )
        ax.plot(t_common, np.median(y, axis=0), color=c, lw=1.2, label=f"{name}: median")
    if ref_data is not None:
        ax.plot(ref_data[0], ref_data[1] * scale, "k--", lw=1.0, label=reference)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    shown = signal_label or signal
    ax.set_title(f"{shown} ({signal}): min/max (light), percentile band, median", fontsize=10)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # beside the panel, never on the curves; it also
        # names the histograms' colours (same order), so they need no legend of their own
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    for i, metric in enumerate(metrics):
        hax = fig.add_subplot(grid[1 + i // cols, i % cols])
        column = header.index(metric)
        values = {
            lab: np.array([_number(r[column]) for r in ok_rows if group_of[r[0]] == lab])
            for lab in labels
        }
        finite = [v[np.isfinite(v)] for v in values.values()]
        every = np.concatenate(finite) if finite else np.zeros(0)
        hidden = sum(int(np.count_nonzero(~np.isfinite(v))) for v in values.values())
        if every.size:
            bins = np.histogram_bin_edges(every, bins=min(30, max(5, every.size // 4)))
            for k, (lab, v) in enumerate(values.items()):
                v = v[np.isfinite(v)]
                if v.size:
                    c = colours[k % len(colours)]
                    hax.hist(v, bins=bins, color=c, alpha=0.55, label=lab or None)
        else:
            hax.text(0.5, 0.5, "no finite value", ha="center", va="center", transform=hax.transAxes)
        name = (metric_labels or {}).get(metric, metric.replace("_", " "))
        hax.set_title(name + (f" ({hidden} not finite)" if hidden else ""), fontsize=9)
        hax.set_xlabel(name, fontsize=8)
        hax.set_ylabel("runs", fontsize=8)
        hax.tick_params(labelsize=8)
        hax.grid(True, alpha=0.3)
    failed = sum(r[status] == "failed" for r in rows)
    fig.suptitle(f"{title} ({len(ok_rows)} ok, {failed} failed)", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)
    return path
