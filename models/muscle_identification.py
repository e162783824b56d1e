"""[AAN] III.A step II (docs/physics.md §6): Hill muscle parameters from EMG and torque, eq. 22.

Per muscle group, (l_s_t, l_o_m, F_max, S_c) of each muscle by nonlinear least squares; the
standard errors use the Newey-West sandwich of ``fit_statistics`` with the Jacobian.
``reduced_muscle_fit`` fits the smaller set real recordings can identify.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize

from kneecosim.models import hill
from kneecosim.models.fit_statistics import correlation, hac_covariance, hac_lags, r_squared
from kneecosim.models.geometry import MUSCLE_NAMES, SEATED, KneeMuscleGeometry
from kneecosim.models.parameters import (
    AAN_LITERATURE,
    DEFAULT_IDENTIFICATION,
    HillMuscleParams,
    IdentificationSettings,
)

MUSCLE_GROUPS: dict[str, tuple[int, ...]] = {"extensors": (0, 1, 2, 3), "flexors": (4, 5, 6, 7)}
STEP_II_PARAMETERS = ("l_s_t", "l_o_m", "F_max", "S_c")  # [AAN] eq. (23) order


def activation_series(
    c: np.ndarray, fs: float, tau_act: float = 0.02, tau_deact: float = 0.06
) -> np.ndarray:
    """[AAN] eq. (5) along a record of excitations c (N, muscles), exact step per sample
    (``hill.activation_step``), starting from a = c[0]'s steady state."""
    c = hill.clean_unit(np.asarray(c, dtype=float))
    a = np.empty_like(c)
    dt = 1.0 / fs
    beta = tau_act / tau_deact
    g = beta + (1.0 - beta) * c
    a_inf = c / g
    decay = np.exp(g * (-dt / tau_act))
    state = a_inf[0].copy()
    for i in range(len(c)):
        state = a_inf[i] + (state - a_inf[i]) * decay[i]
        a[i] = state
    return a


class MuscleGroupModel:
    """Torque of some muscles along a record as a function of their step II parameters.

    [AAN] eqs. (4), (6)-(9) vectorised over time, with the same S_c scaling and clipping as
    ``hill`` (see its module docstring). l_mt and r are linear in S_c, so the geometry's
    quartics are evaluated once per record. Parameter matrix X: one row per muscle,
    columns (l_s_t, l_o_m, F_max, S_c) (``STEP_II_PARAMETERS``).
    """

    def __init__(
        self,
        muscles: Sequence[int],
        phi: np.ndarray,
        dphi: np.ndarray,
        activation: np.ndarray,
        params: HillMuscleParams,
        geometry: KneeMuscleGeometry = SEATED,
    ) -> None:
        idx = np.asarray(muscles, dtype=int)
        self.muscles = tuple(int(j) for j in idx)
        p = np.clip(np.asarray(phi, dtype=float), hill.PHI_GEOMETRY_MIN, hill.PHI_GEOMETRY_MAX)
        powers = p[:, None] ** np.arange(5)
        self._l_mt = powers @ geometry.coeffs[idx].T
        self._r = powers @ geometry.dcoeffs[idx].T
        self._dphi = np.asarray(dphi, dtype=float)[:, None]
        self._a = hill.clean_unit(np.asarray(activation, dtype=float)[:, idx])
        self._v_max_factor = params.v_max_factor
        self._b_m = params.B_m
        self._gamma = params.gamma

    def torques(self, X: np.ndarray) -> np.ndarray:
        """Per-muscle extension torque F_mt_j r_j, shape (N, muscles)."""
        l_s_t, l_o_m, f_max, s_c = np.asarray(X, dtype=float).T
        r = self._r * s_c
        lbar = np.fmax(self._l_mt * s_c - l_s_t, 0.0) / l_o_m
        vbar = np.clip(
            r * self._dphi / (self._v_max_factor * l_o_m), -hill.VBAR_LIMIT, hill.VBAR_LIMIT
        )
        active = np.exp(-((lbar - 1.0) ** 2) / self._gamma) * hill.force_velocity(vbar)
        return f_max * (self._a * active + self._b_m * vbar) * r


