"""A simulated orthosis wearer: intention -> excitation -> activation -> true torque + raw EMG.

Used in place of [AAN]'s healthy subject (section IV) to close the loop in simulation.

- Intention schedule: windows (``passive``, ``contribute``, ``resist``); outside every window
  the wearer is passive. ``contribute`` produces a share of the torque needed to follow the
  desired trajectory, tau_need = tau_g cos(phi_d) - K (phi_d - phi_r) - J phi_d'' - B phi_d'
  (inverse dynamics of docs/physics.md §1), either a given ``share`` or the share that makes the
  window's peak equal ``peak_torque``. ``resist`` produces a constant extension-positive
  ``torque``. Each window ramps linearly in and out over ``ramp`` s (chosen: 0.25 s, a
  voluntary effort is not a step).
- Excitation (chosen: agonist-only static solution): at the current (phi, phi') the wearer's
  own Hill model gives each muscle's torque per unit activation (F_max f_l f_v r,
  ``hill.torque_terms``). A desired active torque T > 0 drives all quadriceps (T < 0 all
  hamstrings) at one common activation a = T / sum(agonist unit torques), clipped to [0, 1];
  the excitation is the one whose steady state of eq. (5) is a
  (``hill.excitation_for_activation``). Antagonists get 0.
- Activation: eq. (5), exact step (``hill.activation_step``); true torque: [AAN] eqs. (2), (4)
  with the wearer's own ``HillMuscleParams`` (default ``AAN_LITERATURE``; the estimator may use
  another set, e.g. ``AAN_IDENTIFIED``), including the passive damping f_d.
- Raw EMG per sensor channel (mV): ``emg_rms * u_ch * n(t) + noise * w(t)``, u_ch the
  electrode's weighted excitation, n(t) unit-rms Gaussian noise band-limited to 20-450 Hz
  (4th-order Butterworth band-pass at 1 kHz), w(t) white sensor noise, the amplitude scaled by
  an electrode gain that drifts linearly, ``1 + gain_drift_per_min t / 60``. Seeded and
  deterministic; noise is generated in blocks whose filter state and position are part of
  ``get_state``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from kneecosim.models import hill
from kneecosim.models.geometry import MUSCLE_NAMES, SEATED, KneeMuscleGeometry
from kneecosim.models.knee import equilibrium_torque
from kneecosim.models.parameters import (
    AAN_LITERATURE,
    AAN_SUBJECT,
    EMG_BAND_HZ,
    EMG_MVC_RMS_MV,
    EMG_SENSOR_NOISE_MV,
    HillMuscleParams,
    KneeParams,
)

Trajectory = Callable[[float], tuple[float, float, float]]  # t -> (phi_d, dphi_d, ddphi_d)
_BLOCK = 1024


@dataclass(frozen=True)
class IntentionWindow:
    """One window of the wearer's intention schedule (times in s, torques N m ext.-positive)."""

    kind: str  # "passive" | "contribute" | "resist"
    t_start: float
    t_end: float
    share: float | None = None
    peak_torque: float | None = None
    torque: float = 0.0
    ramp: float = 0.25

    def weight(self, t: float) -> float:
        """Ramp-in/out factor in [0, 1]; 0 outside the window."""
        if t < self.t_start or t > self.t_end:
            return 0.0
        if self.ramp <= 0.0:
            return 1.0
        return min(1.0, (t - self.t_start) / self.ramp, (self.t_end - t) / self.ramp)


def passive(t_start: float, t_end: float) -> IntentionWindow:
    return IntentionWindow("passive", t_start, t_end)


def contribute(
    t_start: float,
    t_end: float,
    share: float | None = None,
    peak_torque: float | None = None,
    ramp: float = 0.25,
) -> IntentionWindow:
    if (share is None) == (peak_torque is None):
        raise ValueError("give exactly one of share, peak_torque")
    return IntentionWindow("contribute", t_start, t_end, share, peak_torque, ramp=ramp)


def resist(t_start: float, t_end: float, torque: float, ramp: float = 0.25) -> IntentionWindow:
    return IntentionWindow("resist", t_start, t_end, torque=torque, ramp=ramp)


@dataclass(frozen=True)
class EmgChannel:
    """An electrode: name and the weight of each muscle's excitation in its signal (8 entries)."""

    name: str
    weights: tuple[float, ...]


def _channel(name: str, muscles: Sequence[str]) -> EmgChannel:
    w = [1.0 / len(muscles) if m in muscles else 0.0 for m in MUSCLE_NAMES]
    return EmgChannel(name, tuple(w))


