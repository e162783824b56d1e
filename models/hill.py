"""Stiff-tendon Hill-type muscles of the knee, [AAN] eqs. (4)-(9) as restated in docs/physics.md §4.

Muscle order RF, VL, VM, VI, SM, ST, BL, BS (``geometry.MUSCLE_NAMES``); all per-muscle arrays
have 8 entries. Torques are extension-positive (docs/physics.md §0): ``tau_j = F_j * r_j``.

Robustness (the code must stay finite for every input, docs/physics.md §4a):
- activation or excitation: NaN -> 0, +inf -> 1, then clipped to [0, 1];
- phi or dphi not finite: no valid kinematics, so every force is 0 (the caller flags the fault;
  ``AanController`` does so from the same NaN);
- phi is clipped to [-10, 130] deg before evaluating the quartics (fitted on 0..120 deg; the
  knee's hard stops keep phi inside);
- fibre length l_m = S_c l_mt - l_s_t is floored at 0 (Table II RF seated gives l_m < 0 near
  full extension), so f_l(0) = exp(-1/gamma) instead of an extrapolated Gaussian;
- vbar is clipped to [-1, 1]: f_v = 0 at vbar = -1 (eq. 7 goes negative beyond), and f_d stays
  bounded (|vbar| = 1 is about 16 rad/s of knee velocity, beyond voluntary motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from kneecosim.models.geometry import SEATED, KneeMuscleGeometry
from kneecosim.models.parameters import HillMuscleParams

PHI_GEOMETRY_MIN = math.radians(-10.0)
PHI_GEOMETRY_MAX = math.radians(130.0)
VBAR_LIMIT = 1.0


# ------------------------------------------------------------------ eqs. (6)-(8)
def force_length(lbar: np.ndarray | float, gamma: float = 0.45) -> np.ndarray:
    """[AAN] eq. (6): f_l = exp(-(lbar - 1)^2 / gamma), gamma = 0.45."""
    lbar = np.asarray(lbar, dtype=float)
    return np.exp(-((lbar - 1.0) ** 2) / gamma)


def force_velocity(vbar: np.ndarray | float) -> np.ndarray:
    """[AAN] eq. (7), both branches (equal to 1 at vbar = 0, so continuous there).

    vbar <= 0 (shortening): 0.3 (vbar + 1) / (0.3 - vbar); vbar > 0: (2.34 vbar + 0.039) /
    (1.3 vbar + 0.039). Each branch is evaluated only on its own side (no division by zero).
    """
    v = np.asarray(vbar, dtype=float)
    vs = np.minimum(v, 0.0)
    vl = np.maximum(v, 0.0)
    short = 0.3 * (vs + 1.0) / (0.3 - vs)
    long = (2.34 * vl + 0.039) / (1.3 * vl + 0.039)
    return np.where(v <= 0.0, short, long)


def damping(vbar: np.ndarray | float, B_m: float = 0.1) -> np.ndarray:
    """[AAN] eq. (8): f_d = B_m * vbar."""
    return B_m * np.asarray(vbar, dtype=float)


# ------------------------------------------------------------------ eq. (5)
def clean_unit(x: np.ndarray | float) -> np.ndarray:
    """NaN -> 0, +inf -> 1, -inf -> 0, then clip to [0, 1] (activations, excitations, c).

    fmax/fmin ignore NaN, so fmin(fmax(x, 0), 1) does all of it in two ufunc calls.
    """
    return np.fmin(np.fmax(x, 0.0), 1.0)


def activation_derivative(
    a: np.ndarray | float, c: np.ndarray | float, tau_act: float = 0.02, tau_deact: float = 0.06
) -> np.ndarray:
    """[AAN] eq. (5): a' = (c - (tau_act/tau_deact + (1 - tau_act/tau_deact) c) a) / tau_act."""
    beta = tau_act / tau_deact
    c = np.asarray(c, dtype=float)
    return (c - (beta + (1.0 - beta) * c) * np.asarray(a, dtype=float)) / tau_act


def activation_step(
    a: np.ndarray | float,
    c: np.ndarray | float,
    dt: float,
    tau_act: float = 0.02,
    tau_deact: float = 0.06,
) -> np.ndarray:
    """Exact solution of eq. (5) over dt with c held (zero-order hold); stable for any dt.

    Eq. (5) is linear in a for fixed c: a' = -k (a - a_inf) with k = (beta + (1-beta) c)/tau_act
    (1/tau_act at c = 1, 1/tau_deact at c = 0) and a_inf = c / (beta + (1-beta) c).
    """
    return activation_step_unchecked(clean_unit(a), clean_unit(c), dt, tau_act, tau_deact)


def activation_step_unchecked(
    a: np.ndarray, c: np.ndarray, dt: float, tau_act: float = 0.02, tau_deact: float = 0.06
) -> np.ndarray:
    """``activation_step`` for a, c already in [0, 1] (the 1 kHz loops' fast path)."""
    beta = tau_act / tau_deact
    g = beta + (1.0 - beta) * c
    a_inf = c / g
    return a_inf + (a - a_inf) * np.exp(g * (-dt / tau_act))