def parameter_matrix(params: HillMuscleParams, muscles: Sequence[int]) -> np.ndarray:
    """(muscles, 4) matrix of (l_s_t, l_o_m, F_max, S_c)."""
    return np.array(
        [[getattr(params, name)[j] for name in STEP_II_PARAMETERS] for j in muscles], dtype=float
    )


def muscle_torque_series(
    a: np.ndarray,
    phi: np.ndarray,
    dphi: np.ndarray,
    params: HillMuscleParams,
    geometry: KneeMuscleGeometry = SEATED,
    muscles: Sequence[int] | None = None,
) -> np.ndarray:
    """Per-muscle extension torque F_mt_j r_j along a record, [AAN] eqs. (4), (6)-(9):
    shape (N, len(muscles)), all 8 muscles by default (``MuscleGroupModel``)."""
    idx = tuple(range(len(MUSCLE_NAMES))) if muscles is None else tuple(muscles)
    model = MuscleGroupModel(idx, phi, dphi, a, params, geometry)
    return model.torques(parameter_matrix(params, idx))


def with_muscle_values(
    params: HillMuscleParams, muscle: int, values: Sequence[float]
) -> HillMuscleParams:
    """Copy of params with muscle j's (l_s_t, l_o_m, F_max, S_c) replaced."""
    changes = {}
    for name, value in zip(STEP_II_PARAMETERS, values, strict=True):
        seq = list(getattr(params, name))
        seq[muscle] = float(value)
        changes[name] = tuple(seq)
    return replace(params, **changes)


def _params_with(
    params: HillMuscleParams, muscles: Sequence[int], X: np.ndarray
) -> HillMuscleParams:
    for k, j in enumerate(muscles):
        params = with_muscle_values(params, j, X[k])
    return params


@dataclass(frozen=True)
class MuscleFitResult:
    """[AAN] step II outcome: fitted set, relative standard errors per parameter, fit quality."""

    params: HillMuscleParams
    start: HillMuscleParams
    relative_std: dict[str, tuple[float, ...]]  # per STEP_II_PARAMETERS, 8 muscles (nan: fixed)
    r2_train: float
    r2_test: float
    correlation_test: float
    rmse_test: float
    n_train: int
    n_test: int
    groups: tuple[str, ...]
    at_bounds: tuple[str, ...] = field(default_factory=tuple)


def _fit_group(
    model: MuscleGroupModel,
    target: np.ndarray,
    X: np.ndarray,
    X0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    method: str,
    max_nfev: int,
) -> optimize.OptimizeResult:
    """least_squares on z = X / X0 (scaled parameters). The Jacobian is exact in structure:
    a muscle's torque depends on its own 4 parameters only, so perturbing parameter m of every
    muscle at once gives 4 columns' worth per evaluation (5 evaluations, not 4 m + 1)."""
    m = len(model.muscles)
    h = 1e-6

    def residual(z: np.ndarray) -> np.ndarray:
        return model.torques(z.reshape(m, 4) * X0).sum(axis=1) - target

    def jacobian(z: np.ndarray) -> np.ndarray:
        Z = z.reshape(m, 4)
        base = model.torques(Z * X0)
        jac = np.empty((len(target), 4 * m))
        for col in range(4):
            step = Z.copy()
            step[:, col] += h
            jac[:, col::4] = (model.torques(step * X0) - base) / h
        return jac

    z0 = (X / X0).ravel()
    # ftol, xtol 1e-6 (chosen): the cost is flat along poorly identifiable directions (muscles
    # sharing a channel), where the default 1e-8 only crawls towards the bounds.
    tol = {"ftol": 1e-6, "xtol": 1e-6, "max_nfev": max_nfev}
    if method == "lm":
        return optimize.least_squares(residual, z0, jac=jacobian, method="lm", **tol)
    # tr_solver "lsmr" (chosen): the "exact" solver's dense SVD of the N x 4m Jacobian is
    # needlessly slow (and erratic on a loaded machine); LSMR needs only products with it.
    return optimize.least_squares(
        residual,
        np.clip(z0, lo, hi),
        jac=jacobian,
        method=method,
        bounds=(lo, hi),
        tr_solver="lsmr",
        **tol,
    )


