"""Every physical and control parameter of kneecosim, in one place, with its source.

Sources: [FES] Mohammed et al., Control Eng. Practice 20 (2012); [AAN] the EMG-driven orthosis
paper; MODELS.md = ../shared/MODELS.md. "chosen" marks a value the papers do not give, with why.
All values in SI units (angles in rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

G = 9.81  # m/s^2


# --------------------------------------------------------------------------------------
# Knee joint plant, MODELS.md section 1
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KneeParams:
    """Knee/shank pendulum: J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext."""

    J: float  # kg m^2, inertia of shank (+ foot, + orthosis) about the knee
    tau_g: float  # N m, gravity torque amplitude m g l_c
    B: float  # N m s/rad, viscous damping
    K: float  # N m/rad, joint elasticity
    phi_r: float = math.pi / 2  # rad, rest angle of the elastic term (chosen: hanging position)
    # Hard stops (chosen, MODELS.md 1): stiff spring-damper outside [phi_stop_low, phi_stop_high]
    phi_stop_low: float = math.radians(-5.0)
    phi_stop_high: float = math.radians(120.0)
    k_stop: float = 200.0  # N m/rad (chosen: stiff but integrable at 1 ms with RK4)
    b_stop: float = 2.0  # N m s/rad (chosen: critically damps the stop for J ~ 0.2)

    def with_mass_scaling(self, mass: float = 1.0, lc: float = 1.0) -> KneeParams:
        """Return a copy with shank mass and centre-of-gravity distance scaled."""
        return replace(self, tau_g=self.tau_g * mass * lc)


# [FES] Tables 3 and 4: tau_g = m g l_c from the tabulated m, l_c.
FES_HEALTHY = KneeParams(J=0.1682, tau_g=4.8852 * G * 0.1946, B=0.0838, K=0.17)
FES_PARAPLEGIC_1 = KneeParams(J=0.1536, tau_g=4.5830 * G * 0.192, B=0.0659, K=0.1095)
FES_PARAPLEGIC_2 = KneeParams(J=0.2092, tau_g=5.6162 * G * 0.2026, B=0.0897, K=0.0529)
# [AAN] Table I: subject + orthosis, rest at phi_r = pi/2 (MODELS.md section 0).
AAN_SUBJECT = KneeParams(J=0.7, tau_g=18.0, B=2.0, K=4.0)

KNEE_PRESETS: dict[str, KneeParams] = {
    "fes_healthy": FES_HEALTHY,
    "fes_paraplegic_1": FES_PARAPLEGIC_1,
    "fes_paraplegic_2": FES_PARAPLEGIC_2,
    "aan_subject": AAN_SUBJECT,
}
# [FES] Table 4: standard deviations are 2-13 % of the means; the spread for robustness sweeps.
FES_PARAMETER_SPREAD = 0.10  # relative std (chosen within Table 4's 2-13 %)


# --------------------------------------------------------------------------------------
# DEMAR quadriceps, MODELS.md section 2
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QuadricepsGeometry:
    """[FES] eq. (1) and Table 1."""

    L0: float = 0.3726  # m, thigh length
    r_p: float = 0.0397  # m, moment arm (pulley radius)
    L_iq: float = 0.0401  # m, insertion of the quadriceps on the shank
    b_l: float = 0.15  # -, force-length width (chosen: F(0)~0.41, F(45 deg)~0.80)


@dataclass(frozen=True)
class DemarParams:
    """Bestel-Sorine/DEMAR muscle, [FES] eq. (4), (8), Table 5, MODELS.md 2."""

    Ks: float = 1e4  # N/m, serial element stiffness (Table 5)
    Lc0: float = 0.41  # m, contractile element rest length (Table 5)
    Ls0: float = 0.08  # m, serial element rest length (Table 5)
    # Simplified model (eq. 8): constant chemical control and maximal force/stiffness (chosen).
    u_ch: float = 10.0  # 1/s
    Fm: float = 800.0  # N
    Km: float = 1e4  # N/m
    # Full model: pulse-driven chemical control (chosen, MODELS.md 2).
    U_c: float = 36.0  # 1/s, contraction rate for T_c after each pulse
    U_r: float = 1.33  # 1/s, relaxation rate until the next pulse
    T_c: float = 0.010  # s
    Fm_full: float = 889.0  # N, so the pulse average equals Fm
    Km_full: float = 1.11e4  # N/m, so the pulse average equals Km
    # Muscle (parallel element) rest length L_m0 of eq. (4): chosen = L_q(pi/2), the rest length.
    L_m0: float | None = None


@dataclass(frozen=True)
class StimulationParams:
    """Pulse train and recruitment curve alpha(PW) at fixed current (chosen, MODELS.md 2)."""

    frequency: float = 25.0  # Hz ([FES])
    current: float = 0.150  # A ([FES] 2.6.2: maximal current 150 mA)
    pw_max: float = 500e-6  # s ([FES] 2.6.2: maximal pulse width 500 us)
    pw_threshold: float = 50e-6  # s, below this nothing is recruited (chosen)
    pw_half: float = 250e-6  # s, sigmoid midpoint (chosen)
    pw_slope: float = 50e-6  # s, sigmoid width (chosen)


# --------------------------------------------------------------------------------------
# [FES] controllers, MODELS.md section 3
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MpcParams:
    """[FES] eqs. (19)-(20). Q and R act on y in degrees and dv normalised by v's bound span."""

    Ts: float = 0.01  # s
    Np: int = 30
    Nu: int = 10
    Q: float = 1.0
    R: float = 0.5
    phi_min: float = 0.0  # rad
    phi_max: float = math.pi / 2  # rad
    # v normalisation (rad/s^3). None: |a6*a5| = r_p*u_ch*Fm/J of the controller's model, the
    # span of v's bounds at F(phi) = 1 (chosen: a fixed scale keeps the QP Hessian constant).
    v_scale: float | None = None
    # Soft output constraint (chosen): quadratic and exact-penalty weights on the slack (deg),
    # large against Q*Np*(tens of deg)^2 so the constraint only yields when infeasible.
    slack_weight: float = 1e5
    slack_linear_weight: float = 1e3


