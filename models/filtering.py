"""Zero-lag filtering and numerical differentiation for identification (docs/physics.md §6).

Filtering ("parallel filtering", Gautier & Poignet 2002, cited by [FES] 2.6.1): the measured
angle is low-passed by a zero-lag Butterworth filter (the 4th-order design run forward and
backward, [AAN] III.B: 3 Hz) and differentiated (central differences) for phi', phi''; every
other term of the equation (tau_g cos(phi), measured torques) goes through the *same* filter.
Since the filter is linear, the filtered signals obey the same linear-in-parameters equation
exactly (up to the filter's end effects, trimmed), whatever the cut-off. Filtering cos(phi) of
the raw angle, not cos of the filtered angle, is what keeps a low cut-off (noise-free phi'')
from biasing the fit through the harmonics of the gravity term.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal


def sample_rate(time: np.ndarray, rtol: float = 0.01) -> float:
    """Sampling rate of a uniformly sampled time vector (raises ValueError otherwise)."""
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or len(t) < 3:
        raise ValueError("need at least 3 samples")
    dt = np.diff(t)
    if not np.all(dt > 0.0):
        raise ValueError("time must increase strictly")
    step = float(np.median(dt))
    if np.max(np.abs(dt - step)) > rtol * step:
        raise ValueError("time is not uniformly sampled (resample it first)")
    return 1.0 / step


def resample_uniform(time: np.ndarray, *signals: np.ndarray) -> tuple[np.ndarray, ...]:
    """Linear interpolation of signals onto a uniform grid at the median sampling step."""
    t = np.asarray(time, dtype=float)
    step = float(np.median(np.diff(t)))
    n = int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1
    grid = t[0] + step * np.arange(n)
    return (grid, *(np.interp(grid, t, np.asarray(s, dtype=float)) for s in signals))


def zero_lag_lowpass(x: np.ndarray, fs: float, cutoff: float, order: int = 4) -> np.ndarray:
    """Butterworth low-pass of ``order`` at ``cutoff`` Hz, run forward and backward (zero lag)."""
    if not 0.0 < cutoff < 0.5 * fs:
        raise ValueError(f"cut-off {cutoff} Hz must be between 0 and half the rate {fs} Hz")
    sos = signal.butter(order, cutoff, "lowpass", fs=fs, output="sos")
    return signal.sosfiltfilt(sos, np.asarray(x, dtype=float), axis=0)


_D1_6TH = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0


def derivative(x: np.ndarray, fs: float) -> np.ndarray:
    """x' by sixth-order central differences (``np.gradient`` in the 3 samples at each end).

    Sixth order because the pendulum's K term is ~2 % of its gravity and inertia terms: a
    second-order difference's relative error (h w)^2 / 6 (0.05 % at 100 Hz for a 0.9 Hz swing)
    already biases K by several %; the sixth-order error (h w)^6 / 140 is negligible.
    """
    x = np.asarray(x, dtype=float)
    out = np.gradient(x, 1.0 / fs)
    if len(x) > 7:
        out[3:-3] = np.convolve(x, _D1_6TH[::-1], mode="valid") * fs
    return out


def derivatives(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """(x', x'') of a 1-D signal, ``derivative`` applied once and twice."""
    dx = derivative(x, fs)
    return dx, derivative(dx, fs)


def filtered_kinematics(
    phi: np.ndarray, fs: float, cutoff: float, order: int = 4
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-lag filtered angle and its first two derivatives (docs/physics.md §6, [AAN] III.B)."""
    phi_f = zero_lag_lowpass(phi, fs, cutoff, order)
    dphi, ddphi = derivatives(phi_f, fs)
    return phi_f, dphi, ddphi
