"""Reduced [AAN] step II for real recordings: few parameters that the data can identify.

Four EMG channels cannot identify 32 muscle parameters (``muscle_identification``): on the UCI
recordings most F_max then sit on a bound with standard errors above 100 %. The reduced set
keeps the [AAN] model (eqs. (4)-(9), the geometry, the literature Table II values as shape) and
fits only (docs/identification.md):

- ``gain_extensors``, ``gain_flexors``: one factor on F_max per muscle group. With no MVC trial
  the EMG is normalised to the recording's own maximum, so a gain is the product of the muscles'
  strength and the unknown fraction of MVC that maximum was: a scale, not a muscle property;
- ``l_s_t_factor``, ``l_o_m_factor``: one factor on every tendon slack and optimal fibre length,
  shared by all 8 muscles (where on the force-length curve the knee's range falls);
- ``v_max_factor``: one factor on [AAN]'s v_max = 10 l_o_m/s, shared (how strongly the speed of
  shortening or lengthening changes the force, eq. (7)).

``fit_single_gain`` fits one factor on the whole literature set (linear least squares): the
literature set normalised to the recording, labelled as such.

Standard errors: the Newey-West sandwich of ``fit_statistics`` with the Jacobian (residuals of a
3 Hz-filtered torque are coloured). A parameter counts as identified when its relative standard
error is at most ``IDENTIFIED_RELATIVE_SE`` and it is off its bounds; ``identify_reduced``
fixes the factors that are not (worst first) and refits the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize

from kneecosim.models.fit_statistics import hac_covariance, r_squared
from kneecosim.models.geometry import KneeMuscleGeometry
from kneecosim.models.muscle_identification import MUSCLE_GROUPS, muscle_torque_series
from kneecosim.models.parameters import HillMuscleParams

REDUCED_PARAMETERS = (
    "gain_extensors",
    "gain_flexors",
    "l_s_t_factor",
    "l_o_m_factor",
    "v_max_factor",
)
# Bounds (chosen): gains from 1e-4 (a silent group) to 3 x the literature F_max; lengths within
# the step II bounds of ``IdentificationSettings.muscle_bounds`` (0.7-1.4).
REDUCED_BOUNDS = ((1e-4, 3.0), (1e-4, 3.0), (0.7, 1.4), (0.7, 1.4), (0.5, 8.0))
START = (0.1, 0.1, 1.0, 1.0, 1.0)
IDENTIFIED_RELATIVE_SE = 0.5  # chosen: a factor known to better than +-50 % (1 s.e.)


@dataclass(frozen=True)
class FitSegment:
    """Samples of one recording used in a fit (already masked and decimated)."""

    phi: np.ndarray
    dphi: np.ndarray
    activation: np.ndarray  # (N, 8)
    tau: np.ndarray
    geometry: KneeMuscleGeometry


@dataclass(frozen=True)
class ReducedFitResult:
    """Reduced step II outcome: factors, relative standard errors, which are identified."""

    params: HillMuscleParams
    start: HillMuscleParams
    names: tuple[str, ...]
    values: tuple[float, ...]
    relative_std: tuple[float, ...]
    at_bounds: tuple[str, ...]
    r2_train: float
    n_train: int
    fixed: tuple[str, ...] = ()  # not fitted (``identify_reduced``); relative_std nan

    @property
    def identified(self) -> tuple[str, ...]:
        return tuple(
            n
            for n, se in zip(self.names, self.relative_std, strict=True)
            if se <= IDENTIFIED_RELATIVE_SE and n not in self.at_bounds and n not in self.fixed
        )

    def value(self, name: str) -> float:
        return self.values[self.names.index(name)]


def apply_factors(start: HillMuscleParams, values: Sequence[float], label: str) -> HillMuscleParams:
    """``start`` with F_max of each group x its gain, every l_s_t, l_o_m and v_max x the shared
    factors (order ``REDUCED_PARAMETERS``)."""
    g_ext, g_flex, k_lst, k_lom, k_v = (float(v) for v in values)
    ext = set(MUSCLE_GROUPS["extensors"])
    return replace(
        start,
        F_max=tuple(f * (g_ext if j in ext else g_flex) for j, f in enumerate(start.F_max)),
        l_s_t=tuple(v * k_lst for v in start.l_s_t),
        l_o_m=tuple(v * k_lom for v in start.l_o_m),
        v_max_factor=start.v_max_factor * k_v,
        label=label,
    )


def _model(start: HillMuscleParams, values: np.ndarray, seg: FitSegment) -> np.ndarray:
    params = apply_factors(start, values, "")
    return muscle_torque_series(seg.activation, seg.phi, seg.dphi, params, seg.geometry).sum(1)


def fit_reduced(
    segments: Sequence[FitSegment],
    start: HillMuscleParams,
    lags: int,
    x0: Sequence[float] = START,
    label: str = "reduced step II fit",
    fixed: dict[str, float] | None = None,
) -> ReducedFitResult:
    """Least squares (trust-region reflective, bounded) of the factors not in ``fixed`` on all
    segments; started from gains 0.02 (other factors ``x0``) and from ``x0``, the lower cost
    kept."""
    fixed = dict(fixed or {})
    free = [k for k, n in enumerate(REDUCED_PARAMETERS) if n not in fixed]
    target = np.concatenate([s.tau for s in segments])
    n = len(target)
    if n < 4 * len(REDUCED_PARAMETERS):
        raise ValueError(f"only {n} samples for the {len(REDUCED_PARAMETERS)} reduced factors")
    lo = np.array([b[0] for b in REDUCED_BOUNDS])
    hi = np.array([b[1] for b in REDUCED_BOUNDS])
    base = np.array([fixed.get(name, v) for name, v in zip(REDUCED_PARAMETERS, x0, strict=True)])

    def full(z: np.ndarray) -> np.ndarray:
        x = base.copy()
        x[free] = z
        return x

    def residual(z: np.ndarray) -> np.ndarray:
        x = full(z)
        return np.concatenate([_model(start, x, s) for s in segments]) - target

    best = None
    for first in (np.r_[0.02, 0.02, x0[2:]], np.asarray(x0, dtype=float)):
        z0 = np.clip(first[free], lo[free], hi[free])
        sol = optimize.least_squares(
            residual, z0, bounds=(lo[free], hi[free]), x_scale="jac", method="trf"
        )
        if best is None or sol.cost < best.cost:
            best = sol
    x = full(best.x)
    se = np.full(len(x), math.nan)
    cov = hac_covariance(best.jac, best.fun, lags)
    se[free] = np.sqrt(np.maximum(np.diag(cov), 0.0)) / np.maximum(np.abs(best.x), 1e-12)
    hit = tuple(
        REDUCED_PARAMETERS[k]
        for k in free
        if abs(x[k] - lo[k]) <= 1e-3 * max(lo[k], 1e-3) or abs(x[k] - hi[k]) <= 1e-3 * hi[k]
    )
    return ReducedFitResult(
        params=apply_factors(start, x, label),
        start=start,
        names=REDUCED_PARAMETERS,
        values=tuple(float(v) for v in x),
        relative_std=tuple(float(v) if not math.isinf(v) else math.inf for v in se),
        at_bounds=hit,
        r2_train=r_squared(target, target + best.fun),
        n_train=n,
        fixed=tuple(sorted(fixed)),
    )


def _silent_gains(fit: ReducedFitResult, fixed: dict[str, float]) -> dict[str, float]:
    """Free gains sitting on their lower bound."""
    return {
        n: fit.value(n)
        for n, (lo, _) in zip(REDUCED_PARAMETERS, REDUCED_BOUNDS, strict=True)
        if n.startswith("gain") and n not in fixed and fit.value(n) <= lo * (1 + 1e-3)
    }


def identify_reduced(
    segments: Sequence[FitSegment],
    start: HillMuscleParams,
    lags: int,
    x0: Sequence[float] = START,
    label: str = "reduced step II fit",
) -> ReducedFitResult:
    """``fit_reduced`` on all five factors, then pruned and refitted until every free factor is
    kept for a reason. A gain at its lower bound is fixed there (a group this recording does not
    exercise). While a free shared factor's relative standard error exceeds
    ``IDENTIFIED_RELATIVE_SE``, one of those is fixed at 1 (the literature value): the one whose
    fixing lowers the fit half's R^2 least (backward elimination). Gains are never fixed
    otherwise (they are the scale); a weak one is reported as not identified. The result says
    which were fixed."""
    fixed: dict[str, float] = {}
    fit = fit_reduced(segments, start, lags, x0, label)
    while True:
        silent = _silent_gains(fit, fixed)
        if silent and len(fixed | silent) < len(REDUCED_PARAMETERS):
            fixed |= silent
            fit = fit_reduced(segments, start, lags, fit.values, label, fixed)
            continue
        weak = [
            name
            for name, se in zip(fit.names, fit.relative_std, strict=True)
            if not name.startswith("gain")
            and name not in fixed
            and not se <= IDENTIFIED_RELATIVE_SE
        ]
        if not weak:
            return fit
        # backward elimination: fix the weak factor whose loss costs the fit half least
        trials = [
            fit_reduced(segments, start, lags, fit.values, label, fixed | {name: 1.0})
            for name in weak
        ]
        k = int(np.argmax([t.r2_train for t in trials]))
        fixed[weak[k]] = 1.0
        fit = trials[k]


def fit_single_gain(segments: Sequence[FitSegment], start: HillMuscleParams) -> tuple[float, float]:
    """One factor g >= 0 on every F_max of ``start`` by linear least squares (tau = g
    tau_start): (g, relative standard error, white-noise formula). g = 0 when the literature
    set's torque has the wrong sign on these samples."""
    model = np.concatenate(
        [
            muscle_torque_series(s.activation, s.phi, s.dphi, start, s.geometry).sum(1)
            for s in segments
        ]
    )
    target = np.concatenate([s.tau for s in segments])
    denom = float(model @ model)
    if denom <= 0.0 or len(target) < 3:
        raise ValueError("the literature set gives no torque on these samples (silent EMG)")
    g = max(0.0, float(model @ target) / denom)  # a negative F_max factor is not physical
    res = target - g * model
    se = math.sqrt(float(res @ res) / (len(target) - 1) / denom)
    return g, se / g if g > 0.0 else math.inf