@dataclass(frozen=True)
class PolePlacementParams:
    """[FES] eqs. (16)-(18): closed-loop poles of the error chain e''' + k2 e'' + k1 e' + km e."""

    poles: tuple[float, float, float] = (-4.0, -5.0, -6.0)  # 1/s (chosen, see fes controller)


DEFAULT_DEMAR = DemarParams()
DEFAULT_GEOMETRY = QuadricepsGeometry()
DEFAULT_STIMULATION = StimulationParams()
DEFAULT_MPC = MpcParams()
DEFAULT_POLE_PLACEMENT = PolePlacementParams()


# --------------------------------------------------------------------------------------
# [AAN] orthosis chain: Hill muscles, EMG processing, AAN law, simulated wearer
# (MODELS.md sections 4, 5; muscle order RF, VL, VM, VI, SM, ST, BL, BS as geometry.py)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HillMuscleParams:
    """Stiff-tendon Hill muscles, [AAN] eqs. (4)-(9), MODELS.md 4. Lengths in m, forces in N.

    ``S_c`` scales the geometry's l_mt (and so r = d(S_c l_mt)/dphi, [AAN] III.A Step II).
    v_max = v_max_factor * l_o_m per second ([AAN]: 10 l_o_m/s).
    """

    l_o_m: tuple[float, ...]  # optimal fibre length
    l_s_t: tuple[float, ...]  # tendon slack length
    F_max: tuple[float, ...]  # maximal isometric force
    S_c: tuple[float, ...]  # geometry scale factor
    v_max_factor: float = 10.0  # 1/s ([AAN] III.B, [35])
    B_m: float = 0.1  # -, muscle damping of f_d ([AAN] III.B, [35])
    gamma: float = 0.45  # -, f_l shape factor ([AAN] eq. 6, [31])
    tau_act: float = 0.02  # s, activation time constant ([AAN] III.B, [34])
    tau_deact: float = 0.06  # s, deactivation time constant ([AAN] III.B, [34])
    label: str = ""


# [AAN] Table II, identified ("-") and literature ("*", [1] Arnold 2010) columns.
AAN_IDENTIFIED = HillMuscleParams(
    l_o_m=(0.100, 0.084, 0.0824, 0.082, 0.072, 0.181, 0.107, 0.171),
    l_s_t=(0.452, 0.172, 0.123, 0.133, 0.379, 0.243, 0.307, 0.099),
    F_max=(1314.0, 2050.0, 1381.0, 1318.0, 1090.0, 324.0, 694.0, 400.0),
    S_c=(1.33, 1.02, 1.0, 1.14, 1.1, 1.08, 1.07, 1.04),
    label="[AAN] Table II identified",
)
AAN_LITERATURE = HillMuscleParams(
    l_o_m=(0.084, 0.082, 0.089, 0.087, 0.080, 0.201, 0.109, 0.173),
    l_s_t=(0.346, 0.157, 0.126, 0.136, 0.359, 0.262, 0.341, 0.100),
    F_max=(780.0, 1870.0, 1295.0, 1235.0, 1030.0, 330.0, 720.0, 413.0),
    S_c=(1.0, 1.0, 1.15, 1.0, 1.0, 1.0, 1.0, 1.0),
    label="[AAN] Table II literature",
)


@dataclass(frozen=True)
class EmgFilterParams:
    """[AAN] section III EMG processing: high-pass, full-wave rectification, low-pass, / MVC."""

    fs: float = 1000.0  # Hz ([AAN] IV: dSPACE loop at 1 kHz)
    highpass_hz: float = 30.0  # [AAN] III.B
    highpass_order: int = 4  # [AAN] III.B
    lowpass_hz: float = 2.0  # [AAN] III.B
    # chosen: [AAN] gives no order; 2nd order halves the envelope lag of a 4th order
    # (DC group delay ~0.11 s vs ~0.21 s) with a ~5 % ripple on band-limited EMG.
    lowpass_order: int = 2


@dataclass(frozen=True)
class AanGains:
    """[AAN] eqs. (10)-(11) gains from section IV, plus the lambda' estimate (chosen)."""

    lambda0: float = 40.0  # 1/s
    Kd: float = 20.0  # N m s/rad
    K1: float = 10.0  # 1/rad
    K2: float = 1.0  # 1/(N m)
    # chosen: time constant of the filtered finite difference of |tau_h - tau_hd| used in
    # lambda'; the 2 Hz EMG envelope makes tau_h smooth, 10 ms only removes sample noise.
    tau_derivative: float = 0.01  # s


# chosen: [AAN] Fig. 5 reports orthosis torques up to 32 N m; 40 N m leaves 25 % headroom
# and is a typical continuous rating of a geared BLDC knee orthosis drive (Maxon + EPOS 70/10).
AAN_TAU_MAX = 40.0  # N m

# Simulated wearer's EMG (chosen, typical surface EMG): amplitude (rms) at full excitation,
# band 20-450 Hz, and broadband sensor noise (rms).
EMG_MVC_RMS_MV = 1.0  # mV
EMG_BAND_HZ = (20.0, 450.0)
EMG_SENSOR_NOISE_MV = 0.002  # mV

DEFAULT_EMG_FILTER = EmgFilterParams()
DEFAULT_AAN_GAINS = AanGains()
