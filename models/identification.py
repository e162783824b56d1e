"""Identification procedures of docs/physics.md §6: [FES] pendulum test, [AAN] steps I and II.

All angles are this project's knee flexion phi (rad, docs/physics.md §0); torques extension-positive
The plant (docs/physics.md §1): J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext.

Filtering ("parallel filtering", Gautier & Poignet 2002, cited by [FES] 2.6.1): the measured
angle is low-passed by a zero-lag Butterworth filter (the 4th-order design run forward and
backward, [AAN] III.B: 3 Hz) and differentiated (central differences) for phi', phi''; every
other term of the equation (tau_g cos(phi), measured torques) goes through the *same* filter.
Since the filter is linear, the filtered signals obey the same linear-in-parameters equation
exactly (up to the filter's end effects, trimmed), whatever the cut-off. Filtering cos(phi) of
the raw angle, not cos of the filtered angle, is what keeps a low cut-off (noise-free phi'')
from biasing the fit through the harmonics of the gravity term.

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
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize, signal

from kneecosim.models import hill
from kneecosim.models.geometry import MUSCLE_NAMES, SEATED, KneeMuscleGeometry
from kneecosim.models.parameters import (
    AAN_LITERATURE,
    DEFAULT_IDENTIFICATION,
    HillMuscleParams,
    IdentificationSettings,
)


# ------------------------------------------------------------------ signal helpers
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


def r_squared(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Coefficient of determination 1 - SS_res / SS_tot (can be negative)."""
    y = np.asarray(measured, dtype=float)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - np.asarray(predicted, dtype=float)) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0.0 else float("nan")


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


def _lags(fs: float, cutoff: float, settings: IdentificationSettings) -> int:
    return int(math.ceil(settings.filter_edge * fs / cutoff))


# ------------------------------------------------------------------ [FES] pendulum test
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
    fit = linear_least_squares(A, b, ("B", "K"), _lags(fs, fc, settings))
    return PendulumResult(
        J, tau_g, phi_r, fit.value("B"), fit.value("K"), fit, float(t_start), float(t_end), fc
    )


# ------------------------------------------------------------------ [AAN] step I
@dataclass(frozen=True)
class StaticHold:
    """One static hold: mean angle and torque over its settled part."""

    t_start: float
    t_end: float
    phi: float
    tau_e: float


@dataclass(frozen=True)
class OrthosisResult:
    """[AAN] step I: K (and tau_g) from static holds (eq. 20), J and B from the motion (eq. 21)."""

    J: float
    B: float
    K: float
    tau_g: float
    phi_r: float
    tau_g_identified: bool
    holds: tuple[StaticHold, ...]
    static_fit: LinearFit
    dynamic_fit: LinearFit


