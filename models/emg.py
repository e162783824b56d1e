"""EMG processing of [AAN] section III (docs/physics.md §4): high-pass, rectify, low-pass, / MVC.

Raw EMG -> 4th-order Butterworth high-pass at 30 Hz (movement artefact) -> full-wave
rectification -> Butterworth low-pass at 2 Hz (order chosen 2, ``EmgFilterParams``) -> (env -
rest) / (mvc - rest), clipped to [0, 1] = c(t). ``rest`` defaults to 0, which is [AAN]'s plain
division by the MVC level; a measured resting level removes the sensor-noise floor (chosen,
common practice).

``EmgPipeline`` is causal and streaming (the real-time estimator): filter states are kept
between calls, one sample or a block per call, vectorised over channels. The single-sample path
runs the same transposed direct-form II biquad recursion as ``scipy.signal.sosfilt`` in plain
Python floats (a 1 kHz loop calls it every ms), the block path calls ``sosfilt`` with the same
state, so both can be mixed. ``envelope_offline`` is the zero-lag (``sosfiltfilt``) variant for
identification. Non-finite raw samples are replaced by 0 before filtering (they would poison
the filter state forever) and counted in ``invalid_samples``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import signal

from kneecosim.models.parameters import DEFAULT_EMG_FILTER, EmgFilterParams


def design_filters(params: EmgFilterParams = DEFAULT_EMG_FILTER) -> tuple[np.ndarray, np.ndarray]:
    """(sos_highpass, sos_lowpass), Butterworth, digital at params.fs."""
    hp = signal.butter(
        params.highpass_order, params.highpass_hz, "highpass", fs=params.fs, output="sos"
    )
    lp = signal.butter(
        params.lowpass_order, params.lowpass_hz, "lowpass", fs=params.fs, output="sos"
    )
    return hp, lp


def _as_levels(
    value: float | Sequence[float] | np.ndarray | None, n: int, default: float
) -> np.ndarray:
    if value is None:
        return np.full(n, default)
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    return arr


def envelope_level(rms: float) -> float:
    """Mean rectified envelope of Gaussian noise of this rms: sqrt(2/pi) rms. The default
    normalisation levels (MVC, rest) for EMG of known rms, without a calibration recording."""
    return math.sqrt(2.0 / math.pi) * rms


def normalise(envelope: np.ndarray, rest: np.ndarray, mvc: np.ndarray) -> np.ndarray:
    """c = (env - rest) / (mvc - rest), clipped to [0, 1]."""
    return np.clip((envelope - rest) / (mvc - rest), 0.0, 1.0)


def envelope_offline(
    raw: np.ndarray,
    params: EmgFilterParams = DEFAULT_EMG_FILTER,
    mvc: float | Sequence[float] | None = None,
    rest: float | Sequence[float] | None = None,
) -> np.ndarray:
    """Zero-lag envelope (sosfiltfilt) of raw (N, channels) or (N,); normalised if mvc given."""
    hp, lp = design_filters(params)
    x = np.nan_to_num(np.asarray(raw, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    env = signal.sosfiltfilt(lp, np.abs(signal.sosfiltfilt(hp, x, axis=0)), axis=0)
    if mvc is None:
        return env
    n = 1 if env.ndim == 1 else env.shape[1]
    out = normalise(env.reshape(len(env), n), _as_levels(rest, n, 0.0), _as_levels(mvc, n, 1.0))
    return out.reshape(env.shape)


def calibrate_levels(
    rest_raw: np.ndarray,
    mvc_raw: np.ndarray,
    params: EmgFilterParams = DEFAULT_EMG_FILTER,
    settle: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(rest, mvc) per channel: mean causal-pipeline envelope of a rest and an MVC recording.

    The causal pipeline is used (it is the one these levels normalise); the first ``settle``
    seconds (filter start-up) are discarded.
    """
    levels = []
    for raw in (rest_raw, mvc_raw):
        raw = np.atleast_2d(np.asarray(raw, dtype=float).T).T
        pipe = EmgPipeline(raw.shape[1], params=params)
        env = pipe.envelope(raw)
        levels.append(env[int(settle * params.fs) :].mean(axis=0))
    return levels[0], levels[1]


def _biquads(v: float, sections: list, states: list, ch: int) -> float:
    """One sample through cascaded second-order sections (transposed direct form II, the
    recursion of scipy's sosfilt), updating channel ``ch``'s state in place."""
    for (b0, b1, b2, a1, a2), zs in zip(sections, states, strict=True):
        z = zs[ch]
        y = b0 * v + z[0]
        z[0] = b1 * v - a1 * y + z[1]
        z[1] = b2 * v - a2 * y
        v = y
    return v