def _initial_f_max(
    start: HillMuscleParams,
    a: np.ndarray,
    phi: np.ndarray,
    dphi: np.ndarray,
    tau: np.ndarray,
    geometry: KneeMuscleGeometry,
    groups: Sequence[str],
    bounds: tuple[float, float],
) -> HillMuscleParams:
    """Start of the nonlinear fit: eq. (22) is linear in the F_max, so the F_max of the fitted
    groups' muscles are first solved by bounded linear least squares (``lsq_linear``, same
    bounds), the other parameters at their start values."""
    muscles = sorted({j for g in groups for j in MUSCLE_GROUPS[g]})
    if not muscles:
        return start
    per_muscle = muscle_torque_series(a, phi, dphi, start, geometry)
    f0 = np.asarray(start.F_max, dtype=float)
    fixed = [j for j in range(len(MUSCLE_NAMES)) if j not in muscles]
    target = tau - per_muscle[:, fixed].sum(axis=1)
    A = per_muscle[:, muscles]  # torque per unit F_max factor
    if not np.any(A):
        return start
    sol = optimize.lsq_linear(A, target, bounds=(bounds[0], bounds[1]))
    f_max = list(start.F_max)
    for k, j in enumerate(muscles):
        f_max[j] = float(f0[j] * sol.x[k])
    return replace(start, F_max=tuple(f_max))


