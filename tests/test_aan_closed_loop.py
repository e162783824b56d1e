"""Closed-loop acceptance of the [AAN] orthosis chain (plain 1 kHz loop), [AAN] Figs. 5 and 6.

Wearer = Table II literature muscles, estimator = Table II identified muscles (model mismatch),
seated geometry, sinusoid 10..70 deg with a 5 s period.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneecosim.models.aan_closed_loop import (
    SinusoidTrajectory,
    assist_schedule,
    resist_schedule,
    run_aan_closed_loop,
)
from kneecosim.models.parameters import AAN_LITERATURE, AAN_TAU_MAX, DEFAULT_AAN_GAINS
from kneecosim.models.wearer import SimulatedWearer, contribute, needed_torque, resist

LAMBDA0 = DEFAULT_AAN_GAINS.lambda0


@pytest.fixture(scope="module")
def assist():
    return run_aan_closed_loop(49.0, assist_schedule())


@pytest.fixture(scope="module")
def resisting():
    return run_aan_closed_loop(26.0, resist_schedule())


def _win(r, a: float, b: float) -> np.ndarray:
    return (r.t >= a) & (r.t < b)


def test_passive_tracking_rms_below_one_degree(assist) -> None:
    """[AAN] Fig. 5: passive wearer, RMS error 0.7 deg; here < 1 deg after the first 2 s."""
    err = np.degrees(assist.phi - assist.phi_d)
    for a, b in ((2.0, 12.0), (26.0, 32.0)):
        assert np.sqrt(np.mean(err[_win(assist, a, b)] ** 2)) < 1.0
    assert not assist.fault.any()


def test_orthosis_assists_as_needed(assist) -> None:
    """[AAN] Fig. 5: the orthosis' torque falls while the wearer works hard (up to 32 -> at most
    5 N m in the paper) and less so for a weaker effort. Effort windows are evaluated on their
    steady part (0.5 s after the onset and before the end: ramp plus EMG envelope lag)."""
    tau = np.abs(assist.tau_e)
    passive_peak = tau[_win(assist, 0.0, 12.0) | _win(assist, 25.0, 32.0)].max()
    strong_peak = tau[_win(assist, 12.5, 23.5)].max()
    weak_peak = tau[_win(assist, 32.5, 48.5)].max()
    assert strong_peak < 0.4 * passive_peak
    assert weak_peak > strong_peak
    # the wearer really works: its torque in the strong window is most of the passive need
    assert assist.tau_wearer[_win(assist, 12.5, 23.5)].max() > 0.7 * passive_peak


def test_estimated_torque_follows_true_wearer_torque(assist) -> None:
    assert np.corrcoef(assist.tau_h, assist.tau_wearer)[0, 1] > 0.9


def test_lambda_adapts_to_resistance_and_trajectory_is_regained(resisting) -> None:
    """[AAN] Fig. 6: lambda falls while the wearer resists with a large torque and returns to
    ~lambda0 afterwards; the trajectory is regained (< 2 deg) within 2 s of each end."""
    r = resisting
    err = np.abs(np.degrees(r.phi - r.phi_d))
    windows = [(4.5, 7.5), (14.0, 16.5), (20.5, 22.5)]
    assert r.lam[_win(r, 5.0, 7.0)].min() < 0.25 * LAMBDA0  # +18 N m
    ends = [w[1] for w in windows]
    nexts = [w[0] for w in windows[1:]] + [r.t[-1]]
    for end, nxt in zip(ends, nexts, strict=True):
        assert err[_win(r, end + 2.0, nxt)].max() < 2.0
        lam_after = r.lam[_win(r, end + 1.5, min(end + 3.0, nxt))]
        assert np.mean(lam_after) == pytest.approx(LAMBDA0, rel=0.1)
    assert np.abs(r.tau_e).max() <= AAN_TAU_MAX
    # the wearer really applies the scheduled torques (true torque, within 10 %)
    assert r.tau_wearer[_win(r, 5.0, 7.0)].max() == pytest.approx(18.0, rel=0.1)
    assert r.tau_wearer[_win(r, 14.5, 16.0)].min() == pytest.approx(-10.0, rel=0.1)
    assert not r.fault.any()


def test_loop_is_deterministic() -> None:
    a = run_aan_closed_loop(1.0, assist_schedule(), seed=4)
    b = run_aan_closed_loop(1.0, assist_schedule(), seed=4)
    np.testing.assert_array_equal(a.tau_e, b.tau_e)
    np.testing.assert_array_equal(a.emg, b.emg)


# ---------------------------------------------------------------- wearer
def test_wearer_produces_the_intended_torque() -> None:
    """Static agonist-only mapping: at steady state (isometric) the true active torque equals
    the intention, for extension and flexion, and a share of the trajectory's need."""
    phi = math.radians(50.0)
    wearer = SimulatedWearer(
        [resist(0.0, 1.0, 12.0), resist(1.0, 2.0, -6.0)],
        lambda t: (phi, 0.0, 0.0),
        params=AAN_LITERATURE,
    )
    torques = [wearer.step(k * 1e-3, 1e-3, phi, 0.0)[0] for k in range(2000)]
    assert np.mean(torques[600:700]) == pytest.approx(12.0, rel=1e-3)
    assert np.mean(torques[1600:1700]) == pytest.approx(-6.0, rel=1e-3)
    traj = SinusoidTrajectory()
    share = contribute(0.0, 5.0, share=0.5)
    assert SimulatedWearer([share], traj).intended_torque(2.0) == pytest.approx(
        0.5 * needed_torque(SimulatedWearer([], traj).knee, *traj(2.0))
    )
    peak = SimulatedWearer([contribute(0.0, 5.0, peak_torque=9.5, ramp=0.0)], traj)
    need = [peak.intended_torque(t) for t in np.arange(0.0, 5.0, 0.01)]
    assert max(need) == pytest.approx(9.5, rel=1e-9)


def test_wearer_state_round_trip_including_rng() -> None:
    traj = SinusoidTrajectory()
    wearer = SimulatedWearer([contribute(0.0, 5.0, share=0.6)], traj, seed=11)
    for k in range(1500):  # crosses a noise-block boundary
        wearer.step(k * 1e-3, 1e-3, traj(k * 1e-3)[0], 0.0)
    saved = wearer.get_state()
    first = [wearer.step(k * 1e-3, 1e-3, 0.7, 0.1) for k in range(1500, 2500)]
    wearer.set_state(saved)
    again = [wearer.step(k * 1e-3, 1e-3, 0.7, 0.1) for k in range(1500, 2500)]
    assert first == again
    assert SimulatedWearer([], traj, seed=11).step(0, 1e-3, 0.7, 0.0) == SimulatedWearer(
        [], traj, seed=11
    ).step(0, 1e-3, 0.7, 0.0)
