"""DEMAR quadriceps under electrical stimulation, docs/physics.md §2 ([FES] eqs. 1, 4, 8, 10).

Contents: quadriceps geometry and force-length (eqs. 1, 10), recruitment curve alpha(PW) and its
inverse, the pulse-driven chemical control u_ch(t), the full Bestel-Sorine/DEMAR model (eq. 4),
the simplified model (eq. 8), and ``DemarMuscle``, the stateful block the FMU adapter wraps.
Per-step code works on Python floats (the block steps at 1 kHz).
"""

from __future__ import annotations

import math

from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    DEFAULT_STIMULATION,
    DemarParams,
    QuadricepsGeometry,
    StimulationParams,
)

# Two event times closer than this (s) are the same instant (pulse grid vs. step grid rounding).
EVENT_TOLERANCE = 1e-9
# RK4 substep bound of DemarMuscle.step (s), from the task contract (stiffest rate U_c = 36/s).
MAX_SUBSTEP = 0.5e-3
# Inputs are clipped to these before use so the block stays finite for any input (chosen:
# far outside the knee's 0..120 deg range and any physiological speed).
PHI_INPUT_RANGE = (-math.pi, 2.0 * math.pi)  # rad
DPHI_INPUT_LIMIT = 100.0  # rad/s


# --------------------------------------------------------------------------------------
# Geometry and force-length, eqs. (1) and (10)
# --------------------------------------------------------------------------------------
def quadriceps_length(phi: float, geom: QuadricepsGeometry = DEFAULT_GEOMETRY) -> float:
    """Quadriceps length L_q(phi) (m), [FES] eq. (1); docs/physics.md §2."""
    return (
        math.sqrt(geom.L0**2 - geom.r_p**2) + geom.r_p * phi + math.sqrt(geom.L_iq**2 - geom.r_p**2)
    )


def rest_length(geom: QuadricepsGeometry = DEFAULT_GEOMETRY) -> float:
    """L_q0 = L_q(pi/2), the quadriceps length at the hanging rest position (docs/physics.md §2)."""
    return quadriceps_length(math.pi / 2, geom)


def force_length(phi: float, geom: QuadricepsGeometry = DEFAULT_GEOMETRY) -> float:
    """F(phi) = exp(-((L_q(phi)/L_q0 - 1)/b_l)^2), [FES] eq. (10); docs/physics.md §2."""
    rel = (quadriceps_length(phi, geom) / rest_length(geom) - 1.0) / geom.b_l
    return math.exp(-rel * rel)


def muscle_rest_length(
    demar: DemarParams = DEFAULT_DEMAR, geom: QuadricepsGeometry = DEFAULT_GEOMETRY
) -> float:
    """L_m0 of eq. (4): DemarParams.L_m0, or L_q(pi/2) when None (docs/physics.md §2)."""
    return rest_length(geom) if demar.L_m0 is None else demar.L_m0


# --------------------------------------------------------------------------------------
# Recruitment curve (chosen: rescaled, clipped logistic in PW at fixed current)
# --------------------------------------------------------------------------------------
def _logistic(pw: float, stim: StimulationParams) -> float:
    return 1.0 / (1.0 + math.exp(-(pw - stim.pw_half) / stim.pw_slope))


def recruitment(pw: float, stim: StimulationParams = DEFAULT_STIMULATION) -> float:
    """Recruited fraction alpha in [0, 1] for pulse width pw (s) (docs/physics.md §2, chosen shape).

    alpha = (s(pw) - s(pw_threshold)) / (s(pw_max) - s(pw_threshold)) with s the logistic of
    midpoint pw_half and width pw_slope: 0 up to the threshold, 1 from pw_max on, strictly
    increasing between. NaN -> 0.
    """
    if not pw > stim.pw_threshold:  # also catches NaN
        return 0.0
    if pw >= stim.pw_max:
        return 1.0
    s_lo = _logistic(stim.pw_threshold, stim)
    s_hi = _logistic(stim.pw_max, stim)
    alpha = (_logistic(pw, stim) - s_lo) / (s_hi - s_lo)
    return min(1.0, max(0.0, alpha))


def pulse_width_for(alpha: float, stim: StimulationParams = DEFAULT_STIMULATION) -> float:
    """Exact inverse of ``recruitment``: the pulse width (s) recruiting alpha.

    alpha is clipped to [0, 1] (NaN -> 0). alpha = 0 gives pw = 0 (no pulse), which
    recruitment maps back to 0; alpha in (0, 1] gives pw in (pw_threshold, pw_max].
    """
    if not alpha > 0.0:  # also catches NaN
        return 0.0
    if alpha >= 1.0:
        return stim.pw_max
    s_lo = _logistic(stim.pw_threshold, stim)
    s_hi = _logistic(stim.pw_max, stim)
    s = s_lo + alpha * (s_hi - s_lo)
    pw = stim.pw_half + stim.pw_slope * math.log(s / (1.0 - s))
    return min(stim.pw_max, max(stim.pw_threshold, pw))