@dataclass(frozen=True)
class StepIProtocol:
    """[AAN] III.A step I desired movement: static holds every 15 deg (phi 80 -> 5 deg, i.e.
    [AAN]'s theta -80..-5 deg), then a linear chirp 0.01 -> 0.3 Hz ([AAN]: "frequencies between
    0.01 Hz and 0.3 Hz"). Hold and move durations, chirp centre and amplitude are chosen.

    Calling it gives (phi_d, phi_d', phi_d'') at t; the chirp phi_d = mid - amp cos(psi(t)),
    psi = 2 pi (f0 t + (f1 - f0) t^2 / (2 T)), starts at the last hold with zero velocity.
    """

    hold_angles_deg: tuple[float, ...] = (80.0, 65.0, 50.0, 35.0, 20.0, 5.0)
    hold_duration: float = 3.0  # s
    move_duration: float = 1.5  # s (reference.smooth_reference between holds)
    chirp_f0: float = 0.01  # Hz
    chirp_f1: float = 0.3  # Hz
    chirp_duration: float = 60.0  # s
    chirp_mid_deg: float = 40.0
    chirp_amplitude_deg: float = 35.0

    @property
    def chirp_start(self) -> float:
        n = len(self.hold_angles_deg)
        return n * self.hold_duration + (n - 1) * self.move_duration

    @property
    def duration(self) -> float:
        return self.chirp_start + self.chirp_duration

    def __call__(self, t: float) -> tuple[float, float, float]:
        from kneecosim.models.reference import smooth_reference

        angles = [math.radians(a) for a in self.hold_angles_deg]
        if t < self.chirp_start:
            period = self.hold_duration + self.move_duration
            k = min(int(t // period), len(angles) - 1)
            t_move = k * period + self.hold_duration
            if k == len(angles) - 1 or t < t_move:
                return angles[k], 0.0, 0.0
            y, dy, ddy, _ = smooth_reference(
                t, angles[k], angles[k + 1], t_move, self.move_duration
            )
            return y, dy, ddy
        tc = min(t - self.chirp_start, self.chirp_duration)
        rate = (self.chirp_f1 - self.chirp_f0) / self.chirp_duration
        psi = 2.0 * math.pi * (self.chirp_f0 * tc + 0.5 * rate * tc * tc)
        dpsi = 2.0 * math.pi * (self.chirp_f0 + rate * tc)
        ddpsi = 2.0 * math.pi * rate
        mid, amp = math.radians(self.chirp_mid_deg), math.radians(self.chirp_amplitude_deg)
        c, s_ = math.cos(psi), math.sin(psi)
        return mid - amp * c, amp * s_ * dpsi, amp * (c * dpsi * dpsi + s_ * ddpsi)


def find_static_holds(
    time: np.ndarray, dphi_f: np.ndarray, still_speed: float, min_duration: float, trim: float
) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where |phi'| < still_speed for at least min_duration s, each
    shortened by ``trim`` s at both ends (filter transients)."""
    still = np.abs(dphi_f) < still_speed
    edges = np.diff(np.r_[0, still.astype(int), 0])
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    fs = 1.0 / float(np.median(np.diff(time)))
    k = int(round(trim * fs))
    holds = []
    for i0, i1 in zip(starts, stops):
        if time[i1 - 1] - time[i0] >= min_duration and i1 - i0 > 2 * k + 2:
            holds.append((int(i0 + k), int(i1 - k)))
    return holds


def identify_static(
    holds: Sequence[StaticHold], phi_r: float, tau_g: float | None = None
) -> LinearFit:
    """[AAN] eq. (20) in phi (docs/physics.md §0): tau_e = tau_g cos(phi) - K (phi - phi_r) at rest.

    With ``tau_g`` None both tau_g and K are fitted (needs >= 3 holds at different angles);
    otherwise K alone (>= 2 holds).
    """
    phi = np.array([h.phi for h in holds])
    tau = np.array([h.tau_e for h in holds])
    if tau_g is None:
        return linear_least_squares(
            np.column_stack((np.cos(phi), -(phi - phi_r))), tau, ("tau_g", "K")
        )
    return linear_least_squares((-(phi - phi_r))[:, None], tau - tau_g * np.cos(phi), ("K",))


def identify_orthosis(
    time: np.ndarray,
    phi: np.ndarray,
    tau_e: np.ndarray,
    phi_r: float = math.pi / 2,
    tau_g: float | None = None,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
) -> OrthosisResult:
    """[AAN] III.A step I, docs/physics.md §6, on one record of angle and orthosis motor torque.

    Static holds (still for >= ``settings.hold_min_duration``) give K and, unless ``tau_g`` is
    given (e.g. from De Leva + the orthosis' own mass), tau_g too (eq. 20). The moving part
    gives J and B by linear least squares on eq. (21),
    J phi'' + B phi' = tau_g cos(phi) - K (phi - phi_r) - tau_e, every term through the same
    zero-lag 3 Hz filter ([AAN] III.B).
    """
    t = np.asarray(time, dtype=float)
    phi = np.asarray(phi, dtype=float)
    tau_e = np.asarray(tau_e, dtype=float)
    fs = sample_rate(t)
    fc, order = settings.orthosis_cutoff, settings.filter_order
    phi_f, dphi, ddphi = filtered_kinematics(phi, fs, fc, order)
    tau_f = zero_lag_lowpass(tau_e, fs, fc, order)
    ranges = find_static_holds(
        t, dphi, settings.hold_still_speed, settings.hold_min_duration, settings.hold_trim
    )
    holds = tuple(
        StaticHold(
            float(t[i0]), float(t[i1 - 1]), float(np.mean(phi[i0:i1])), float(np.mean(tau_e[i0:i1]))
        )
        for i0, i1 in ranges
    )
    need = 3 if tau_g is None else 2
    angles = {round(math.degrees(h.phi)) for h in holds}
    if len(angles) < need:
        raise ValueError(
            f"found {len(holds)} static hold(s) at {len(angles)} distinct angle(s); eq. (20) "
            f"needs holds at >= {need} angles (still for >= {settings.hold_min_duration} s)"
        )
    static = identify_static(holds, phi_r, tau_g)
    K = static.value("K")
    tau_g_value = static.value("tau_g") if tau_g is None else float(tau_g)
    edge = int(round(settings.filter_edge * fs / fc))
    moving = np.ones(len(t), dtype=bool)
    moving[:edge] = moving[-edge:] = False
    for i0, i1 in ranges:
        moving[i0:i1] = False
    if np.count_nonzero(moving) < 20:
        raise ValueError("no moving part (chirp) in the record for eq. (21)")
    cos_f = zero_lag_lowpass(np.cos(phi), fs, fc, order)
    rhs = tau_g_value * cos_f - K * (phi_f - phi_r) - tau_f
    A = np.column_stack((ddphi[moving], dphi[moving]))
    dynamic = linear_least_squares(A, rhs[moving], ("J", "B"), _lags(fs, fc, settings))
    return OrthosisResult(
        dynamic.value("J"),
        dynamic.value("B"),
        K,
        tau_g_value,
        phi_r,
        tau_g is None,
        holds,
        static,
        dynamic,
    )


def inverse_dynamics_torque(
    phi_f: np.ndarray,
    dphi: np.ndarray,
    ddphi: np.ndarray,
    J: float,
    B: float,
    K: float,
    tau_g: float,
    phi_r: float,
) -> np.ndarray:
    """Extension torque acting on the shank, docs/physics.md §1 solved for tau_ext:
    tau_ext = tau_g cos(phi) - K (phi - phi_r) - J phi'' - B phi'."""
    return tau_g * np.cos(phi_f) - K * (phi_f - phi_r) - J * ddphi - B * dphi


# ------------------------------------------------------------------ [AAN] step II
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
    lags = _lags(fs / step, settings.orthosis_cutoff, settings)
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
