"""EMG processing ([AAN] section III, docs/physics.md §4) and the EMG-driven torque estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from kneecosim.models.emg import EmgPipeline, calibrate_levels, design_filters, envelope_offline
from kneecosim.models.emg_estimator import AAN_CHANNEL_MAP, UCI_CHANNEL_MAP, EmgTorqueEstimator
from kneecosim.models.parameters import AAN_LITERATURE, DEFAULT_EMG_FILTER
from kneecosim.models.wearer import UCI_EMG_CHANNELS, SimulatedWearer, resist

FS = DEFAULT_EMG_FILTER.fs
F_MOD, F_CARRIER, DEPTH = 0.5, 100.0, 0.5


def _am_signal(duration: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(duration * FS)) / FS
    x = (1.0 + DEPTH * np.sin(2 * np.pi * F_MOD * t)) * np.sin(2 * np.pi * F_CARRIER * t)
    return t, x


def _fit_sinusoid(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """y = m + A sin(w t - w lag): returns (m, A, lag in s)."""
    w = 2 * np.pi * F_MOD
    basis = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    m, s, c = np.linalg.lstsq(basis, y, rcond=None)[0]
    return m, math.hypot(s, c), -math.atan2(c, s) / w


def _theory() -> tuple[float, float, float]:
    """Envelope mean, modulation gain and lag from the designed filters' responses."""
    hp, lp = design_filters()
    _, h_hp = signal.sosfreqz(hp, [F_CARRIER], fs=FS)
    _, h_lp = signal.sosfreqz(lp, [F_MOD], fs=FS)
    b, a = signal.sos2tf(hp)
    _, gd = signal.group_delay((b, a), [F_CARRIER], fs=FS)  # samples
    mean = 2 / np.pi * abs(h_hp[0])  # mean of |sin| = 2/pi
    lag = -np.angle(h_lp[0]) / (2 * np.pi * F_MOD) + gd[0] / FS
    return mean, abs(h_lp[0]), lag


def test_causal_envelope_gain_and_lag_match_filter_response() -> None:
    """0.5 Hz AM of a 100 Hz carrier: recovered envelope = (2/pi)(1 + m |H_lp| sin(w(t - lag)))
    with |H_lp|, lag from the 2 Hz low-pass response (plus the high-pass group delay)."""
    t, x = _am_signal(40.0)
    c = EmgPipeline(1).process(x[:, None])[:, 0]
    keep = t >= 10.0
    mean, amp, lag = _fit_sinusoid(t[keep], c[keep])
    mean_th, gain_th, lag_th = _theory()
    assert mean == pytest.approx(mean_th, rel=5e-3)
    assert amp / (mean * DEPTH) == pytest.approx(gain_th, rel=0.02)
    assert lag == pytest.approx(lag_th, abs=0.005)
    assert 0.05 < lag < 0.2  # a real, causal lag


def test_offline_envelope_is_zero_lag() -> None:
    t, x = _am_signal(40.0)
    env = envelope_offline(x)
    keep = (t >= 8.0) & (t <= 32.0)
    mean, amp, lag = _fit_sinusoid(t[keep], env[keep])
    _, gain_th, _ = _theory()
    assert abs(lag) < 0.002
    assert amp / (mean * DEPTH) == pytest.approx(gain_th**2, rel=0.02)  # filtfilt: |H|^2


def test_streaming_sample_block_and_state_are_consistent() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(2000, 3))
    block = EmgPipeline(3, mvc=[1.0, 2.0, 0.5])
    single = EmgPipeline(3, mvc=[1.0, 2.0, 0.5])
    c_block = block.process(x[:1000])
    c_single = np.array([single.process(row) for row in x[:1000]])
    np.testing.assert_allclose(c_single, c_block, rtol=0, atol=1e-13)
    saved = single.get_state()
    tail = single.process(x[1000:])
    single.set_state(saved)
    np.testing.assert_allclose(
        np.array([single.process_sample(r) for r in x[1000:].tolist()]), tail, atol=1e-13
    )
    np.testing.assert_allclose(block.process(x[1000:]), tail, atol=1e-13)
    assert np.all((c_block >= 0.0) & (c_block <= 1.0))


