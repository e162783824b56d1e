"""Assistance-as-needed law, [AAN] eqs. (10)-(11), docs/physics.md §5."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kneecosim.models.aan import AanController, aan_lambda
from kneecosim.models.knee import equilibrium_torque, integrate
from kneecosim.models.parameters import AAN_SUBJECT, DEFAULT_AAN_GAINS

G = DEFAULT_AAN_GAINS


def test_static_feedforward_is_the_plant_equilibrium_torque() -> None:
    """On the trajectory, at rest, no wearer torque: tau_e = dE_p/dtheta = the extension torque
    that holds the knee (knee.equilibrium_torque) -- checks the theta = -phi conversion."""
    for deg in (5.0, 30.0, 60.0, 90.0, 110.0):
        phi = math.radians(deg)
        tau_e, lam, s, fault = AanController().update(0.0, 1e-3, phi, 0.0, phi, 0.0, 0.0, 0, 0)
        assert not fault and s == 0.0 and lam == G.lambda0
        assert tau_e == pytest.approx(equilibrium_torque(AAN_SUBJECT, phi), abs=1e-12)
    # the wearer's torque is subtracted one for one
    phi = math.radians(40.0)
    tau_e, *_ = AanController().update(0.0, 1e-3, phi, 0.0, phi, 0.0, 0.0, 5.0, 0.0)
    assert tau_e == pytest.approx(equilibrium_torque(AAN_SUBJECT, phi) - 5.0)


def test_lambda_follows_eq11_exactly() -> None:
    rng = np.random.default_rng(2)
    ctrl = AanController()
    for _ in range(500):
        phi, phi_d = rng.uniform(0.0, 2.0, 2)
        tau_h, tau_hd = rng.uniform(-30.0, 30.0, 2)
        _, lam, s, fault = ctrl.update(0.0, 1e-3, phi, 0.3, phi_d, -0.1, 0.0, tau_h, tau_hd)
        e = -(phi - phi_d)  # [AAN]'s theta error
        expected = 40.0 * (1.0 + 10.0 * abs(e)) / (1.0 + 1.0 * abs(tau_h - tau_hd))
        assert lam == pytest.approx(expected, rel=1e-13)
        assert s == pytest.approx(-(0.3 + 0.1) + expected * e, rel=1e-12)
        assert not fault
    # docs/physics.md §5: with these gains a 60 deg error against -10 N m gives about 42, not 160.
    assert aan_lambda(math.radians(60.0), -10.0, 0.0) == pytest.approx(41.7, abs=0.05)
    assert aan_lambda(0.0, 0.0, 0.0) == 40.0


def _closed_loop_s(
    tau_wearer, duration: float = 0.25, dt: float = 1e-4, gains=G, controller_cls=AanController
):
    """Exact plant model, wearer torque known to the controller, torque limit out of reach;
    returns t, s(t), max|tau_e|."""
    ctrl = controller_cls(gains=gains, tau_max=1e6)
    w, amp, mid = 2 * math.pi / 5.0, math.radians(30.0), math.radians(40.0)
    phi, dphi = math.radians(52.0), -1.0  # off the trajectory in angle and velocity
    ts, ss, tau_peak = [], [], 0.0
    for k in range(int(duration / dt)):
        t = k * dt
        phi_d, dphi_d, ddphi_d = (
            mid + amp * math.cos(w * t),
            -amp * w * math.sin(w * t),
            (-amp * w * w * math.cos(w * t)),
        )
        tau_h = tau_wearer(t)
        tau_e, lam, s, fault = ctrl.update(t, dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, 0.0)
        assert not fault
        ts.append(t)
        ss.append(s)
        tau_peak = max(tau_peak, abs(tau_e))
        phi, dphi = integrate(AAN_SUBJECT, phi, dphi, tau_e + tau_h, dt)
        assert AAN_SUBJECT.phi_stop_low < phi < AAN_SUBJECT.phi_stop_high  # no hard stop
    return np.array(ts), np.array(ss), tau_peak


@pytest.mark.parametrize(
    "tau_wearer,gains",
    [
        (lambda t: 0.0, G),
        (lambda t: 6.0, G),
        # time-varying wearer torque: exact d|tau_h - tau_hd|/dt needs the unfiltered difference
        (lambda t: 6.0 * math.sin(2 * math.pi * t), replace(G, tau_derivative=0.0)),
    ],
)
def test_closed_loop_obeys_J_ds_equals_minus_B_plus_Kd_s(tau_wearer, gains) -> None:
    """[AAN] eq. (14): with the exact model and no torque limit active, s decays as
    exp(-(B + Kd) t / J) whatever lambda does (lambda' included in d(lambda e)/dt)."""
    t, s, tau_peak = _closed_loop_s(tau_wearer, gains=gains)
    assert tau_peak < 1e6  # the limit never acts
    rate = (AAN_SUBJECT.B + G.Kd) / AAN_SUBJECT.J
    expected = s[0] * np.exp(-rate * t)
    assert np.max(np.abs(s - expected)) < 0.01 * abs(s[0])
    # the fitted decay rate
    m = np.abs(s) > 1e-3 * abs(s[0])
    slope = np.polyfit(t[m], np.log(np.abs(s[m])), 1)[0]
    assert -slope == pytest.approx(rate, rel=0.01)


def test_without_lambda_dot_the_identity_breaks() -> None:
    """Control check: the same run with a wrong law (lambda' dropped) does not give eq. (14),
    so the test above can fail."""

    class NoLambdaDot(AanController):
        def update(self, t, dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, tau_hd):
            tau_e, lam, s, fault = super().update(
                t, dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, tau_hd
            )
            e, de = -(phi - phi_d), -(dphi - dphi_d)
            dlam = G.lambda0 * G.K1 * math.copysign(1.0, e) * de / (1 + abs(tau_h - tau_hd))
            return tau_e + self.knee.J * dlam * e, lam, s, fault

    t, s, _ = _closed_loop_s(lambda t: 0.0, controller_cls=NoLambdaDot)
    rate = (AAN_SUBJECT.B + G.Kd) / AAN_SUBJECT.J
    assert np.max(np.abs(s - s[0] * np.exp(-rate * t))) > 0.05 * abs(s[0])


def test_torque_limit_and_fault_on_invalid_inputs() -> None:
    ctrl = AanController(tau_max=40.0)
    args = [0.0, 1e-3, 0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0]
    for i in range(1, len(args)):
        for bad in (math.nan, math.inf, -math.inf):
            a = list(args)
            a[i] = bad
            tau_e, lam, s, fault = ctrl.update(*a)
            assert (tau_e, fault) == (0.0, True)
            assert math.isfinite(lam) and math.isfinite(s)
    assert ctrl.update(0.0, 0.0, 0.5, 0, 0.5, 0, 0, 0, 0)[3]  # dt <= 0
    tau_e, _, _, fault = ctrl.update(0.0, 1e-3, 2.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0)
    assert tau_e == 40.0 and not fault  # 103 deg error: saturated, not a fault
    # recovery: the derivative estimate restarts from 0 after a fault (no lambda' spike)
    ctrl.update(0.0, 1e-3, math.nan, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    tau_e, _, _, fault = ctrl.update(0.0, 1e-3, 0.5, 0.0, 0.5, 0.0, 0.0, 30.0, 0.0)
    assert not fault
    assert tau_e == pytest.approx(equilibrium_torque(AAN_SUBJECT, 0.5) - 30.0)


finite_or_not = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300, deadline=None)
@given(st.lists(finite_or_not, min_size=8, max_size=8))
def test_output_bounded_for_any_input(values) -> None:
    """values = (dt, phi, dphi, phi_d, dphi_d, ddphi_d, tau_h, tau_hd), anything at all."""
    ctrl = AanController()
    tau_e, lam, s, fault = ctrl.update(0.0, *values)
    assert math.isfinite(tau_e) and abs(tau_e) <= 40.0
    if not all(math.isfinite(v) for v in values) or values[0] <= 0.0:
        assert fault and tau_e == 0.0
    tau_e2, *_ = ctrl.update(0.0, *values)  # second call uses the lambda' filter too
    assert math.isfinite(tau_e2) and abs(tau_e2) <= 40.0


def test_state_round_trip() -> None:
    ctrl = AanController()
    seq = [(0.4 + 0.01 * k, 0.1, 0.45, 0.0, 0.0, 3.0 * math.sin(k / 5), 0.2) for k in range(40)]
    for args in seq[:20]:
        ctrl.update(0.0, 1e-3, *args)
    saved = ctrl.get_state()
    first = [ctrl.update(0.0, 1e-3, *a) for a in seq[20:]]
    ctrl.set_state(saved)
    assert [ctrl.update(0.0, 1e-3, *a) for a in seq[20:]] == first
