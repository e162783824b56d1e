"""EMG-driven knee torque vs inverse dynamics on a UCI recording, both halves.

See docs/identification.md.

Rules (values in ``parameters.py``):

- Angle: ``uci_emg.knee_angle``, the zero-lag 3 Hz Butterworth and its derivatives ([AAN] III.B).
- Reference: inverse dynamics in the recording's posture (``posture.inverse_dynamics``).
- Foot support (sitting only): the seated rests (knee still and flexed, quiet EMG) need ~5 N m of
  gravity torque that no muscle gives, so the foot is on the floor there; samples flexed beyond
  ``support_margin`` short of the lowest rest angle (``support_angle``) are left out. Standing,
  the shank hangs at rest (gravity torque ~0): nothing is left out.
- Halves: split at the middle of the record; 3 / f_c at each end left out (filter transients).
  Each half is fitted and the other scored, both ways (``analyse_half``).
- EMG normalisation (no MVC trial): per channel, MVC level = maximum and rest level = minimum of
  the envelope over the *fit* half's samples (the causal envelope for the real-time estimator, the
  zero-lag one for the offline model), so the scored half is never used to calibrate.
- Channel map ``UCI_CHANNEL_MAP`` (vasti read VM, SM reads ST, BL/BS read BF).
- Estimators, each scored by R^2, Pearson r and rms error on both halves:
  ``rt_literature_gain`` the real-time estimator with the [AAN] literature set x one gain
  fitted on the fit half; ``rt_reduced`` / ``offline_reduced`` with the reduced set
  (``reduced_muscle_fit``); ``rt_full`` / ``offline_full`` with the full step II set
  (``muscle_identification``, bounded, standard errors reported); and two labelled extensions
  beyond [AAN]: ``rt_reduced_lead``, the real-time estimate plus T dtau/dt (a causal lead, T
  fitted on the fit half) and ``offline_reduced_emd``, the offline model with an
  electromechanical delay d (EMG leads force) chosen on the fit half; ``rt_causal_headroom``,
  the reduced set fitted on the real-time estimator's own (causal) activation, EMG normalised
  to ``HEADROOM`` x the fit half's maximum so that larger bursts elsewhere are not clipped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from kneecosim.models import identification as ident
from kneecosim.models.emg import EmgPipeline, envelope_offline
from kneecosim.models.emg_estimator import UCI_CHANNEL_MAP, EmgTorqueEstimator
from kneecosim.models.parameters import (
    AAN_LITERATURE,
    DEFAULT_EMG_FILTER,
    DEFAULT_IDENTIFICATION,
    UCI_F_MAX_BOUNDS,
    UCI_SUPPORT_MARGIN,
    HillMuscleParams,
    IdentificationSettings,
    KneeParams,
)
from kneecosim.models.posture import Posture, inverse_dynamics
from kneecosim.models.reduced_muscle_fit import (
    FitSegment,
    ReducedFitResult,
    apply_factors,
    fit_reduced,
    fit_single_gain,
    identify_reduced,
)
from kneecosim.models.uci_emg import UCI_CHANNELS, UciRecording, knee_angle

ESTIMATORS: dict[str, str] = {
    "rt_literature_gain": "real-time, literature set x 1 fitted gain",
    "rt_reduced": "real-time, reduced set",
    "offline_reduced": "offline, reduced set",
    "rt_full": "real-time, full step II set",
    "offline_full": "offline, full step II set",
    "rt_reduced_lead": "real-time, reduced + lead T (extension)",
    "offline_reduced_emd": "offline, reduced + delay d (extension)",
    "rt_causal_headroom": "real-time, causal fit + headroom (extension)",
}
LEAD_MAX = 0.3  # s, largest lead compensation (chosen: 3x the 2 Hz envelope's lag)
REST_SIDE = math.radians(30.0)  # rad: seated rests are flexed beyond, standing rests below (chosen)
SUPPORT_TOLERANCE = math.radians(10.0)  # rad: a rest this far from hanging is supported (chosen)
MIN_RANGE = math.radians(5.0)  # rad: a recording must move the knee at least this much (chosen)
EMD_GRID = tuple(0.01 * k for k in range(16))  # s, electromechanical delays tried (chosen)
# Normalisation level of ``rt_causal_headroom``: HEADROOM x the fit half's envelope maximum above
# rest (chosen: the maximum is no MVC; the fitted gains < 0.5 say the maximum drives the muscles
# to under half the literature strength, so 2 x the maximum stays below an MVC; docs §6b).
HEADROOM = 2.0


@dataclass(frozen=True)
class Score:
    r2: float
    r: float
    rms: float

    @staticmethod
    def of(reference: np.ndarray, estimate: np.ndarray) -> Score:
        return Score(
            ident.r_squared(reference, estimate),
            ident.correlation(reference, estimate),
            ident.rms_error(reference, estimate),
        )


@dataclass(frozen=True)
class Prepared:
    """A recording's kinematics, reference torque, masks and envelopes (``prepare``)."""

    rec: UciRecording
    posture: Posture
    knee: KneeParams
    time: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    tau_id: np.ndarray
    supported: np.ndarray
    valid: np.ndarray  # inside the filter edges and not supported
    first: np.ndarray  # first half of the record
    env_offline: np.ndarray  # (N, 4) zero-lag envelope
    env_causal: np.ndarray  # (N, 4) causal envelope (the real-time pipeline's)
    rest_angle: float  # rest posture as read (rad)
    angle_offset: float  # rad added to the goniometer angle