def steady_state_activation(
    c: np.ndarray | float, tau_act: float = 0.02, tau_deact: float = 0.06
) -> np.ndarray:
    """Fixed point of eq. (5): a = c / (beta + (1 - beta) c), beta = tau_act / tau_deact."""
    beta = tau_act / tau_deact
    c = clean_unit(c)
    return c / (beta + (1.0 - beta) * c)


def excitation_for_activation(
    a: np.ndarray | float, tau_act: float = 0.02, tau_deact: float = 0.06
) -> np.ndarray:
    """Inverse of ``steady_state_activation``: c = beta a / (1 - (1 - beta) a)."""
    beta = tau_act / tau_deact
    a = clean_unit(a)
    return beta * a / (1.0 - (1.0 - beta) * a)


# ------------------------------------------------------------------ eqs. (4), (9), tau_h
@dataclass(frozen=True, eq=False)
class _Compiled:
    coeffs: np.ndarray  # (5, 8): S_c * quartic coefficients, transposed for powers @ coeffs
    dcoeffs: np.ndarray  # (5, 8): S_c * derivative coefficients
    l_s_t: np.ndarray
    inv_l_o_m: np.ndarray
    inv_v_max: np.ndarray
    F_max: np.ndarray
    gamma: float


@lru_cache(maxsize=64)
def _compile(params: HillMuscleParams, geometry: KneeMuscleGeometry) -> _Compiled:
    s_c = np.asarray(params.S_c, dtype=float)
    l_o_m = np.asarray(params.l_o_m, dtype=float)
    f_max = np.asarray(params.F_max, dtype=float)
    return _Compiled(
        coeffs=(geometry.coeffs * s_c[:, None]).T.copy(),
        dcoeffs=(geometry.dcoeffs * s_c[:, None]).T.copy(),
        l_s_t=np.asarray(params.l_s_t, dtype=float),
        inv_l_o_m=1.0 / l_o_m,
        inv_v_max=1.0 / (params.v_max_factor * l_o_m),
        F_max=f_max,
        gamma=params.gamma,
    )


def muscle_kinematics(
    phi: float, dphi: float, params: HillMuscleParams, geometry: KneeMuscleGeometry = SEATED
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lbar, vbar, r) per muscle, eq. (9) with S_c-scaled geometry; vbar = r phi' / v_max.

    Requires finite phi, dphi (see the module docstring for the clipping applied).
    """
    m = _compile(params, geometry)
    p = min(max(float(phi), PHI_GEOMETRY_MIN), PHI_GEOMETRY_MAX)
    p2 = p * p
    powers = np.array((1.0, p, p2, p2 * p, p2 * p2))
    r = powers @ m.dcoeffs
    lbar = np.fmax(powers @ m.coeffs - m.l_s_t, 0.0) * m.inv_l_o_m
    vbar = np.fmin(np.fmax(r * float(dphi) * m.inv_v_max, -VBAR_LIMIT), VBAR_LIMIT)
    return lbar, vbar, r


def _force_velocity_fast(v: np.ndarray) -> np.ndarray:
    """Eq. (7) without np.where: each branch equals 1 at 0, so f = short(v-) + long(v+) - 1."""
    vs = np.fmin(v, 0.0)
    vl = np.fmax(v, 0.0)
    return 0.3 * (vs + 1.0) / (0.3 - vs) + (2.34 * vl + 0.039) / (1.3 * vl + 0.039) - 1.0


def torque_terms(
    phi: float, dphi: float, params: HillMuscleParams, geometry: KneeMuscleGeometry = SEATED
) -> tuple[np.ndarray, np.ndarray]:
    """Per-muscle (active torque per unit activation F_max f_l f_v r, damping torque F_max f_d r).

    tau_h = a . first + sum(second); both are 0 for non-finite phi or dphi.
    """
    if not (math.isfinite(phi) and math.isfinite(dphi)):
        zero = np.zeros(len(params.F_max))
        return zero, zero.copy()
    m = _compile(params, geometry)
    lbar, vbar, r = muscle_kinematics(phi, dphi, params, geometry)
    x = lbar - 1.0
    f_l = np.exp(x * x * (-1.0 / m.gamma))
    fr = m.F_max * r
    if dphi == 0.0:
        return fr * f_l, fr * 0.0
    return fr * f_l * _force_velocity_fast(vbar), (fr * params.B_m) * vbar


def muscle_forces(
    a: np.ndarray,
    phi: float,
    dphi: float,
    params: HillMuscleParams,
    geometry: KneeMuscleGeometry = SEATED,
) -> np.ndarray:
    """F_mt_j = F_max (a f_l(lbar) f_v(vbar) + f_d(vbar)), [AAN] eq. (4), N, shape (8,)."""
    if not (math.isfinite(phi) and math.isfinite(dphi)):
        return np.zeros(len(params.F_max))
    m = _compile(params, geometry)
    lbar, vbar, _ = muscle_kinematics(phi, dphi, params, geometry)
    f_l = np.exp(-((lbar - 1.0) ** 2) / m.gamma)
    return m.F_max * (clean_unit(a) * f_l * force_velocity(vbar) + params.B_m * vbar)


def knee_torques(
    a: np.ndarray,
    phi: float,
    dphi: float,
    params: HillMuscleParams,
    geometry: KneeMuscleGeometry = SEATED,
) -> tuple[float, float]:
    """(tau_h, tau_hd) in N m, extension-positive: tau_h = sum F_mt_j r_j ([AAN] eq. 2),
    tau_hd = sum F_max_j f_d_j r_j (passive damping part, [AAN] eq. 11)."""
    active, damp = torque_terms(phi, dphi, params, geometry)
    tau_hd = float(damp.sum())
    return float(np.dot(clean_unit(a), active)) + tau_hd, tau_hd


def max_isometric_extension_torque(
    phi: float, params: HillMuscleParams, geometry: KneeMuscleGeometry = SEATED
) -> float:
    """Full quadriceps activation, hamstrings off, phi' = 0: the plausibility anchor of 4a."""
    active, _ = torque_terms(phi, 0.0, params, geometry)
    return float(active[active > 0.0].sum())


