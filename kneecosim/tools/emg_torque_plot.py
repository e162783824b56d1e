"""Figure of ``identify emg-torque``: posture, halves, estimators, delays, and the data credit."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np


def _legend_beside(ax) -> None:
    """Legend to the right of the panel, never on the curves; long labels wrapped."""
    handles, labels = ax.get_legend_handles_labels()
    wrapped = [textwrap.fill(label, 48) for label in labels]
    ax.legend(handles, wrapped, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
              fontsize=8)  # fmt: skip


def _held_out(halves, key: str) -> np.ndarray:
    """Each half's samples predicted by the fit on the other half."""
    first, second = halves
    out = np.where(first.test, first.estimates[key], np.nan)
    return np.where(second.test, second.estimates[key], out)


def plot_emg_torque(prep, halves, path: Path) -> Path:
    """``emg_torque_figure`` saved to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = emg_torque_figure(prep, halves)
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends beside the panels kept whole
    plt.close(fig)
    return path


def emg_torque_figure(prep, halves):
    """Angle (with the halves and left-out samples), held-out torques of the plain estimators,
    the labelled extensions with their delays, the normalised EMG, and the data credit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from kneecosim.models.uci_emg import UCI_CREDIT

    t = prep.time
    split = 0.5 * (t[0] + t[-1])
    fig, axes = plt.subplots(
        4, 1, figsize=(11, 11), sharex=True, gridspec_kw={"height_ratios": [1, 2, 1.5, 1]}
    )
    for ax in axes:
        ax.fill_between(
            t, 0, 1, where=~prep.valid, transform=ax.get_xaxis_transform(), color="0.9", lw=0
        )
        ax.axvline(split, color="0.3", ls="--", lw=1)
    ax = axes[0]
    ax.plot(t, np.degrees(prep.phi), "k")
    ax.set_ylabel("knee flexion (deg)")
    for x, label in ((0.25, "1st half"), (0.75, "2nd half")):
        ax.text(x, 0.9, label, transform=ax.transAxes, ha="center", fontsize=9)
    ref = np.where(prep.valid, prep.tau_id, np.nan)
    first, second = halves
    ax = axes[1]
    ax.plot(t, ref, "k", lw=2, label=f"inverse dynamics, {prep.posture.name} (reference)")
    for key, colour, label in (
        ("rt_reduced", "C1", "real-time estimator, reduced set"),
        ("offline_reduced", "C0", "offline model (zero-lag), reduced set"),
        ("rt_literature_gain", "C3", "real-time, [AAN] literature set x 1 fitted gain"),
    ):
        a, b = first.scores[key][1], second.scores[key][1]
        ax.plot(
            t,
            np.where(prep.valid, _held_out(halves, key), np.nan),
            colour,
            lw=1.2,
            label=f"{label}: R² {a.r2:.2f} / {b.r2:.2f}, r {a.r:.2f} / {b.r:.2f}",
        )
    ax.set_ylabel("knee extension torque (N m)")
    ax.set_title(
        "each half predicted by the fit on the other half (scores: 2nd half / 1st half)",
        fontsize=9,
    )
    _legend_beside(ax)
    ax = axes[2]
    ax.plot(t, ref, "k", lw=1.5, label="inverse dynamics")
    for key, colour, label, delay in (
        ("rt_reduced_lead", "C2", "real-time + lead T", "lead"),
        ("offline_reduced_emd", "C4", "offline + electromechanical delay d", "emd"),
    ):
        a, b = first.scores[key][1], second.scores[key][1]
        d1, d2 = getattr(first, delay) * 1e3, getattr(second, delay) * 1e3
        ax.plot(
            t,
            np.where(prep.valid, _held_out(halves, key), np.nan),
            colour,
            lw=1.2,
            label=f"{label} = {d1:.0f} / {d2:.0f} ms (extension beyond [AAN]): "
            f"R² {a.r2:.2f} / {b.r2:.2f}, r {a.r:.2f} / {b.r:.2f}",
        )
    a, b = first.scores["rt_causal_headroom"][1], second.scores["rt_causal_headroom"][1]
    ax.plot(
        t,
        np.where(prep.valid, _held_out(halves, "rt_causal_headroom"), np.nan),
        "C5",
        lw=1.2,
        label="real-time, causal fit + normalisation headroom (extension beyond [AAN]): "
        f"R² {a.r2:.2f} / {b.r2:.2f}, r {a.r:.2f} / {b.r:.2f}",
    )
    ax.set_ylabel("torque (N m)")
    _legend_beside(ax)
    ax = axes[3]
    for k, name in enumerate(prep.rec.channels):
        ax.plot(t, np.where(prep.first, second.c_offline[:, k], first.c_offline[:, k]), label=name)
    ax.set_ylabel("EMG / fit-half max")
    ax.set_xlabel("time (s)")
    _legend_beside(ax)
    title = (
        f"{prep.rec.path.name}: EMG-driven knee torque vs inverse dynamics, posture "
        f"{prep.posture.name} ({prep.posture.description}); goniometer offset "
        f"{np.degrees(prep.angle_offset):+.1f} deg; grey: not used"
    )
    fig.suptitle(textwrap.fill(title, 120), fontsize=9)
    fig.text(0.01, 0.005, f"Data: {UCI_CREDIT}", fontsize=7)
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    return fig