def test_non_finite_samples_do_not_poison_the_filters() -> None:
    pipe = EmgPipeline(2)
    for v in (math.nan, math.inf, -math.inf):
        assert all(math.isfinite(c) for c in pipe.process_sample([v, 0.1]))
    assert pipe.invalid_samples == 3
    out = pipe.process(np.full((100, 2), math.nan))
    assert np.all(np.isfinite(out)) and pipe.invalid_samples == 203


def test_mvc_normalisation_gives_one_at_mvc() -> None:
    wearer = SimulatedWearer([], lambda t: (1.0, 0.0, 0.0))
    rest, mvc = calibrate_levels(wearer.record(0.0, 3.0), wearer.record(1.0, 3.0, seed=7))
    raw = wearer.record(1.0, 6.0, seed=9)
    env = EmgPipeline(4).envelope(raw)
    np.testing.assert_allclose(np.mean((env[2000:] - rest) / (mvc - rest), axis=0), 1.0, atol=0.02)
    c = EmgPipeline(4, mvc=mvc, rest=rest).process(raw)
    assert c.max() == 1.0 and np.mean(c[2000:]) > 0.95  # ripple above MVC is clipped
    c_rest = EmgPipeline(4, mvc=mvc, rest=rest).process(wearer.record(0.0, 6.0, seed=9))
    assert np.mean(c_rest[2000:]) < 0.01


@pytest.mark.parametrize(
    "channels,channel_map", [(None, AAN_CHANNEL_MAP), (UCI_EMG_CHANNELS, UCI_CHANNEL_MAP)]
)
def test_estimator_recovers_wearer_torque_with_same_muscles(channels, channel_map) -> None:
    """Same Hill parameters and geometry as the wearer: a held +/-15 N m effort (isometric at
    60 deg) is recovered from EMG within 7 % (measured 2-5 % low: envelope ripple through the
    concave c -> a map of eq. (5), and rest subtraction of the sensor-noise floor)."""
    phi = math.radians(60.0)
    schedule = [resist(0.0, 4.0, 15.0, ramp=0.2), resist(4.0, 8.0, -15.0, ramp=0.2)]
    kwargs = {"channels": channels} if channels else {}
    wearer = SimulatedWearer(schedule, lambda t: (phi, 0.0, 0.0), params=AAN_LITERATURE, **kwargs)
    rest, mvc = calibrate_levels(wearer.record(0.0, 3.0), wearer.record(1.0, 3.0, seed=5))
    est = EmgTorqueEstimator(AAN_LITERATURE, channel_map=channel_map, mvc=mvc, rest=rest)
    dt = 1e-3
    true, seen = [], []
    for k in range(8000):
        tau, _, emg = wearer.step(k * dt, dt, phi, 0.0)
        tau_h, tau_hd, act = est.update(dt, emg, phi, 0.0)
        true.append(tau)
        seen.append(tau_h)
        assert tau_hd == 0.0 and act.shape == (8,)
    true, seen = np.array(true), np.array(seen)
    for lo, hi, target in ((2.0, 3.5, 15.0), (6.0, 7.5, -15.0)):
        w = slice(int(lo / dt), int(hi / dt))
        assert np.mean(true[w]) == pytest.approx(target, rel=0.01)
        assert np.mean(seen[w]) == pytest.approx(target, rel=0.07)


def test_estimator_state_round_trip() -> None:
    est = EmgTorqueEstimator()
    rng = np.random.default_rng(0)
    x = rng.normal(scale=0.3, size=(600, 4)).tolist()
    for row in x[:300]:
        est.update(1e-3, row, 0.8, 0.1)
    saved = est.get_state()
    first = [est.update(1e-3, row, 0.8, 0.1)[0] for row in x[300:]]
    est.set_state(saved)
    again = [est.update(1e-3, row, 0.8, 0.1)[0] for row in x[300:]]
    assert first == again
