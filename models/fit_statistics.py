"""Least squares with honest standard errors, and fit scores (docs/physics.md §6).

Uncertainties: the residuals of a filtered regression are coloured (low-passed), so the plain
least-squares formula s^2 (A^T A)^-1 is wrong (too large or too small depending on where the
noise sits in the spectrum). Standard errors here are heteroscedasticity-and-autocorrelation
consistent (Newey & West 1987, Bartlett weights) with L = ``filter_edge`` x f_s / f_c lags
(chosen: the span of the filter's impulse response):
cov = (A^T A)^-1 S (A^T A)^-1, S = sum_{|l| <= L} (1 - |l|/(L+1)) sum_t g_t g_{t-l}^T,
g_t = a_t e_t. The same sandwich is used with the Jacobian for step II.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from kneecosim.models.parameters import IdentificationSettings


def r_squared(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Coefficient of determination 1 - SS_res / SS_tot (can be negative)."""
    y = np.asarray(measured, dtype=float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - np.asarray(predicted, dtype=float)) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0.0 else float("nan")


def rms_error(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Root-mean-square of measured - predicted."""
    diff = np.asarray(measured, dtype=float) - np.asarray(predicted, dtype=float)
    return float(np.sqrt(np.mean(diff**2))) if diff.size else float("nan")


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation coefficient."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if np.std(a) == 0.0 or np.std(b) == 0.0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def hac_covariance(A: np.ndarray, residual: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West covariance of least-squares estimates with regressors A (N, p) and residuals
    e (N,): (A^T A)^-1 S (A^T A)^-1, Bartlett weights over ``lags`` (module docstring)."""
    A = np.asarray(A, dtype=float)
    g = A * np.asarray(residual, dtype=float)[:, None]
    S = g.T @ g
    for lag in range(1, min(int(lags), len(g) - 1) + 1):
        gamma = g[lag:].T @ g[:-lag]
        S += (1.0 - lag / (lags + 1.0)) * (gamma + gamma.T)
    inv = np.linalg.pinv(A.T @ A)
    return inv @ S @ inv


@dataclass(frozen=True)
class LinearFit:
    """Ordinary least squares A x = b: estimates, standard errors and fit quality."""

    names: tuple[str, ...]
    values: tuple[float, ...]
    std_errors: tuple[float, ...]
    residual_rms: float
    r2: float
    n_samples: int

    def value(self, name: str) -> float:
        return self.values[self.names.index(name)]

    def std_error(self, name: str) -> float:
        return self.std_errors[self.names.index(name)]


def linear_least_squares(
    A: np.ndarray, b: np.ndarray, names: Sequence[str], lags: int = 0
) -> LinearFit:
    """Solve A x = b in the least-squares sense. Standard errors: Newey-West with ``lags``
    (``hac_covariance``); lags = 0 is the plain white-noise formula s^2 (A^T A)^-1."""
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    n, p = A.shape
    if n <= p:
        raise ValueError(f"{n} samples cannot determine {p} parameters")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError("non-finite values in the regression (check the record)")
    if np.linalg.matrix_rank(A) < p:
        raise ValueError(
            f"the record cannot separate {', '.join(names)}: their regressors are linearly "
            "dependent (e.g. the angle does not move)"
        )
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    res = b - A @ x
    if lags > 0:
        cov = hac_covariance(A, res, lags)
    else:
        cov = float(res @ res) / (n - p) * np.linalg.pinv(A.T @ A)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return LinearFit(
        tuple(names),
        tuple(float(v) for v in x),
        tuple(float(v) for v in se),
        float(np.sqrt(np.mean(res**2))),
        r_squared(b, A @ x),
        n,
    )


def hac_lags(fs: float, cutoff: float, settings: IdentificationSettings) -> int:
    return int(math.ceil(settings.filter_edge * fs / cutoff))
