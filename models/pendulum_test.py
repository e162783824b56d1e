"""[FES] 2.6.1 pendulum test (docs/physics.md §6): B and K of the knee from a free swing.

The plant (docs/physics.md §1): J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext, with
tau_ext = 0 during the swing; phi is knee flexion (rad, docs/physics.md §0). Filtering and standard
errors: ``filtering`` and ``fit_statistics``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneecosim.models.filtering import filtered_kinematics, sample_rate, zero_lag_lowpass
from kneecosim.models.fit_statistics import LinearFit, hac_lags, linear_least_squares
from kneecosim.models.parameters import DEFAULT_IDENTIFICATION, IdentificationSettings


@dataclass(frozen=True)
class PendulumResult:
    """[FES] 2.6.1: B and K by linear least squares, J and tau_g given (De Leva)."""

    J: float
    tau_g: float
    phi_r: float
    B: float
    K: float
    fit: LinearFit
    t_start: float
    t_end: float
    cutoff: float

    @property
    def B_std(self) -> float:
        return self.fit.std_error("B")

    @property
    def K_std(self) -> float:
        return self.fit.std_error("K")


def release_index(phi_f: np.ndarray, tolerance: float) -> int:
    """Index where the shank leaves its release angle (the largest excursion from the final
    rest): the first sample after that excursion that has moved more than ``tolerance`` rad."""
    n = len(phi_f)
    rest = float(np.median(phi_f[-max(n // 10, 1) :]))
    peak = int(np.argmax(np.abs(phi_f - rest)))
    moved = np.nonzero(np.abs(phi_f[peak:] - phi_f[peak]) > tolerance)[0]
    return peak + (int(moved[0]) if len(moved) else 0)


def identify_pendulum(
    time: np.ndarray,
    phi: np.ndarray,
    J: float,
    tau_g: float,
    phi_r: float = math.pi / 2,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
    t_start: float | None = None,
    t_end: float | None = None,
) -> PendulumResult:
    """[FES] 2.6.1 pendulum test, docs/physics.md §6: with no muscle torque
    J phi'' - tau_g cos(phi) = -B phi' - K (phi - phi_r), linear in (B, K).

    ``time`` uniform (s), ``phi`` flexion (rad). The window starts ``settings.filter_edge`` /
    cut-off after the release (``release_index``) unless ``t_start`` is given, and ends as long
    before the end of the record unless ``t_end`` is given (the filter's end effects; the
    equation does not hold while the shank is held).
    """
    t = np.asarray(time, dtype=float)
    phi = np.asarray(phi, dtype=float)
    fs = sample_rate(t)
    fc, order = settings.pendulum_cutoff, settings.filter_order
    phi_f, dphi, ddphi = filtered_kinematics(phi, fs, fc, order)
    cos_f = zero_lag_lowpass(np.cos(phi), fs, fc, order)
    edge = settings.filter_edge / fc
    if t_start is None:
        t_start = t[release_index(phi_f, settings.release_tolerance)] + edge
    if t_end is None:
        t_end = t[-1] - edge
    window = (t >= t_start) & (t <= t_end)
    if np.count_nonzero(window) < 10 * 2:
        raise ValueError(
            f"the free swing window {t_start:.3f}..{t_end:.3f} s is too short "
            f"(record {t[0]:.3f}..{t[-1]:.3f} s)"
        )
    A = np.column_stack((-dphi[window], -(phi_f[window] - phi_r)))
    b = J * ddphi[window] - tau_g * cos_f[window]
    fit = linear_least_squares(A, b, ("B", "K"), hac_lags(fs, fc, settings))
    return PendulumResult(
        J, tau_g, phi_r, fit.value("B"), fit.value("K"), fit, float(t_start), float(t_end), fc
    )