# --------------------------------------------------------------------------------------
# Chemical control generator (chosen shape, docs/physics.md §2)
# --------------------------------------------------------------------------------------
def chemical_control(
    t: float, demar: DemarParams = DEFAULT_DEMAR, stim: StimulationParams = DEFAULT_STIMULATION
) -> float:
    """u_ch(t) (1/s): +U_c during T_c after each pulse at t = k/frequency, else -U_r.

    Right-continuous: at a pulse instant (within EVENT_TOLERANCE) it is already +U_c.
    """
    period = 1.0 / stim.frequency
    k = math.floor((t + EVENT_TOLERANCE) * stim.frequency)
    phase = t - k * period
    return demar.U_c if phase < demar.T_c - EVENT_TOLERANCE else -demar.U_r


def pulse_average_rate(
    demar: DemarParams = DEFAULT_DEMAR, stim: StimulationParams = DEFAULT_STIMULATION
) -> float:
    """Mean |u_ch| over a pulse period, d*U_c + (1-d)*U_r with d = T_c*f (docs/physics.md §2)."""
    d = demar.T_c * stim.frequency
    return d * demar.U_c + (1.0 - d) * demar.U_r


# --------------------------------------------------------------------------------------
# Muscle dynamics, eqs. (4) and (8)
# --------------------------------------------------------------------------------------
def full_model_rhs(
    Kc: float,
    Fc: float,
    alpha_F: float,
    u_ch: float,
    E_dot: float,
    demar: DemarParams = DEFAULT_DEMAR,
    L_m0: float | None = None,
) -> tuple[float, float, float]:
    """(Kc', Fc', s_v) of the full DEMAR model, [FES] eq. (4); docs/physics.md §2.

    ``alpha_F`` = alpha*F(phi) (recruitment scaled by force-length), ``E_dot`` = r_p*phi'/L_m0.
    Uses Km_full, Fm_full. s_v = sign(Ec') chosen consistently: substituting Fc' into
    Ec' = a*E' - q*Fc' (Appendix A) gives D(s_v)*Ec' = a*E' - q*N with N = (s0*alpha*Fm -
    s_u*Fc)*u_ch for either guess, and D > 0 in the model's range, so the consistent s_v is
    sign(a*E' - q*N) (-1, shortening, when it is exactly 0: both guesses then agree, the
    Bestel-Sorine |Ec'| terms vanish).
    """
    if L_m0 is None:
        L_m0 = muscle_rest_length(demar)
    p = 1.0 / demar.Ks
    q = 1.0 / (demar.Lc0 * demar.Ks)
    a = L_m0 / demar.Lc0
    b = L_m0
    if u_ch > 0.0:
        s_u, s0 = 1.0, 1.0
    else:
        s_u, s0 = -1.0, 0.0
    n_u = (s0 * alpha_F * demar.Fm_full - s_u * Fc) * u_ch
    s_v = 1.0 if a * E_dot - q * n_u > 0.0 else -1.0
    D = 1.0 + p * Kc - s_v * q * Fc
    if D < 1e-3:  # unreachable for physical states (needs Fc > 4 kN); keeps the RHS finite
        D = 1e-3
    dFc = (n_u + (b * Kc - s_v * a * Fc) * E_dot) / D
    dKc = (
        (s0 * alpha_F * demar.Km_full - s_u * Kc) * u_ch
        + s_v * q * Kc * n_u / D
        - s_v * a * Kc * E_dot / D
    )
    return dKc, dFc, s_v


def contractile_velocity(
    Kc: float,
    Fc: float,
    alpha_F: float,
    u_ch: float,
    E_dot: float,
    demar: DemarParams = DEFAULT_DEMAR,
    L_m0: float | None = None,
) -> float:
    """Ec' = a*E' - q*Fc' of the full model (Appendix A; used to check s_v's consistency)."""
    if L_m0 is None:
        L_m0 = muscle_rest_length(demar)
    _, dFc, _ = full_model_rhs(Kc, Fc, alpha_F, u_ch, E_dot, demar, L_m0)
    return L_m0 / demar.Lc0 * E_dot - dFc / (demar.Lc0 * demar.Ks)