class EmgPipeline:
    """Causal streaming EMG -> c(t) for ``n_channels`` channels (docs/physics.md §4, [AAN] III)."""

    def __init__(
        self,
        n_channels: int,
        mvc: float | Sequence[float] | None = None,
        rest: float | Sequence[float] | None = None,
        params: EmgFilterParams = DEFAULT_EMG_FILTER,
    ) -> None:
        self.n_channels = int(n_channels)
        self.params = params
        self.sos_hp, self.sos_lp = design_filters(params)
        self.mvc = _as_levels(mvc, self.n_channels, 1.0)
        self.rest = _as_levels(rest, self.n_channels, 0.0)
        if np.any(self.mvc <= self.rest):
            raise ValueError("mvc must exceed rest on every channel")
        # Plain-float section coefficients (b0, b1, b2, a1, a2) for the 1-sample recursion.
        self._hp = [tuple(float(v) for v in (s[0], s[1], s[2], s[4], s[5])) for s in self.sos_hp]
        self._lp = [tuple(float(v) for v in (s[0], s[1], s[2], s[4], s[5])) for s in self.sos_lp]
        self._inv_span = [1.0 / float(m - r) for m, r in zip(self.mvc, self.rest, strict=True)]
        self._rest = [float(r) for r in self.rest]
        self.reset()

    # ---------------------------------------------------------------- state
    def reset(self) -> None:
        """Zero filter states (the signal is assumed to start from 0)."""
        n = self.n_channels
        # state[section][channel] = [z0, z1] (sosfilt's zi layout, transposed per channel)
        self._z_hp = [[[0.0, 0.0] for _ in range(n)] for _ in self._hp]
        self._z_lp = [[[0.0, 0.0] for _ in range(n)] for _ in self._lp]
        self.invalid_samples = 0

    def get_state(self) -> dict[str, Any]:
        """Copy of the filter states (sosfilt zi layout: (sections, 2, channels))."""
        return {
            "zi_hp": self._zi_array(self._z_hp),
            "zi_lp": self._zi_array(self._z_lp),
            "invalid_samples": self.invalid_samples,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self._z_hp = self._zi_lists(state["zi_hp"])
        self._z_lp = self._zi_lists(state["zi_lp"])
        self.invalid_samples = int(state["invalid_samples"])

    @staticmethod
    def _zi_array(z: list[list[list[float]]]) -> np.ndarray:
        return np.transpose(np.array(z, dtype=float), (0, 2, 1)).copy()

    @staticmethod
    def _zi_lists(zi: np.ndarray) -> list[list[list[float]]]:
        return np.transpose(np.asarray(zi, dtype=float), (0, 2, 1)).tolist()

    # ---------------------------------------------------------------- processing
    def envelope_sample(self, x: Sequence[float]) -> list[float]:
        """One raw sample per channel -> un-normalised envelope per channel (plain floats)."""
        out = []
        for ch in range(self.n_channels):
            v = float(x[ch])
            if not math.isfinite(v):
                self.invalid_samples += 1
                v = 0.0
            v = abs(_biquads(v, self._hp, self._z_hp, ch))  # high-pass, full-wave rectification
            out.append(_biquads(v, self._lp, self._z_lp, ch))  # low-pass: the envelope
        return out

    def process_sample(self, x: Sequence[float]) -> list[float]:
        """One raw sample per channel -> c per channel in [0, 1] (list of floats)."""
        env = self.envelope_sample(x)
        out = []
        for ch, e in enumerate(env):
            c = (e - self._rest[ch]) * self._inv_span[ch]
            out.append(0.0 if c < 0.0 else (1.0 if c > 1.0 else c))
        return out

    def envelope(self, raw: np.ndarray) -> np.ndarray:
        """Block (N, channels) -> envelope (N, channels), continuing the stored state."""
        x = np.asarray(raw, dtype=float).reshape(-1, self.n_channels)
        bad = ~np.isfinite(x)
        if bad.any():
            self.invalid_samples += int(bad.sum())
            x = np.where(bad, 0.0, x)
        y, zi_hp = signal.sosfilt(self.sos_hp, x, axis=0, zi=self._zi_array(self._z_hp))
        env, zi_lp = signal.sosfilt(self.sos_lp, np.abs(y), axis=0, zi=self._zi_array(self._z_lp))
        self._z_hp = self._zi_lists(zi_hp)
        self._z_lp = self._zi_lists(zi_lp)
        return env

    def process(self, raw: np.ndarray | Sequence[float]) -> np.ndarray:
        """c for one sample (shape (channels,)) or a block (N, channels), continuing the state."""
        arr = np.asarray(raw, dtype=float)
        if arr.ndim <= 1 and arr.size == self.n_channels:
            return np.array(self.process_sample(arr.reshape(-1).tolist()))
        return normalise(self.envelope(arr), self.rest, self.mvc)