@dataclass(frozen=True)
class HalfResult:
    """Fit on ``fit_half``, scored on the other half."""

    fit_half: str
    train: np.ndarray
    test: np.ndarray
    estimates: dict[str, np.ndarray]
    scores: dict[str, tuple[Score, Score]]  # (fit half, scored half)
    reduced: ReducedFitResult
    full: ident.MuscleFitResult
    literature_gain: tuple[float, float]  # (gain, relative s.e.)
    literature_unscaled_rms: float  # N m, the literature set as is on the scored half
    lead: float  # s
    emd: float  # s
    c_offline: np.ndarray  # (N, 4) normalised with the fit half's levels
    causal_headroom: ReducedFitResult  # the reduced set of ``rt_causal_headroom``


def rest_holds(
    time: np.ndarray,
    phi: np.ndarray,
    dphi: np.ndarray,
    still_speed: float = math.radians(5.0),
    min_duration: float = 0.5,
) -> list[float]:
    """Median angle of every still posture: |phi'| < ``still_speed`` for at least
    ``min_duration`` s (chosen: the 5Nsen rests last 0.7-2 s)."""
    ranges = ident.find_static_holds(time, dphi, still_speed, min_duration, 0.0)
    return [float(np.median(phi[i0:i1])) for i0, i1 in ranges]


def rest_angle(time: np.ndarray, phi: np.ndarray, dphi: np.ndarray, posture: Posture) -> float:
    """Angle of the rest posture as read: the median of the still postures on the hanging side
    (sitting: flexed beyond ``REST_SIDE``; standing: less), else the median of the first 0.5 s."""
    holds = rest_holds(time, phi, dphi)
    if posture.thigh_angle == 0.0:
        side = [a for a in holds if a > REST_SIDE]
    else:
        side = [a for a in holds if a < REST_SIDE]
    if side:
        return float(np.median(side))
    return float(np.median(phi[time < time[0] + 0.5]))


def hanging_angle(posture: Posture) -> float:
    """Flexion at which the shank hangs vertically (zero gravity torque): pi/2 - theta_thigh."""
    return 0.5 * math.pi - posture.thigh_angle