# ------------------------------------------------------------------ plain-float fast path
class ScalarHill:
    """The same eqs. (4), (6)-(9) and geometry for one knee state, in plain Python floats.

    8-element numpy operations cost ~1 us each, so at 1 kHz the per-sample path (wearer,
    estimator, FMUs) uses this kernel (about 4x faster than ``torque_terms``); tests check it
    against the vectorised functions above. Same clipping rules as the module docstring.
    """

    def __init__(self, params: HillMuscleParams, geometry: KneeMuscleGeometry = SEATED) -> None:
        m = _compile(params, geometry)
        self.params = params
        self.geometry = geometry
        self.n = len(params.F_max)
        self._c = m.coeffs.T.tolist()
        self._d = m.dcoeffs.T.tolist()
        self._l_s_t = m.l_s_t.tolist()
        self._inv_l_o_m = m.inv_l_o_m.tolist()
        self._inv_v_max = m.inv_v_max.tolist()
        self._f_max = m.F_max.tolist()
        self._neg_inv_gamma = -1.0 / m.gamma
        self._b_m = params.B_m
        beta = params.tau_act / params.tau_deact
        self._beta = beta
        self._inv_tau_act = 1.0 / params.tau_act

    def terms(self, phi: float, dphi: float) -> tuple[list[float], float]:
        """(active torque per unit activation per muscle, total damping torque tau_hd)."""
        if not (math.isfinite(phi) and math.isfinite(dphi)):
            return [0.0] * self.n, 0.0
        p = min(max(phi, PHI_GEOMETRY_MIN), PHI_GEOMETRY_MAX)
        active = []
        tau_hd = 0.0
        nig = self._neg_inv_gamma
        for c, d, lst, ilo, ivm, fmax in zip(
            self._c,
            self._d,
            self._l_s_t,
            self._inv_l_o_m,
            self._inv_v_max,
            self._f_max,
            strict=True,
        ):
            l_mt = c[0] + p * (c[1] + p * (c[2] + p * (c[3] + p * c[4])))
            r = d[0] + p * (d[1] + p * (d[2] + p * d[3]))
            lbar = (l_mt - lst) * ilo
            if lbar < 0.0:
                lbar = 0.0
            v = r * dphi * ivm
            if v <= 0.0:
                if v < -VBAR_LIMIT:
                    v = -VBAR_LIMIT
                f_v = 0.3 * (v + 1.0) / (0.3 - v)
            else:
                if v > VBAR_LIMIT:
                    v = VBAR_LIMIT
                f_v = (2.34 * v + 0.039) / (1.3 * v + 0.039)
            x = lbar - 1.0
            fr = fmax * r
            tau_hd += fr * self._b_m * v
            active.append(fr * math.exp(x * x * nig) * f_v)
        return active, tau_hd

    def torques(self, a: list[float], phi: float, dphi: float) -> tuple[float, float]:
        """(tau_h, tau_hd) for activations a already in [0, 1]."""
        active, tau_hd = self.terms(phi, dphi)
        return sum(ai * ti for ai, ti in zip(a, active, strict=True)) + tau_hd, tau_hd

    def activation_step(self, a: list[float], c: list[float], dt: float) -> list[float]:
        """Exact eq. (5) step (see ``activation_step``) for a, c already in [0, 1]."""
        beta = self._beta
        k = -dt * self._inv_tau_act
        out = []
        for ai, ci in zip(a, c, strict=True):
            g = beta + (1.0 - beta) * ci
            a_inf = ci / g
            out.append(a_inf + (ai - a_inf) * math.exp(g * k))
        return out