def simplified_muscle_rhs(
    Kc: float,
    Fc: float,
    alpha_F: float,
    dphi: float,
    demar: DemarParams = DEFAULT_DEMAR,
    geom: QuadricepsGeometry = DEFAULT_GEOMETRY,
) -> tuple[float, float]:
    """(Kc', Fc') of the simplified model, [FES] eq. (8) rows 1-2 (u_ch const, s_v=-1, D=1).

    a1 = -u_ch, a2 = r_p/Lc0, a3 = u_ch*Km, a4 = r_p, a5 = u_ch*Fm; alpha_F = alpha*F(phi).
    """
    a1 = -demar.u_ch
    a2 = geom.r_p / demar.Lc0
    dKc = a1 * Kc + a2 * Kc * dphi + demar.u_ch * demar.Km * alpha_F
    dFc = geom.r_p * Kc * dphi + a1 * Fc + a2 * Fc * dphi + demar.u_ch * demar.Fm * alpha_F
    return dKc, dFc


# --------------------------------------------------------------------------------------
# Stateful block
# --------------------------------------------------------------------------------------
MUSCLE_MODELS = ("full", "simplified")


class DemarMuscle:
    """Quadriceps force from pulse width and knee motion (docs/physics.md §2), stepped by ``step``.

    model="full": eq. (4) driven by the pulse train (alpha sampled at each pulse and held,
    u_ch from ``chemical_control``). model="simplified": eq. (8) with alpha = recruitment(pw).
    Torque is extension-positive (docs/physics.md §0): r_p * Fc.
    """

    def __init__(
        self,
        model: str = "full",
        demar: DemarParams = DEFAULT_DEMAR,
        geom: QuadricepsGeometry = DEFAULT_GEOMETRY,
        stim: StimulationParams = DEFAULT_STIMULATION,
    ) -> None:
        if model not in MUSCLE_MODELS:
            raise ValueError(f"unknown DEMAR model {model!r}; valid: {', '.join(MUSCLE_MODELS)}")
        self.model = model
        self.demar = demar
        self.geom = geom
        self.stim = stim
        self._L_m0 = muscle_rest_length(demar, geom)
        self._L_q0 = rest_length(geom)
        self._period = 1.0 / stim.frequency
        self.reset()

    # --- state --------------------------------------------------------------------------
    def reset(self, Kc: float = 0.0, Fc: float = 0.0) -> None:
        """Start from contractile stiffness Kc (N/m) and force Fc (N), no pulse yet, t = 0."""
        self._Kc = float(Kc)
        self._Fc = float(Fc)
        self._alpha = 0.0  # recruited fraction currently acting (held between pulses)
        self._last_pulse = -1  # index k of the last pulse sampled (full model)
        self._t = 0.0  # time reached by the last step

    def get_state(self) -> dict[str, float]:
        """Everything needed to resume bit-identically (floats only)."""
        return {
            "Kc": self._Kc,
            "Fc": self._Fc,
            "alpha": self._alpha,
            "last_pulse": float(self._last_pulse),
            "t": self._t,
        }

    def set_state(self, state: dict[str, float]) -> None:
        """Restore a ``get_state`` snapshot."""
        self._Kc = float(state["Kc"])
        self._Fc = float(state["Fc"])
        self._alpha = float(state["alpha"])
        self._last_pulse = int(state["last_pulse"])
        self._t = float(state["t"])

    @property
    def Kc(self) -> float:
        return self._Kc

    @property
    def Fc(self) -> float:
        return self._Fc

    @property
    def force(self) -> float:
        """Quadriceps force Fc (N)."""
        return self._Fc

    @property
    def torque(self) -> float:
        """Extension torque r_p*Fc (N m)."""
        return self.geom.r_p * self._Fc

    @property
    def alpha(self) -> float:
        """Recruited fraction acting now."""
        return self._alpha

    @property
    def u_ch(self) -> float:
        """Chemical control (1/s) at the time reached by the last step."""
        if self.model == "simplified":
            return self.demar.u_ch
        return chemical_control(self._t, self.demar, self.stim)

    # --- stepping -----------------------------------------------------------------------
    def _force_length_fast(self, phi: float) -> float:
        rel = ((self.geom.r_p * (phi - math.pi / 2)) / self._L_q0) / self.geom.b_l
        return math.exp(-rel * rel)

    def step(self, t: float, h: float, pulse_width: float, phi: float, dphi: float) -> None:
        """Advance over [t, t+h] with pulse_width (s), phi (rad), dphi (rad/s) held.

        RK4 substeps <= MAX_SUBSTEP; the full model splits them exactly at the u_ch switching
        instants k/f and k/f + T_c. Non-finite inputs: pw -> 0, phi -> pi/2, dphi -> 0; phi and
        dphi are clipped to PHI_INPUT_RANGE / DPHI_INPUT_LIMIT.
        """
        if not (h > 0.0 and math.isfinite(h) and math.isfinite(t)):
            return
        if not math.isfinite(pulse_width):
            pulse_width = 0.0
        if not math.isfinite(phi):
            phi = math.pi / 2
        if not math.isfinite(dphi):
            dphi = 0.0
        phi = min(PHI_INPUT_RANGE[1], max(PHI_INPUT_RANGE[0], phi))
        dphi = min(DPHI_INPUT_LIMIT, max(-DPHI_INPUT_LIMIT, dphi))
        f_l = self._force_length_fast(phi)  # L_q is linear in phi: same as force_length()
        if self.model == "simplified":
            self._step_simplified(h, recruitment(pulse_width, self.stim), f_l, dphi)
        else:
            self._step_full(t, h, pulse_width, f_l, dphi)
        self._t = t + h
        if not (math.isfinite(self._Kc) and math.isfinite(self._Fc)):  # defensive, unreachable
            self._Kc, self._Fc = 0.0, 0.0

    def _step_simplified(self, h: float, alpha: float, f_l: float, dphi: float) -> None:
        self._alpha = alpha
        d = self.demar
        a1 = -d.u_ch
        a2 = self.geom.r_p / d.Lc0
        a4 = self.geom.r_p
        # x' = M x + c with constant M, c over the step (inputs held): RK4 on a linear system.
        m11 = a1 + a2 * dphi
        m21 = a4 * dphi
        m22 = a1 + a2 * dphi
        c1 = d.u_ch * d.Km * alpha * f_l
        c2 = d.u_ch * d.Fm * alpha * f_l
        n = max(1, math.ceil(h / MAX_SUBSTEP - 1e-9))
        s = h / n
        Kc, Fc = self._Kc, self._Fc
        for _ in range(n):
            k1a = m11 * Kc + c1
            k1b = m21 * Kc + m22 * Fc + c2
            xa, xb = Kc + 0.5 * s * k1a, Fc + 0.5 * s * k1b
            k2a = m11 * xa + c1
            k2b = m21 * xa + m22 * xb + c2
            xa, xb = Kc + 0.5 * s * k2a, Fc + 0.5 * s * k2b
            k3a = m11 * xa + c1
            k3b = m21 * xa + m22 * xb + c2
            xa, xb = Kc + s * k3a, Fc + s * k3b
            k4a = m11 * xa + c1
            k4b = m21 * xa + m22 * xb + c2
            Kc += s / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            Fc += s / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
        self._Kc, self._Fc = Kc, Fc

    def _step_full(self, t: float, h: float, pulse_width: float, f_l: float, dphi: float) -> None:
        d, f, period, eps = self.demar, self.stim.frequency, self._period, EVENT_TOLERANCE
        t_end = t + h
        E_dot = self.geom.r_p * dphi / self._L_m0
        alpha_new = recruitment(pulse_width, self.stim)
        # Breakpoints: pulse instants (alpha sampled, u_ch -> +U_c) and ends of contraction.
        cuts: list[tuple[float, int]] = []  # (time, pulse index or -1)
        k = math.floor((t + eps) * f)
        while True:
            tp = k * period
            if tp >= t_end - eps:
                break
            if tp >= t - eps:
                cuts.append((tp, k))
            tc = tp + d.T_c
            if t + eps < tc < t_end - eps:
                cuts.append((tc, -1))
            k += 1
        cuts.sort()
        Kc, Fc, alpha = self._Kc, self._Fc, self._alpha
        t0 = t
        for tb, kp in [*cuts, (t_end, -1)]:
            if tb - t0 > eps:
                u = chemical_control(0.5 * (t0 + tb), d, self.stim)
                Kc, Fc = self._rk4_full(Kc, Fc, alpha * f_l, u, E_dot, tb - t0)
                t0 = tb
            if kp > self._last_pulse:  # a pulse: recruit from the (held) pulse width
                alpha = alpha_new
                self._last_pulse = kp
        self._Kc, self._Fc, self._alpha = Kc, Fc, alpha

    def _rk4_full(
        self, Kc: float, Fc: float, alpha_F: float, u: float, E_dot: float, span: float
    ) -> tuple[float, float]:
        d, L_m0 = self.demar, self._L_m0
        n = max(1, math.ceil(span / MAX_SUBSTEP - 1e-9))
        s = span / n
        for _ in range(n):
            k1a, k1b, _ = full_model_rhs(Kc, Fc, alpha_F, u, E_dot, d, L_m0)
            k2a, k2b, _ = full_model_rhs(
                Kc + 0.5 * s * k1a, Fc + 0.5 * s * k1b, alpha_F, u, E_dot, d, L_m0
            )
            k3a, k3b, _ = full_model_rhs(
                Kc + 0.5 * s * k2a, Fc + 0.5 * s * k2b, alpha_F, u, E_dot, d, L_m0
            )
            k4a, k4b, _ = full_model_rhs(Kc + s * k3a, Fc + s * k3b, alpha_F, u, E_dot, d, L_m0)
            Kc += s / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            Fc += s / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
        return Kc, Fc