def prepare(
    rec: UciRecording,
    knee: KneeParams,
    posture: Posture,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
    angle_offset: float | None = None,
    support_margin: float = UCI_SUPPORT_MARGIN,
) -> Prepared:
    """Kinematics, inverse dynamics, support and half masks, both envelopes.

    The elastic term's rest ``phi_r`` is the hanging shank of the posture ([FES]'s pi/2 seated,
    0 standing). ``angle_offset`` (rad) is added to the goniometer angle; None calibrates it
    so that the rest posture is the hanging shank (module docstring). Where the rest is then
    far from hanging (more than ``SUPPORT_TOLERANCE``), the foot is taken as supported beyond
    the rest angle less
    ``support_margin`` and those samples are left out.
    """
    t = rec.time
    fc, order = settings.orthosis_cutoff, settings.filter_order
    raw, dphi, ddphi = ident.filtered_kinematics(knee_angle(rec), rec.fs, fc, order)
    if float(np.ptp(raw)) < MIN_RANGE:
        raise ValueError(
            f"the knee angle spans only {math.degrees(float(np.ptp(raw))):.2f} deg: no movement"
        )
    rest = rest_angle(t, raw, dphi, posture)
    offset = hanging_angle(posture) - rest if angle_offset is None else float(angle_offset)
    phi = raw + offset
    knee = replace(knee, phi_r=hanging_angle(posture))
    tau_id = inverse_dynamics(phi, dphi, ddphi, knee, posture)
    if abs(rest + offset - hanging_angle(posture)) > SUPPORT_TOLERANCE:
        supported = (
            (phi > rest + offset - support_margin)
            if posture.thigh_angle == 0.0
            else (phi < rest + offset + support_margin)
        )
    else:
        supported = np.zeros(len(t), dtype=bool)
    edge = settings.filter_edge / fc
    valid = (t >= t[0] + edge) & (t <= t[-1] - edge) & ~supported
    return Prepared(
        rec,
        posture,
        knee,
        t,
        phi,
        dphi,
        tau_id,
        supported,
        valid,
        t < 0.5 * (t[0] + t[-1]),
        envelope_offline(rec.emg, DEFAULT_EMG_FILTER),
        EmgPipeline(rec.emg.shape[1], params=DEFAULT_EMG_FILTER).envelope(rec.emg),
        rest,
        offset,
    )