def identify_muscles(
    fs: float,
    phi: np.ndarray,
    dphi: np.ndarray,
    activation: np.ndarray,
    tau: np.ndarray,
    train: np.ndarray,
    test: np.ndarray | None = None,
    start: HillMuscleParams = AAN_LITERATURE,
    geometry: KneeMuscleGeometry = SEATED,
    groups: Sequence[str] = ("extensors", "flexors"),
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
    f_max_bounds: tuple[float, float] | None = None,
    method: str = "trf",
) -> MuscleFitResult:
    """[AAN] step II, eq. (22): per muscle group, (l_s_t, l_o_m, F_max, S_c) of each muscle
    minimising sum_i (tau(i) - sum_j F_mt_j(i) r_j(i))^2 over the ``train`` samples.

    ``phi``, ``dphi`` filtered kinematics, ``activation`` (N, 8) from eq. (5), ``tau`` the
    wearer's torque (measured / inverse dynamics, filtered like the angle), sampled at ``fs``
    and decimated to ``settings.muscle_fit_rate``. Groups are fitted separately ([AAN]: flexors
    and extensors) by alternating: each group's parameters by ``scipy.optimize.least_squares``
    (``method`` "trf": bounded trust-region reflective; "lm": the paper's
    Levenberg-Marquardt, unbounded) with the other group held, for ``settings.muscle_sweeps``
    rounds, after a linear least-squares start for the F_max (``_initial_f_max``). Parameters
    are scaled by their start values; bounds are ``settings.muscle_bounds`` factors of the
    start values (``f_max_bounds`` overrides F_max's).
    """
    if method not in ("trf", "dogbox", "lm"):
        raise ValueError(f"method must be trf, dogbox or lm, got {method!r}")
    phi = np.asarray(phi, dtype=float)
    dphi = np.asarray(dphi, dtype=float)
    a = np.asarray(activation, dtype=float)
    tau = np.asarray(tau, dtype=float)
    step = max(1, int(round(fs / settings.muscle_fit_rate)))
    tr = np.nonzero(np.asarray(train, dtype=bool))[0][::step]
    if len(tr) < 50:
        raise ValueError(f"only {len(tr)} training samples (after decimation) for step II")
    te = None if test is None else np.nonzero(np.asarray(test, dtype=bool))[0][::step]
    factors = dict(settings.muscle_bounds)
    if f_max_bounds is not None:
        factors["F_max"] = tuple(f_max_bounds)
    lags = hac_lags(fs / step, settings.orthosis_cutoff, settings)
    params = _initial_f_max(
        start, a[tr], phi[tr], dphi[tr], tau[tr], geometry, groups, factors["F_max"]
    )
    rel_std = {name: [math.nan] * len(MUSCLE_NAMES) for name in STEP_II_PARAMETERS}
    hit: set[str] = set()
    everything = tuple(range(len(MUSCLE_NAMES)))
    for _ in range(settings.muscle_sweeps):
        for group in groups:
            muscles = MUSCLE_GROUPS[group]
            others = tuple(j for j in everything if j not in muscles)
            target = tau[tr] - muscle_torque_series(
                a[tr], phi[tr], dphi[tr], params, geometry, others
            ).sum(axis=1)
            model = MuscleGroupModel(muscles, phi[tr], dphi[tr], a[tr], params, geometry)
            X0 = parameter_matrix(start, muscles)
            lo = np.tile([factors[n][0] for n in STEP_II_PARAMETERS], len(muscles))
            hi = np.tile([factors[n][1] for n in STEP_II_PARAMETERS], len(muscles))
            sol = _fit_group(
                model,
                target,
                parameter_matrix(params, muscles),
                X0,
                lo,
                hi,
                method,
                settings.muscle_max_nfev,
            )
            X = sol.x.reshape(len(muscles), 4) * X0
            params = _params_with(params, muscles, X)
            cov = hac_covariance(sol.jac, sol.fun, lags)
            se = np.sqrt(np.maximum(np.diag(cov), 0.0)) / np.maximum(np.abs(sol.x), 1e-12)
            for k, j in enumerate(muscles):
                for c, name in enumerate(STEP_II_PARAMETERS):
                    rel_std[name][j] = float(se[4 * k + c])
                    z = sol.x[4 * k + c]
                    if method != "lm" and (
                        abs(z - lo[4 * k + c]) < 1e-3 * lo[4 * k + c]
                        or abs(z - hi[4 * k + c]) < 1e-3 * hi[4 * k + c]
                    ):
                        hit.add(f"{name}_{MUSCLE_NAMES[j]}")
                    else:
                        hit.discard(f"{name}_{MUSCLE_NAMES[j]}")
    model_tau = muscle_torque(params, phi, dphi, a, geometry)
    r2_test = corr_test = rmse_test = math.nan
    if te is not None and len(te) > 2:
        r2_test = r_squared(tau[te], model_tau[te])
        corr_test = correlation(tau[te], model_tau[te])
        rmse_test = float(np.sqrt(np.mean((tau[te] - model_tau[te]) ** 2)))
    return MuscleFitResult(
        params=replace(params, label=f"step II fit from {start.label or 'start set'}"),
        start=start,
        relative_std={k: tuple(v) for k, v in rel_std.items()},
        r2_train=r_squared(tau[tr], model_tau[tr]),
        r2_test=r2_test,
        correlation_test=corr_test,
        rmse_test=rmse_test,
        n_train=len(tr),
        n_test=0 if te is None else len(te),
        groups=tuple(groups),
        at_bounds=tuple(sorted(hit)),
    )


def muscle_torque(
    params: HillMuscleParams,
    phi: np.ndarray,
    dphi: np.ndarray,
    activation: np.ndarray,
    geometry: KneeMuscleGeometry = SEATED,
) -> np.ndarray:
    """Total extension torque tau_h = sum_j F_mt_j r_j along a record (N,)."""
    return muscle_torque_series(activation, phi, dphi, params, geometry).sum(axis=1)