# [AAN] III.B: four Delsys sensors (docs/physics.md §4).
AAN_EMG_CHANNELS = (
    _channel("RF", ["RF"]),
    _channel("VL", ["VL"]),
    _channel("SM/ST", ["SM", "ST"]),
    _channel("BL/BS", ["BL", "BS"]),
)
# UCI lower-limb dataset channel set (docs/physics.md §4b): RF, BF, VM, ST.
UCI_EMG_CHANNELS = (
    _channel("RF", ["RF"]),
    _channel("BF", ["BL", "BS"]),
    _channel("VM", ["VM"]),
    _channel("ST", ["ST"]),
)


def needed_torque(knee: KneeParams, phi_d: float, dphi_d: float, ddphi_d: float) -> float:
    """Extension torque that makes the plant of docs/physics.md §1 follow phi_d exactly."""
    return equilibrium_torque(knee, phi_d) - knee.J * ddphi_d - knee.B * dphi_d


class SimulatedWearer:
    """Stateful wearer; ``step`` once per sample (see the module docstring)."""

    def __init__(
        self,
        schedule: Sequence[IntentionWindow],
        trajectory: Trajectory,
        knee: KneeParams = AAN_SUBJECT,
        params: HillMuscleParams = AAN_LITERATURE,
        geometry: KneeMuscleGeometry = SEATED,
        channels: Sequence[EmgChannel] = AAN_EMG_CHANNELS,
        emg_rms_mv: float = EMG_MVC_RMS_MV,
        sensor_noise_mv: float = EMG_SENSOR_NOISE_MV,
        band_hz: tuple[float, float] = EMG_BAND_HZ,
        fs: float = 1000.0,
        seed: int = 0,
        gain_drift_per_min: float = 0.0,
    ) -> None:
        self.trajectory = trajectory
        self.gain_drift_per_min = float(gain_drift_per_min)
        self.knee = knee
        self.params = params
        self.geometry = geometry
        self.channels = tuple(channels)
        self.fs = float(fs)
        self.seed = int(seed)
        self.emg_rms_mv = float(emg_rms_mv)
        self.sensor_noise_mv = float(sensor_noise_mv)
        w = np.array([c.weights for c in self.channels], dtype=float)
        self._weights = w / w.sum(axis=1, keepdims=True)
        self._sos = signal.butter(2, band_hz, "bandpass", fs=self.fs, output="sos")
        impulse = signal.sosfilt(self._sos, np.r_[1.0, np.zeros(8191)])
        self._carrier_gain = 1.0 / float(np.sqrt(np.sum(impulse**2)))
        self._rows = [
            [(j, float(wj)) for j, wj in enumerate(row) if wj != 0.0] for row in self._weights
        ]
        self._hill = hill.ScalarHill(params, geometry)
        self.schedule = tuple(self._resolve(win) for win in schedule)
        self.reset()

    def _resolve(self, win: IntentionWindow) -> IntentionWindow:
        """Turn a contribute window's peak_torque into the equivalent share."""
        if win.kind != "contribute" or win.peak_torque is None:
            return win
        ts = np.arange(win.t_start, win.t_end, 0.01)
        peak = max(abs(needed_torque(self.knee, *self.trajectory(float(t)))) for t in ts)
        return IntentionWindow(
            "contribute", win.t_start, win.t_end, share=win.peak_torque / peak, ramp=win.ramp
        )

    # ---------------------------------------------------------------- state
    def reset(self) -> None:
        n = len(self.channels)
        self.activation = [0.0] * len(MUSCLE_NAMES)
        self._rng = np.random.default_rng(self.seed)
        self._zi = np.zeros((self._sos.shape[0], 2, n))
        self._carrier = np.zeros((0, n))
        self._white = np.zeros((0, n))
        self._carrier_rows: list[list[float]] = []
        self._white_rows: list[list[float]] = []
        self._pos = 0
        self.excitation_last = [0.0] * len(MUSCLE_NAMES)
        self.intended_last = 0.0

    def get_state(self) -> dict[str, Any]:
        return copy.deepcopy(
            {
                "activation": self.activation,
                "rng": self._rng.bit_generator.state,
                "zi": self._zi,
                "carrier": self._carrier,
                "white": self._white,
                "pos": self._pos,
                "excitation_last": self.excitation_last,
                "intended_last": self.intended_last,
            }
        )

    def set_state(self, state: dict[str, Any]) -> None:
        state = copy.deepcopy(state)
        self.activation = [float(v) for v in state["activation"]]
        self._rng.bit_generator.state = state["rng"]
        self._zi = state["zi"]
        self._carrier = state["carrier"]
        self._white = state["white"]
        self._pos = int(state["pos"])
        self._carrier_rows = self._carrier.tolist()
        self._white_rows = self._white.tolist()
        self.excitation_last = list(state["excitation_last"])
        self.intended_last = float(state["intended_last"])

    # ---------------------------------------------------------------- intention
    def intended_torque(self, t: float) -> float:
        """Desired active extension torque (N m) at time t from the schedule (sum of windows)."""
        total = 0.0
        for win in self.schedule:
            w = win.weight(t)
            if w == 0.0 or win.kind == "passive":
                continue
            if win.kind == "contribute":
                total += w * float(win.share) * needed_torque(self.knee, *self.trajectory(t))
            elif win.kind == "resist":
                total += w * win.torque
            else:
                raise ValueError(f"unknown intention kind {win.kind!r}")
        return total

    def excitation_for_torque(self, torque: float, unit: Sequence[float]) -> list[float]:
        """Agonist-only excitation (8 floats) giving active torque ``torque`` at steady state.

        ``unit`` is each muscle's torque per unit activation at the current state.
        """
        n = len(unit)
        if torque == 0.0 or not math.isfinite(torque):
            return [0.0] * n
        positive = torque > 0.0
        agonist = [(ui > 0.0) if positive else (ui < 0.0) for ui in unit]
        capacity = sum(ui for ui, ag in zip(unit, agonist, strict=True) if ag)
        if capacity == 0.0:
            return [0.0] * n
        a = min(torque / capacity, 1.0)
        beta = self.params.tau_act / self.params.tau_deact
        u = beta * a / (1.0 - (1.0 - beta) * a)  # hill.excitation_for_activation
        return [u if ag else 0.0 for ag in agonist]

    # ---------------------------------------------------------------- EMG noise
    def _next_noise(self) -> tuple[list[float], list[float]]:
        if self._pos >= len(self._carrier_rows):
            n = len(self.channels)
            raw = self._rng.standard_normal((_BLOCK, n))
            self._carrier, self._zi = signal.sosfilt(self._sos, raw, axis=0, zi=self._zi)
            self._carrier *= self._carrier_gain
            self._white = self._rng.standard_normal((_BLOCK, n))
            self._carrier_rows = self._carrier.tolist()
            self._white_rows = self._white.tolist()
            self._pos = 0
        k = self._pos
        self._pos += 1
        return self._carrier_rows[k], self._white_rows[k]

    def record(self, excitation: float, duration: float, seed: int | None = None) -> np.ndarray:
        """Calibration recording (N, channels) at a constant excitation of every muscle.

        Uses its own generator (seed default: wearer seed + 1) and leaves the wearer untouched.
        """
        rng = np.random.default_rng(self.seed + 1 if seed is None else seed)
        n = int(round(duration * self.fs))
        carrier = signal.sosfilt(self._sos, rng.standard_normal((n, len(self.channels))), axis=0)
        white = rng.standard_normal(carrier.shape)
        u_ch = self._weights @ np.full(len(MUSCLE_NAMES), float(excitation))
        return self.emg_rms_mv * u_ch * carrier * self._carrier_gain + self.sensor_noise_mv * white

    # ---------------------------------------------------------------- step
    def step(
        self, t: float, dt: float, phi: float, dphi: float
    ) -> tuple[float, float, list[float]]:
        """(true muscle torque tau_h, its damping part tau_hd, raw EMG per channel in mV) at t,
        then advance the activation by dt with the excitation chosen at t."""
        unit, tau_hd = self._hill.terms(phi, dphi)
        tau_h = sum(a * x for a, x in zip(self.activation, unit, strict=True)) + tau_hd
        self.intended_last = self.intended_torque(t)
        u = self.excitation_for_torque(self.intended_last, unit)
        self.excitation_last = u
        carrier, white = self._next_noise()
        # electrode gain drift (skin impedance changes while worn): a linear rise of the EMG
        # amplitude, the same for every electrode (parameters.EMG_GAIN_DRIFT_PER_MIN)
        amp = self.emg_rms_mv * (1.0 + self.gain_drift_per_min * t / 60.0)
        noise = self.sensor_noise_mv
        emg = [
            amp * sum(w * u[j] for j, w in row) * carrier[ch] + noise * white[ch]
            for ch, row in enumerate(self._rows)
        ]
        self.activation = self._hill.activation_step(self.activation, u, dt)
        return tau_h, tau_hd, emg
