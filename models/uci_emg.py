"""UCI "EMG dataset in Lower Limb" recordings (Sanchez and Sotelo, CC BY 4.0), docs/physics.md §4b.

File format (e.g. ``5Nsen.txt``, normal subject 5, seated knee flexion-extension)::

    File Name: 5Nsen.log
    Channel 1: 'RF', 13480 values, engineering units: mV, no filters.
    ...
    Channel 5: 'FX', 674 values, engineering units: deg, no filters, extrapolated from 50 to
    1000 samples per second.
    <blank line>
    0.0007<TAB>-0.0015<TAB>-0.0008<TAB>0.003<TAB>64.1
    ...

A header, a blank line, then 5 tab-separated columns at 1000 Hz: raw EMG (mV) of RF, BF, VM,
ST and the goniometer knee angle in degrees (our flexion, docs/physics.md §4b), sampled at
50 Hz and brought to 1000 Hz ("extrapolated", says the header). docs/physics.md §4b calls it held;
in 5Nsen it is in fact already interpolated (it changes by 0.1-0.2 deg almost every
millisecond while moving, 0.1 deg resolution). ``knee_angle`` handles both: a held angle
(constant 20-sample blocks) is replaced by linear interpolation between the block starts,
an interpolated one is used as stored.

``analyse_emg_torque`` compares the real-time EMG torque estimator with the inverse-dynamics
torque of the measured angle and fits [AAN] step II on one half of the record (see its
docstring for every rule used).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneecosim.models import identification as ident
from kneecosim.models.emg import EmgPipeline, envelope_offline
from kneecosim.models.emg_estimator import UCI_CHANNEL_MAP, EmgTorqueEstimator
from kneecosim.models.geometry import SEATED, KneeMuscleGeometry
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

UCI_CHANNELS = ("RF", "BF", "VM", "ST")
UCI_RATE = 1000.0  # Hz
UCI_CREDIT = (
    "UCI 'EMG dataset in Lower Limb', O. Sanchez and J. Sotelo, CC BY 4.0 (archive.ics.uci.edu)"
)
_CHANNEL_LINE = re.compile(r"Channel\s+(\d+)\s*:\s*'([^']*)'", re.IGNORECASE)
_HOLD = re.compile(r"from\s+(\d+(?:\.\d+)?)\s+to\s+(\d+(?:\.\d+)?)\s+samples", re.IGNORECASE)


class UciFormatError(ValueError):
    """A file that is not in the UCI lower-limb format (one line for the user)."""


@dataclass(frozen=True)
class UciRecording:
    """One recording: raw EMG (N, 4) in mV, goniometer angle (N,) in deg as stored (held)."""

    path: Path
    channels: tuple[str, ...]
    emg: np.ndarray
    angle_deg: np.ndarray
    fs: float = UCI_RATE
    angle_rate: float = 50.0  # Hz, the goniometer's own rate

    @property
    def time(self) -> np.ndarray:
        return np.arange(len(self.angle_deg)) / self.fs

    @property
    def duration(self) -> float:
        return len(self.angle_deg) / self.fs


def read_uci(path: str | Path) -> UciRecording:
    """Read a UCI lower-limb EMG file; ``UciFormatError`` (one line) on a malformed file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise UciFormatError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise UciFormatError(f"{path}: not a text file") from None
    except OSError as exc:
        raise UciFormatError(f"{path}: cannot read: {exc.strerror or exc}") from None
    lines = text.splitlines()
    try:
        blank = next(i for i, line in enumerate(lines) if not line.strip())
    except StopIteration:
        raise UciFormatError(
            f"{path}: no blank line after a header: not a UCI lower-limb EMG file"
        ) from None
    header = lines[:blank]
    names = {int(m.group(1)): m.group(2).strip() for m in map(_CHANNEL_LINE.search, header) if m}
    if names and sorted(names) != [1, 2, 3, 4, 5]:
        raise UciFormatError(f"{path}: the header names channels {sorted(names)}, expected 1-5")
    channels = tuple(names[k] for k in range(1, 5)) if names else UCI_CHANNELS
    angle_rate, fs = 50.0, UCI_RATE
    for line in header:
        hold = _HOLD.search(line)
        if hold:
            angle_rate, fs = float(hold.group(1)), float(hold.group(2))
    rows = []
    for number, line in enumerate(lines[blank + 1 :], start=blank + 2):
        if not line.strip():
            continue
        parts = line.replace(",", ".").split()
        if len(parts) != 5:
            raise UciFormatError(
                f"{path}:{number}: expected 5 tab-separated columns "
                f"(RF, BF, VM, ST, angle), got {len(parts)}"
            )
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise UciFormatError(
                f"{path}:{number}: non-numeric value in {line.strip()!r}"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise UciFormatError(f"{path}:{number}: non-finite value in {line.strip()!r}")
        rows.append(values)
    if len(rows) < 2 * fs:
        raise UciFormatError(f"{path}: only {len(rows)} samples (< 2 s at {fs:g} Hz)")
    data = np.array(rows)
    return UciRecording(path, channels, data[:, :4], data[:, 4], fs, angle_rate)


def angle_is_held(rec: UciRecording) -> bool:
    """True when the angle is constant over every block of fs / angle_rate samples."""
    block = max(1, int(round(rec.fs / rec.angle_rate)))
    n = block * (len(rec.angle_deg) // block)
    blocks = rec.angle_deg[:n].reshape(-1, block)
    return bool(np.all(blocks == blocks[:, :1]))


def knee_angle(rec: UciRecording) -> np.ndarray:
    """Flexion angle (rad) at every sample. A held angle (``angle_is_held``) is resampled from
    the first sample of each block, linearly interpolated (no staircase, no half-block
    delay); an already interpolated angle is only converted to rad."""
    if not angle_is_held(rec):
        return np.radians(rec.angle_deg)
    block = max(1, int(round(rec.fs / rec.angle_rate)))
    idx = np.arange(0, len(rec.angle_deg), block)
    t = rec.time
    return np.radians(np.interp(t, t[idx], rec.angle_deg[idx]))


@dataclass(frozen=True)
class EmgTorqueAnalysis:
    """Everything ``analyse_emg_torque`` computed (arrays at the recording's rate)."""

    time: np.ndarray
    phi: np.ndarray  # filtered flexion angle, rad
    tau_id: np.ndarray  # inverse-dynamics torque (reference), N m
    tau_estimator: np.ndarray  # real-time estimator, start parameters, N m
    tau_estimator_fitted: np.ndarray  # real-time estimator, fitted parameters
    tau_fit: np.ndarray  # offline (zero-lag) model with the fitted parameters
    c: np.ndarray  # offline normalised EMG per channel (N, 4)
    supported: np.ndarray  # bool: foot supported, excluded
    train: np.ndarray
    test: np.ndarray
    knee: KneeParams
    fit: ident.MuscleFitResult
    metrics: dict[str, float]
    mvc: np.ndarray
    rest: np.ndarray
    rest_angle: float  # lowest seated rest angle (``support_angle``), rad


def support_angle(
    time: np.ndarray,
    phi: np.ndarray,
    dphi: np.ndarray,
    still_speed: float = math.radians(5.0),
    min_duration: float = 0.5,
    min_flexion: float = math.radians(30.0),
) -> float:
    """Lowest angle of the seated rest postures: still (|phi'| < ``still_speed``) for at least
    ``min_duration`` s while flexed beyond ``min_flexion`` (all chosen: the 5Nsen rests last
    0.7-2 s at 55-64 deg). Falls back to the median angle of the first 0.5 s."""
    ranges = ident.find_static_holds(time, dphi, still_speed, min_duration, 0.0)
    rests = [
        float(np.median(phi[i0:i1])) for i0, i1 in ranges if np.median(phi[i0:i1]) > min_flexion
    ]
    if rests:
        return min(rests)
    return float(np.median(phi[time < time[0] + 0.5]))


def run_estimator(
    rec: UciRecording,
    phi: np.ndarray,
    dphi: np.ndarray,
    params: HillMuscleParams,
    mvc: np.ndarray,
    rest: np.ndarray,
    geometry: KneeMuscleGeometry = SEATED,
) -> np.ndarray:
    """The real-time ``EmgTorqueEstimator`` (UCI channel map) sample by sample: tau_h (N,)."""
    est = EmgTorqueEstimator(params, geometry, UCI_CHANNEL_MAP, mvc=mvc, rest=rest)
    dt = 1.0 / rec.fs
    out = np.empty(len(phi))
    rows = rec.emg.tolist()
    for i, (p, dp) in enumerate(zip(phi.tolist(), dphi.tolist())):
        out[i] = est.update(dt, rows[i], p, dp)[0]
    return out


def analyse_emg_torque(
    rec: UciRecording,
    knee: KneeParams,
    fit_half: str = "first",
    start: HillMuscleParams = AAN_LITERATURE,
    geometry: KneeMuscleGeometry = SEATED,
    settings: IdentificationSettings = DEFAULT_IDENTIFICATION,
    support_margin: float = UCI_SUPPORT_MARGIN,
    f_max_bounds: tuple[float, float] = UCI_F_MAX_BOUNDS,
) -> EmgTorqueAnalysis:
    """EMG-driven torque vs inverse dynamics on a UCI recording, and [AAN] step II on one half.

    Rules (docs/physics.md §4b, 6; values in ``parameters.py``):
    - Angle: ``knee_angle``, then the zero-lag 3 Hz Butterworth and its derivatives.
    - Reference torque: inverse dynamics of docs/physics.md §1 with ``knee`` (no orthosis),
      tau_id = tau_g cos(phi) - K (phi - phi_r) - J phi'' - B phi'.
    - Foot support: the seated rests (the knee still and flexed, quiet EMG) need ~5 N m of
      gravity torque that no muscle gives, so the foot is on the floor there and tau_id is not
      the muscle torque. Samples flexed beyond ``support_margin`` short of the lowest rest
      angle (``support_angle``) are marked supported and left out of fit and metrics.
    - EMG normalisation (no MVC trial): per channel, MVC level = maximum and rest level =
      minimum of the envelope over the recording (the causal pipeline's envelope for the
      real-time estimator, the zero-lag one for the offline fit).
    - Channel map: ``UCI_CHANNEL_MAP`` (vasti read VM, SM reads ST, BL/BS read BF).
    - Step II (``identification.identify_muscles``) from ``start`` on the ``fit_half`` ("first"
      or "second") of the record, F_max bounds ``f_max_bounds`` (F_max absorbs the unknown
      MVC fraction); R^2 and correlation on the other half.
    """
    if fit_half not in ("first", "second"):
        raise ValueError(f"fit_half must be 'first' or 'second', got {fit_half!r}")
    fs = rec.fs
    t = rec.time
    fc, order = settings.orthosis_cutoff, settings.filter_order
    phi, dphi, ddphi = ident.filtered_kinematics(knee_angle(rec), fs, fc, order)
    tau_id = ident.inverse_dynamics_torque(
        phi, dphi, ddphi, knee.J, knee.B, knee.K, knee.tau_g, knee.phi_r
    )
    rest_angle = support_angle(t, phi, dphi)
    supported = phi > rest_angle - support_margin
    edge = settings.filter_edge / fc
    inside = (t >= t[0] + edge) & (t <= t[-1] - edge) & ~supported
    first = t < 0.5 * (t[0] + t[-1])
    train = inside & (first if fit_half == "first" else ~first)
    test = inside & ~(first if fit_half == "first" else ~first)

    env = envelope_offline(rec.emg, DEFAULT_EMG_FILTER)
    rest, mvc = env.min(axis=0), env.max(axis=0)
    c_channels = (env - rest) / (mvc - rest)
    c = c_channels[:, list(UCI_CHANNEL_MAP)]
    activation = ident.activation_series(c, fs, start.tau_act, start.tau_deact)
    fit = ident.identify_muscles(
        fs,
        phi,
        dphi,
        activation,
        tau_id,
        train,
        test,
        start,
        geometry,
        settings=settings,
        f_max_bounds=f_max_bounds,
    )
    tau_fit = ident.muscle_torque(fit.params, phi, dphi, activation, geometry)

    causal = EmgPipeline(len(UCI_CHANNELS), params=DEFAULT_EMG_FILTER).envelope(rec.emg)
    settle = t >= 1.0  # the causal filters' start-up
    c_rest, c_mvc = causal[settle].min(axis=0), causal[settle].max(axis=0)
    tau_est = run_estimator(rec, phi, dphi, start, c_mvc, c_rest, geometry)
    tau_est_fit = run_estimator(rec, phi, dphi, fit.params, c_mvc, c_rest, geometry)

    metrics = {}
    for name, model in (
        ("estimator_start", tau_est),
        ("estimator_fitted", tau_est_fit),
        ("offline_fitted", tau_fit),
    ):
        for part, mask in (("train", train), ("test", test)):
            metrics[f"{name}_r2_{part}"] = ident.r_squared(tau_id[mask], model[mask])
            metrics[f"{name}_corr_{part}"] = ident.correlation(tau_id[mask], model[mask])
            metrics[f"{name}_rmse_{part}"] = float(
                np.sqrt(np.mean((tau_id[mask] - model[mask]) ** 2))
            )
    metrics["reference_mean_test"] = float(np.mean(tau_id[test]))
    metrics["reference_std_test"] = float(np.std(tau_id[test]))
    return EmgTorqueAnalysis(
        t,
        phi,
        tau_id,
        tau_est,
        tau_est_fit,
        tau_fit,
        c_channels,
        supported,
        train,
        test,
        knee,
        fit,
        metrics,
        mvc,
        rest,
        rest_angle,
    )
