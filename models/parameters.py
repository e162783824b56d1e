"""Every physical and control parameter of kneecosim, in one place, with its source.

Sources: [FES] Mohammed et al., Control Eng. Practice 20 (2012); [AAN] Hassani, Mohammed, Amirat,
Robotics: Science and Systems IX (2013); docs/physics.md §N = the project's physics contract.
"chosen" marks a value the papers do not give, with why.
All values in SI units (angles in rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

G = 9.81  # m/s^2


# --------------------------------------------------------------------------------------
# Knee joint plant, docs/physics.md §1
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class KneeParams:
    """Knee/shank pendulum: J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext."""

    J: float  # kg m^2, inertia of shank (+ foot, + orthosis) about the knee
    tau_g: float  # N m, gravity torque amplitude m g l_c
    B: float  # N m s/rad, viscous damping
    K: float  # N m/rad, joint elasticity
    phi_r: float = math.pi / 2  # rad, rest angle of the elastic term (chosen: hanging position)
    # Hard stops (chosen, docs/physics.md §1): stiff spring-damper outside
    # [phi_stop_low, phi_stop_high]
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
# [FES] Table 3's I is below m l_c^2 for all three subjects (healthy 0.1682 < 0.185), so it is
# about the shank's centre of mass; about the knee axis (parallel axis) I + m l_c^2 = 0.353 kg m^2
# (De Leva: 0.36). The physically consistent alternative to FES_HEALTHY (docs/physics.md 1).
FES_HEALTHY_KNEE_AXIS = replace(FES_HEALTHY, J=0.1682 + 4.8852 * 0.1946**2)
# [AAN] Table I: subject + orthosis, rest at phi_r = pi/2 (docs/physics.md §0).
AAN_SUBJECT = KneeParams(J=0.7, tau_g=18.0, B=2.0, K=4.0)

KNEE_PRESETS: dict[str, KneeParams] = {
    "fes_healthy": FES_HEALTHY,
    "fes_healthy_knee_axis": FES_HEALTHY_KNEE_AXIS,
    "fes_paraplegic_1": FES_PARAPLEGIC_1,
    "fes_paraplegic_2": FES_PARAPLEGIC_2,
    "aan_subject": AAN_SUBJECT,
}
# [FES] Table 4: standard deviations are 2-13 % of the means; the spread for robustness sweeps.
FES_PARAMETER_SPREAD = 0.10  # relative std (chosen within Table 4's 2-13 %)
# [FES] Table 4, healthy subject: relative sd of the identified mu (B) and lambda (K). Table 3
# gives none for I, m, l_c: J and tau_g use FES_PARAMETER_SPREAD (sweeps/fes_patients.toml,
# checked against these by tests/test_sweep.py).
FES_HEALTHY_RELATIVE_SD = {"B": 0.064845, "K": 0.02266}


# --------------------------------------------------------------------------------------
# DEMAR quadriceps, docs/physics.md §2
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
    """Bestel-Sorine/DEMAR muscle, [FES] eq. (4), (8), Table 5, docs/physics.md §2."""

    Ks: float = 1e4  # N/m, serial element stiffness (Table 5)
    Lc0: float = 0.41  # m, contractile element rest length (Table 5)
    Ls0: float = 0.08  # m, serial element rest length (Table 5)
    # Simplified model (eq. 8): constant chemical control and maximal force/stiffness (chosen).
    u_ch: float = 10.0  # 1/s
    Fm: float = 800.0  # N
    Km: float = 1e4  # N/m
    # Full model: pulse-driven chemical control (chosen, docs/physics.md §2).
    U_c: float = 36.0  # 1/s, contraction rate for T_c after each pulse
    U_r: float = 1.33  # 1/s, relaxation rate until the next pulse
    T_c: float = 0.010  # s
    Fm_full: float = 889.0  # N, so the pulse average equals Fm
    Km_full: float = 1.11e4  # N/m, so the pulse average equals Km
    # Muscle (parallel element) rest length L_m0 of eq. (4): chosen = L_q(pi/2), the rest length.
    L_m0: float | None = None


@dataclass(frozen=True)
class StimulationParams:
    """Pulse train and recruitment curve alpha(PW) at fixed current (chosen, docs/physics.md §2)."""

    frequency: float = 25.0  # Hz ([FES])
    current: float = 0.150  # A ([FES] 2.6.2: maximal current 150 mA)
    pw_max: float = 500e-6  # s ([FES] 2.6.2: maximal pulse width 500 us)
    pw_threshold: float = 50e-6  # s, below this nothing is recruited (chosen)
    pw_half: float = 250e-6  # s, sigmoid midpoint (chosen)
    pw_slope: float = 50e-6  # s, sigmoid width (chosen)


# --------------------------------------------------------------------------------------
# [FES] controllers, docs/physics.md §3
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MpcParams:
    """[FES] eqs. (19)-(20). Q acts on y in degrees, R on dv normalised by v_scale."""

    Ts: float = 0.01  # s
    Np: int = 30
    Nu: int = 10
    Q: float = 1.0
    R: float = 0.5
    phi_min: float = 0.0  # rad
    phi_max: float = math.pi / 2  # rad
    # Units of Q and R (docs/physics.md §3 asks them stated): Q = 1 weighs (y - w)^2 with y in
    # degrees; R = 0.5 weighs (dv / v_scale)^2, v normalised by v_scale (rad/s^3).
    # chosen ([FES] gives Q and R but not the unit of v in R's term, so R's effective weight is
    # R / v_scale^2 and Q:R = 1:0.5 holds only at v_scale = 1 rad/s^3): 8 rad/s^3, about 1/190
    # of |a6 a5 F| ~ 1500 rad/s^3 at 45 deg. Reason: it was tuned to give Fig. 14's contrast
    # (no saturation for MPC) with the reference trajectory extension below; with the paper's
    # plain set point the report's fragility scan gives the interval over which the Fig. 14
    # claims hold. None: the span at F = 1.
    v_scale: float | None = 8.0
    # Soft output constraint (chosen): quadratic and exact-penalty weights on the slack (deg),
    # large against Q*Np*(tens of deg)^2 so the constraint only yields when infeasible.
    slack_weight: float = 1e5
    slack_linear_weight: float = 1e3
    # Reference over the horizon. [FES] eq. (19) tracks y_d itself: 0 s, the paper's law (the
    # FesController's default). A positive value is a labelled extension (Camacho & Bordons'
    # reference trajectory w_{k+i}: starts at the measured output and joins the set point as
    # exp(-i Ts / tau)); the extension cases use 0.15 s (chosen: the shortest that removes the
    # Fig. 14 step's overshoot).
    reference_time_constant: float = 0.0  # s


@dataclass(frozen=True)
class PolePlacementParams:
    """[FES] eqs. (16)-(18): closed-loop poles of the error chain e''' + k2 e'' + k1 e' + km e."""

    # chosen ([FES] gives no poles): a slow pole (-3 1/s) sets the convergence and two fast ones
    # (-20, -25 1/s) give a high-gain law that saturates alpha at 0 while braking a 45 deg step,
    # as [FES] Fig. 14 shows. Reason: picked to show Fig. 14's contrast, not from the paper; the
    # report's fragility scan of the slow pole gives the interval over which the Fig. 14 claims
    # hold. Slow poles alone (-4, -5, -6) never saturate.
    poles: tuple[float, float, float] = (-3.0, -20.0, -25.0)  # 1/s


DEFAULT_DEMAR = DemarParams()
DEFAULT_GEOMETRY = QuadricepsGeometry()
DEFAULT_STIMULATION = StimulationParams()
DEFAULT_MPC = MpcParams()
DEFAULT_POLE_PLACEMENT = PolePlacementParams()


# --------------------------------------------------------------------------------------
# [AAN] orthosis chain: Hill muscles, EMG processing, AAN law, simulated wearer
# (docs/physics.md §4, §5; muscle order RF, VL, VM, VI, SM, ST, BL, BS as geometry.py)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HillMuscleParams:
    """Stiff-tendon Hill muscles, [AAN] eqs. (4)-(9), docs/physics.md §4. Lengths in m, forces in N.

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

    def __post_init__(self) -> None:
        # tuples keep the dataclass hashable (hill.py caches compiled arrays per parameter set)
        for name in ("l_o_m", "l_s_t", "F_max", "S_c"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))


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


# The muscle parameters of the OpenSim model the geometry comes from (gait2392, docs/physics.md
# §4a table: F_max, l_opt, l_ts; S_c = 1). Chosen for the simulated wearer: they belong to the
# geometry they are used with, every fibre stays above 0.2 l_o_m over 0..90 deg (Table II's sets
# take rectus femoris to 0), and the torques meet both anchors of docs/physics.md §4a: about
# 216 N m of maximal extension and 99 N m of hamstring flexion at 45 deg (Table II literature:
# 191 and 76; identified: 217 and 29).
GAIT2392_MUSCLES = HillMuscleParams(
    l_o_m=(0.1140, 0.0840, 0.0890, 0.0870, 0.0800, 0.2010, 0.1090, 0.1730),
    l_s_t=(0.3100, 0.1570, 0.1260, 0.1360, 0.3590, 0.2555, 0.3260, 0.0890),
    F_max=(1169.0, 1871.0, 1294.0, 1365.0, 1288.0, 410.0, 896.0, 804.0),
    S_c=(1.0,) * 8,
    label="gait2392 (OpenSim)",
)
# Plausible normalised fibre length over the motion range (chosen): within 0.5-1.5 l_o_m the
# force-length curve of [AAN] eq. (6) (gamma = 0.45) keeps f_l >= exp(-0.25/0.45) = 0.57;
# outside, the muscle loses most of its force from length alone.
FIBRE_LENGTH_PLAUSIBLE = (0.5, 1.5)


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
EMG_SENSOR_NOISE_MV = 0.001  # mV (Delsys-class sensors: baseline noise < 1 uV rms)
# Realism layer of the [AAN] scenarios (chosen, no number in [AAN]): EMG noise as recorded beside
# a running motor drive (mains and switching interference, 5 uV rms) and an electrode gain that
# rises 10 % per minute as sweat lowers the skin-electrode impedance. The wearer FMU's defaults
# are the ideal values (sensor noise above, no drift); the scenarios set these.
EMG_REALISTIC_NOISE_MV = 0.005  # mV
EMG_GAIN_DRIFT_PER_MIN = 0.10  # relative amplitude change per minute


@dataclass(frozen=True)
class OrthosisHardwareParams:
    """Realism layer of the orthosis chain (models/orthosis_hardware.py). [AAN] IV names the
    hardware (Maxon BLDC + EPOS 70/10 current regulator, incremental encoder, dSPACE DS1103 at
    1 kHz, velocity by numerical differentiation) but gives no numbers: values are chosen, each
    with its reason. IDEAL_ORTHOSIS_HARDWARE (all zero, efficiency 1) passes the exact states
    and command."""

    # chosen: a 1024-line incremental encoder on the joint read in quadrature (x4), a common
    # choice for joint-side orthosis encoders; 0.088 deg per count.
    counts_per_rev: int = 4096
    # chosen: angle noise before quantisation (rad rms), 0.02 deg: mechanical play and
    # electrical noise of the read-out; of the order of one count.
    angle_noise: float = math.radians(0.02)
    # chosen: first-order low-pass of the backward difference (Hz); 20 Hz passes the
    # 0.2 Hz trajectory and its harmonics and cuts the 1.5 rad/s count steps at 1 kHz.
    velocity_cutoff: float = 20.0
    # chosen: 1 control period (1 ms at [AAN]'s 1 kHz) between the sample that is read and the
    # command that is applied (read, compute, write on the next tick).
    delay_samples: int = 1
    # chosen: first-order torque bandwidth (Hz) of current loop + drive train; EPOS current
    # loops close at kHz rates, a geared drive with cable/belt compliance at tens of Hz.
    torque_bandwidth: float = 50.0
    # chosen: Coulomb and viscous friction of a geared BLDC drive reflected to the knee, of
    # the order reported for geared knee exoskeleton drives (about 1 N m, 0.1-0.5 N m s/rad).
    coulomb_friction: float = 1.0  # N m
    viscous_friction: float = 0.3  # N m s/rad
    # chosen: velocity scale of the smoothed sign tanh(phi'/v) of the Coulomb term (rad/s).
    friction_velocity: float = 0.01
    # chosen: efficiency of the gear train between the motor and the knee. A gearhead loses a
    # share (1 - eta) of the torque it transmits to friction (load-dependent friction); maxon's
    # planetary gearhead data give maximum efficiencies of about 90 % for one stage, about
    # 70-80 % for three. [AAN] names the maxon BLDC + EPOS 70/10 but not the gearhead (no
    # part's value could be checked); a knee drive needs a reduction of the order of 100:1,
    # i.e. three stages: 0.75. Not fitted to any result (its effect: docs/physics.md section 5a).
    gear_efficiency: float = 0.75


DEFAULT_ORTHOSIS_HARDWARE = OrthosisHardwareParams()
IDEAL_ORTHOSIS_HARDWARE = OrthosisHardwareParams(
    counts_per_rev=0,
    angle_noise=0.0,
    velocity_cutoff=0.0,
    delay_samples=0,
    torque_bandwidth=0.0,
    coulomb_friction=0.0,
    viscous_friction=0.0,
    gear_efficiency=1.0,
)

DEFAULT_EMG_FILTER = EmgFilterParams()
DEFAULT_AAN_GAINS = AanGains()


# --------------------------------------------------------------------------------------
# [FES] observer, fail-safe limits and an alternative pulse-rate preset (FES controller engineer)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObserverParams:
    """EKF on the simplified model (docs/physics.md §3: only phi is measured). All values chosen.

    Noise intensities are continuous-time (per second) for [Kc, Fc, phi, phi'].
    """

    # Tuned (chosen) on the full-muscle plant: with 0.1 deg angle noise MPC holds 45 deg within
    # 0.15 deg rms; Kc, Fc noise covers the full-vs-simplified muscle mismatch (pulse ripple).
    process_noise: tuple[float, float, float, float] = (500.0**2, 50.0**2, 1e-6, 0.25)
    # rad^2: twice a 0.1 deg goniometer's noise std, so the filter also smooths model mismatch.
    measurement_noise: float = math.radians(0.2) ** 2
    initial_std: tuple[float, float, float, float] = (200.0, 20.0, math.radians(1.0), 0.1)
    max_substep: float = 0.005  # s, RK4 substep of the prediction
    # Offset-free augmentation: a random-walk flexion acceleration bias (rad/s^2).
    estimate_disturbance: bool = False  # extension (see FES_BIAS_TIME_CONSTANT); off = paper
    disturbance_noise: float = 10.0  # (rad/s^2)^2 per s (tuned: Fig. 16 mismatch within 0.1 deg)
    disturbance_initial_std: float = 1.0  # rad/s^2


@dataclass(frozen=True)
class FesSafetyLimits:
    """Inputs outside these make FesControlLaw output alpha = 0 with a fault (chosen: well
    outside anything physical, so only sensor/wiring failures trip them)."""

    phi_range: tuple[float, float] = (math.radians(-30.0), math.radians(150.0))  # rad
    dphi_max: float = 50.0  # rad/s
    Kc_range: tuple[float, float] = (-1e3, 1e6)  # N/m
    Fc_range: tuple[float, float] = (-1e4, 1e4)  # N
    reference_max: float = 1e6  # |y_d| (rad) and its derivatives


DEFAULT_OBSERVER = ObserverParams()
DEFAULT_FES_SAFETY = FesSafetyLimits()
# Offset-free IOFL: an EXTENSION, off by default ([FES] eq. 16 and its MPC have no integral
# action). The controller estimates a constant flexion-acceleration bias d (phi'' = model + d;
# absorbs e.g. a wrong shank mass / centre of gravity) from the measured phi' (true-state mode)
# or as an EKF state (observer mode, ObserverParams.estimate_disturbance). Reason: [FES] ran its
# MPC through the MATLAB MPC Toolbox (mpcsim, section 4), whose default estimator adds an
# integrating output disturbance to every measured output and so tracks without offset; this
# bias is our stand-in for it (a different disturbance model with the same steady-state effect).
FES_OFFSET_FREE = False  # the paper's law (the default); True: the labelled extension
# Time constant of the true-state bias filter when the extension is on (chosen: 0.2 s removes a
# 20 % mass/CoG mismatch's offset within ~1 s without exciting the 25 Hz ripple).
FES_BIAS_TIME_CONSTANT = 0.2  # s
# Alternative pulse-rate preset (chosen): with U_r = 1.33/s the force relaxes only
# 1 - exp(-U_r (1/f - T_c)/D), 3-4 %, between pulses, a 6-9 N peak-to-peak ripple at alpha =
# 0.25 (docs/physics.md §2, corrected). Faster relaxation with the same duty-cycle average
# (d U_c + (1-d) U_r = u_ch = 10/s) and Fm_full, Km_full rescaled by u_ch/(d U_c) gives a
# ~25-30 N ripple, for users whose muscle relaxes faster.
DEMAR_STRONG_RIPPLE = replace(
    DemarParams(),
    U_c=22.0,
    U_r=6.0,
    Fm_full=800.0 * 10.0 / (0.25 * 22.0),
    Km_full=1e4 * 10.0 / (0.25 * 22.0),
)


# --------------------------------------------------------------------------------------
# Identification, docs/physics.md §6 (identification engineer; models/identification.py)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IdentificationSettings:
    """Filters, windows and bounds of the [FES] pendulum test and [AAN] steps I-II."""

    filter_order: int = 4  # zero-lag Butterworth, 4th-order design run forward-backward ([AAN])
    # [AAN] III.B: 3 Hz. [FES] 2.6.1 chooses it per subject; with parallel filtering (every term
    # of the equation through the same filter) 3 Hz passes the ~1 Hz swing unbiased (chosen).
    pendulum_cutoff: float = 3.0  # Hz
    orthosis_cutoff: float = 3.0  # Hz, also the torque/angle filter of step II ([AAN] III.B)
    release_tolerance: float = math.radians(0.5)  # rad, motion that marks the release (chosen)
    # Samples within filter_edge / cut-off of a record's ends or of the release are not fitted,
    # and the Newey-West lag window spans as long (chosen: the 4th-order forward-backward
    # filter's impulse response has decayed below 1 % after ~3 / cut-off; 1 / cut-off leaves
    # a 1-10 % bias on K in the pendulum test).
    filter_edge: float = 3.0
    # Static holds of eq. (20) (chosen): still below 0.5 deg/s for >= 1 s, 0.25 s trimmed
    # off each end (the 3 Hz filter's transients).
    hold_still_speed: float = math.radians(0.5)  # rad/s
    hold_min_duration: float = 1.0  # s
    hold_trim: float = 0.25  # s
    # Step II (chosen): decimate to 50 Hz (the torque is 3 Hz band-limited: still 8x its
    # Nyquist rate), 2 alternating rounds extensors/flexors, bounds as factors of the start
    # (literature) values: wider than [AAN] Table II's identified/literature ratios
    # (0.87-1.33; F_max of RF 1.68, which the F_max bound does not reach).
    muscle_fit_rate: float = 50.0  # Hz
    muscle_sweeps: int = 2
    muscle_max_nfev: int = 100  # per group and round (each costs 5 model evaluations)
    muscle_bounds: tuple[tuple[str, tuple[float, float]], ...] = (
        ("l_s_t", (0.7, 1.4)),
        ("l_o_m", (0.7, 1.4)),
        ("F_max", (0.5, 2.0)),
        ("S_c", (0.8, 1.4)),
    )


DEFAULT_IDENTIFICATION = IdentificationSettings()

# UCI lower-limb EMG data set, subject 5 (docs/physics.md §4b). Its files give no body mass,
# height or sex: chosen typical adult male values for the De Leva shank-foot parameters.
UCI_SUBJECT_MASS = 75.0  # kg (chosen)
UCI_SUBJECT_HEIGHT = 1.75  # m (chosen)
UCI_SUBJECT_SEX = "male"  # (chosen)
# Seated trial: the knee rests near 64 deg with quiet EMG, so the foot is supported there (a
# hanging shank would need ~5 N m of quadriceps torque). Samples within this margin of the rest
# angle are "supported": inverse dynamics does not give the muscle torque there (chosen).
UCI_SUPPORT_MARGIN = math.radians(5.0)  # rad
# No MVC trial in the data set: each channel's MVC level is the recording's own envelope
# maximum and its rest level the envelope minimum (chosen). F_max then absorbs the unknown
# fraction of MVC that maximum represents, so its lower bound is relaxed to 1 % (chosen).
UCI_F_MAX_BOUNDS = (0.01, 2.0)