def levels(env: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rest, mvc) per channel: envelope minimum and maximum over ``mask``."""
    rest, mvc = env[mask].min(axis=0), env[mask].max(axis=0)
    flat = [UCI_CHANNELS[k] for k in np.nonzero(~(mvc > rest))[0]]
    if flat:
        raise ValueError(f"EMG channel(s) {', '.join(flat)} constant (silent) over the fit half")
    return rest, mvc


def offline_activation(
    prep: Prepared, rest: np.ndarray, mvc: np.ndarray, start: HillMuscleParams, delay: float = 0.0
) -> np.ndarray:
    """Eq. (5) activation (N, 8) of the zero-lag normalised EMG, optionally delayed by ``delay``
    s (the activation at t uses the EMG of t - delay)."""
    c = np.clip((prep.env_offline - rest) / (mvc - rest), 0.0, 1.0)[:, list(UCI_CHANNEL_MAP)]
    k = int(round(delay * prep.rec.fs))
    if k > 0:
        c = np.vstack([np.repeat(c[:1], k, axis=0), c[:-k]])
    return ident.activation_series(c, prep.rec.fs, start.tau_act, start.tau_deact)


def causal_activation(
    prep: Prepared, rest: np.ndarray, mvc: np.ndarray, start: HillMuscleParams
) -> np.ndarray:
    """Eq. (5) activation (N, 8) of the causal envelope normalised with (rest, mvc): the
    activation the real-time estimator computes, as a series."""
    c = np.clip((prep.env_causal - rest) / (mvc - rest), 0.0, 1.0)[:, list(UCI_CHANNEL_MAP)]
    return ident.activation_series(c, prep.rec.fs, start.tau_act, start.tau_deact)


def run_estimator(
    prep: Prepared, params: HillMuscleParams, mvc: np.ndarray, rest: np.ndarray
) -> np.ndarray:
    """The real-time ``EmgTorqueEstimator`` (UCI channel map) sample by sample: tau_h (N,)."""
    est = EmgTorqueEstimator(params, prep.posture.geometry, UCI_CHANNEL_MAP, mvc=mvc, rest=rest)
    dt = 1.0 / prep.rec.fs
    out = np.empty(len(prep.phi))
    rows = prep.rec.emg.tolist()
    for i, (p, dp) in enumerate(zip(prep.phi.tolist(), prep.dphi.tolist())):
        out[i] = est.update(dt, rows[i], p, dp)[0]
    return out


def segment(prep: Prepared, mask: np.ndarray, activation: np.ndarray, step: int) -> FitSegment:
    idx = np.nonzero(mask)[0][::step]
    return FitSegment(
        prep.phi[idx], prep.dphi[idx], activation[idx], prep.tau_id[idx], prep.posture.geometry
    )


def _step_lags(prep: Prepared, settings: IdentificationSettings) -> tuple[int, int]:
    step = max(1, int(round(prep.rec.fs / settings.muscle_fit_rate)))
    return step, ident.hac_lags(prep.rec.fs / step, settings.orthosis_cutoff, settings)


def _lead(tau_rt: np.ndarray, tau_id: np.ndarray, train: np.ndarray, fs: float) -> float:
    """T in [0, LEAD_MAX] minimising |tau_id - (tau_rt + T dtau_rt/dt)| on ``train`` (causal
    backward difference)."""
    d = np.diff(tau_rt, prepend=tau_rt[0]) * fs
    denom = float(d[train] @ d[train])
    if denom <= 0.0:
        return 0.0
    return float(np.clip(d[train] @ (tau_id - tau_rt)[train] / denom, 0.0, LEAD_MAX))


def with_lead(tau_rt: np.ndarray, lead: float, fs: float) -> np.ndarray:
    return tau_rt + lead * np.diff(tau_rt, prepend=tau_rt[0]) * fs


def analyse_half(
    prep: Prepared,
    fit_half: str,
    start: HillMuscleParams = AAN_LITERATURE,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
) -> HalfResult:
    """Fit every estimator on ``fit_half`` ("first" or "second"), score both halves."""
    if fit_half not in ("first", "second"):
        raise ValueError(f"fit_half must be 'first' or 'second', got {fit_half!r}")
    in_fit = prep.first if fit_half == "first" else ~prep.first
    train, test = prep.valid & in_fit, prep.valid & ~in_fit
    if np.count_nonzero(train) < 1000 or np.count_nonzero(test) < 1000:
        raise ValueError(
            f"only {np.count_nonzero(train)} / {np.count_nonzero(test)} usable samples in the "
            "two halves (need 1 s each; foot support and filter edges excluded)"
        )
    fs = prep.rec.fs
    step, lags = _step_lags(prep, settings)
    geometry = prep.posture.geometry
    rest, mvc = levels(prep.env_offline, in_fit)
    settle = prep.time >= prep.time[0] + 1.0  # the causal filters' start-up
    c_rest, c_mvc = levels(prep.env_causal, in_fit & settle)
    act = offline_activation(prep, rest, mvc, start)
    fit_seg = [segment(prep, train, act, step)]

    gain, gain_se = fit_single_gain(fit_seg, start)
    literature_scaled = apply_factors(
        start, (gain, gain, 1.0, 1.0, 1.0), f"{start.label} x {gain:.3g}"
    )
    reduced = identify_reduced(fit_seg, start, lags, label=f"reduced step II fit ({fit_half} half)")
    full = ident.identify_muscles(
        fs,
        prep.phi,
        prep.dphi,
        act,
        prep.tau_id,
        train,
        test,
        start,
        geometry,
        settings=settings,
        f_max_bounds=UCI_F_MAX_BOUNDS,
    )
    est: dict[str, np.ndarray] = {
        "rt_literature_gain": run_estimator(prep, literature_scaled, c_mvc, c_rest),
        "rt_reduced": run_estimator(prep, reduced.params, c_mvc, c_rest),
        "offline_reduced": ident.muscle_torque(reduced.params, prep.phi, prep.dphi, act, geometry),
        "rt_full": run_estimator(prep, full.params, c_mvc, c_rest),
        "offline_full": ident.muscle_torque(full.params, prep.phi, prep.dphi, act, geometry),
    }
    lead = _lead(est["rt_reduced"], prep.tau_id, train, fs)
    est["rt_reduced_lead"] = with_lead(est["rt_reduced"], lead, fs)
    sse = []
    for d in EMD_GRID:
        a_d = offline_activation(prep, rest, mvc, start, d)
        pred = ident.muscle_torque(reduced.params, prep.phi, prep.dphi, a_d, geometry)
        sse.append(float(np.sum((pred - prep.tau_id)[train][::step] ** 2)))
    emd = EMD_GRID[int(np.argmin(sse))]
    act_d = offline_activation(prep, rest, mvc, start, emd)
    reduced_d = fit_reduced(
        [segment(prep, train, act_d, step)],
        start,
        lags,
        reduced.values,
        "reduced + delay",
        {n: reduced.value(n) for n in reduced.fixed},
    )
    est["offline_reduced_emd"] = ident.muscle_torque(
        reduced_d.params, prep.phi, prep.dphi, act_d, geometry
    )
    h_mvc = c_rest + HEADROOM * (c_mvc - c_rest)
    causal_fit = identify_reduced(
        [segment(prep, train, causal_activation(prep, c_rest, h_mvc, start), step)],
        start,
        lags,
        label=f"reduced, causal fit + headroom ({fit_half} half)",
    )
    est["rt_causal_headroom"] = run_estimator(prep, causal_fit.params, h_mvc, c_rest)
    unscaled = ident.muscle_torque(start, prep.phi, prep.dphi, act, geometry)
    scores = {
        k: (Score.of(prep.tau_id[train], v[train]), Score.of(prep.tau_id[test], v[test]))
        for k, v in est.items()
    }
    c_off = np.clip((prep.env_offline - rest) / (mvc - rest), 0.0, 1.0)
    return HalfResult(
        fit_half,
        train,
        test,
        est,
        scores,
        reduced,
        full,
        (gain, gain_se),
        ident.rms_error(prep.tau_id[test], unscaled[test]),
        lead,
        emd,
        c_off,
        causal_fit,
    )


def leave_one_recording_out(
    preps: Sequence[Prepared],
    start: HillMuscleParams = AAN_LITERATURE,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
) -> dict[str, dict[str, Score]]:
    """For each recording: the reduced set fitted on all the others (each normalised to its own
    valid samples), scored on it (real-time and offline). Keys: recording stems."""
    data = []
    for prep in preps:
        rest, mvc = levels(prep.env_offline, prep.valid)
        settle = prep.time >= prep.time[0] + 1.0
        c_rest, c_mvc = levels(prep.env_causal, prep.valid & settle)
        data.append((prep, offline_activation(prep, rest, mvc, start), c_rest, c_mvc))
    out = {}
    for k, (prep, act, c_rest, c_mvc) in enumerate(data):
        others = [
            segment(p, p.valid, a, _step_lags(p, settings)[0])
            for j, (p, a, _, _) in enumerate(data)
            if j != k
        ]
        fit = identify_reduced(others, start, _step_lags(prep, settings)[1], label="leave-one-out")
        v = prep.valid
        rt = run_estimator(prep, fit.params, c_mvc, c_rest)
        off = ident.muscle_torque(fit.params, prep.phi, prep.dphi, act, prep.posture.geometry)
        out[prep.rec.path.name] = {
            "rt_reduced": Score.of(prep.tau_id[v], rt[v]),
            "offline_reduced": Score.of(prep.tau_id[v], off[v]),
        }
    return out
