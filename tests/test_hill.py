"""Hill-type muscles, [AAN] eqs. (4)-(9) (docs/physics.md §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneecosim.models import hill
from kneecosim.models.geometry import HIP_STRAIGHT, SEATED
from kneecosim.models.parameters import AAN_IDENTIFIED, AAN_LITERATURE


def test_force_length_eq6_points() -> None:
    # exp(-(lbar - 1)^2 / 0.45): 1 at the optimum, exp(-0.25/0.45) = 0.573753 at +-0.5.
    np.testing.assert_allclose(
        hill.force_length([1.0, 0.5, 1.5, 0.0]), [1.0, 0.573753, 0.573753, 0.108368], rtol=1e-5
    )


def test_force_velocity_eq7_points_and_continuity() -> None:
    # shortening 0.3 (v + 1) / (0.3 - v); lengthening (2.34 v + 0.039) / (1.3 v + 0.039)
    v = np.array([-1.0, -0.5, -0.1, 0.0, 0.1, 0.5, 1.0])
    expected = [0.0, 0.15 / 0.8, 0.27 / 0.4, 1.0, 0.273 / 0.169, 1.209 / 0.689, 2.379 / 1.339]
    np.testing.assert_allclose(hill.force_velocity(v), expected, rtol=1e-12)
    eps = 1e-9
    assert hill.force_velocity(-eps) == pytest.approx(1.0, abs=1e-7)
    assert hill.force_velocity(eps) == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.diff(hill.force_velocity(np.linspace(-1, 1, 201))) > 0)  # monotone


def test_damping_eq8() -> None:
    np.testing.assert_allclose(hill.damping([-0.4, 0.3], 0.1), [-0.04, 0.03])


def test_muscle_force_by_hand_vl_literature() -> None:
    """F = F_max (a f_l f_v + B_m vbar) for VL (Table II literature, S_c = 1) at 60 deg,
    computed from docs/physics.md §4a's VL quartic."""
    c = (0.199902, 0.0444171, 0.00631597, -0.00951058, 0.00214136)
    phi, dphi, a = math.radians(60.0), 1.0, 0.5
    l_mt = sum(ck * phi**k for k, ck in enumerate(c))
    r = sum(k * ck * phi ** (k - 1) for k, ck in enumerate(c) if k)
    lbar = (l_mt - 0.157) / 0.082
    vbar = r * dphi / (10 * 0.082)
    f_v = (2.34 * vbar + 0.039) / (1.3 * vbar + 0.039)
    expected = 1870.0 * (a * math.exp(-((lbar - 1) ** 2) / 0.45) * f_v + 0.1 * vbar)
    forces = hill.muscle_forces(np.full(8, a), phi, dphi, AAN_LITERATURE, SEATED)
    assert forces[1] == pytest.approx(expected, rel=1e-12)


def test_s_c_scales_length_and_moment_arm() -> None:
    """[AAN] III.A: S_c scales l_mt and r (RF identified: S_c = 1.33)."""
    phi = 1.0
    lbar, _, r = hill.muscle_kinematics(phi, 0.0, AAN_IDENTIFIED, SEATED)
    from kneecosim.models.geometry import moment_arms, muscle_tendon_lengths

    assert r[0] == pytest.approx(1.33 * moment_arms(phi)[0])
    assert lbar[0] == pytest.approx((1.33 * muscle_tendon_lengths(phi)[0] - 0.452) / 0.100)


@pytest.mark.parametrize("params", [AAN_IDENTIFIED, AAN_LITERATURE])
def test_full_activation_isometric_extension_torque_plausible(params) -> None:
    """docs/physics.md §4a anchor: 150-300 N m max isometric knee extension at 60 deg, seated."""
    torque = hill.max_isometric_extension_torque(math.radians(60.0), params, SEATED)
    assert 150.0 < torque < 300.0
    a = np.array([1.0] * 4 + [0.0] * 4)
    tau_h, tau_hd = hill.knee_torques(a, math.radians(60.0), 0.0, params, SEATED)
    assert tau_h == pytest.approx(torque) and tau_hd == 0.0


def _fit_time_constant(t: np.ndarray, x: np.ndarray) -> float:
    """x = exp(-t / tau) fitted by least squares on log(x)."""
    slope = np.polyfit(t, np.log(x), 1)[0]
    return -1.0 / slope


def test_activation_rises_with_tau_act_and_decays_with_tau_deact() -> None:
    dt, n = 1e-3, 300
    t = np.arange(1, n + 1) * dt
    a, rise, fall = np.zeros(1), [], []
    for _ in range(n):
        a = hill.activation_step(a, 1.0, dt)
        rise.append(a[0])
    for _ in range(n):
        a = hill.activation_step(a, 0.0, dt)
        fall.append(a[0])
    m = t < 0.2
    assert _fit_time_constant(t[m], 1.0 - np.array(rise)[m]) == pytest.approx(0.02, rel=1e-6)
    assert _fit_time_constant(t, np.array(fall) / rise[-1]) == pytest.approx(0.06, rel=1e-6)


def test_activation_step_is_exact_solution_of_eq5() -> None:
    """Exact ZOH step vs a fine RK4 integration of eq. (5) for a piecewise constant c."""
    dt = 1e-3
    rng = np.random.default_rng(1)
    c_seq = np.repeat(rng.uniform(0.0, 1.0, 20), 10)
    a_exact = np.array([0.3])
    a_rk = 0.3
    h = dt / 50
    for c in c_seq:
        a_exact = hill.activation_step(a_exact, c, dt)
        for _ in range(50):
            k1 = float(hill.activation_derivative(a_rk, c))
            k2 = float(hill.activation_derivative(a_rk + 0.5 * h * k1, c))
            k3 = float(hill.activation_derivative(a_rk + 0.5 * h * k2, c))
            k4 = float(hill.activation_derivative(a_rk + h * k3, c))
            a_rk += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert a_exact[0] == pytest.approx(a_rk, abs=1e-10)
    # fixed point and its inverse
    c = np.linspace(0, 1, 11)
    a_ss = hill.steady_state_activation(c)
    np.testing.assert_allclose(hill.activation_derivative(a_ss, c), 0.0, atol=1e-12)
    np.testing.assert_allclose(hill.excitation_for_activation(a_ss), c, atol=1e-12)


def test_passive_damping_dissipates() -> None:
    """tau_hd opposes the knee velocity: it removes power, -tau_hd * phi' <= 0."""
    for params in (AAN_IDENTIFIED, AAN_LITERATURE):
        for phi in np.radians([0.0, 40.0, 100.0]):
            for dphi in (-3.0, -0.2, 0.2, 3.0):
                _, tau_hd = hill.knee_torques(np.zeros(8), phi, dphi, params)
                assert tau_hd * dphi > 0.0


def test_finite_for_every_input() -> None:
    """RF seated with Table II identified gives l_m < 0 near full extension; NaN/inf inputs."""
    lbar, _, _ = hill.muscle_kinematics(0.0, 0.0, AAN_IDENTIFIED, SEATED)
    assert lbar[0] == 0.0  # 1.33 * 0.3347 - 0.452 < 0: floored
    bad = [0.0, 1.0, -1e3, 1e3, 1e300, -1e300, math.inf, -math.inf, math.nan]
    acts = [np.full(8, v) for v in (0.5, -3.0, 7.0, math.nan, math.inf)]
    for params in (AAN_IDENTIFIED, AAN_LITERATURE):
        for geometry in (SEATED, HIP_STRAIGHT):
            for phi in bad:
                for dphi in bad:
                    for a in acts:
                        forces = hill.muscle_forces(a, phi, dphi, params, geometry)
                        tau = hill.knee_torques(a, phi, dphi, params, geometry)
                        assert np.all(np.isfinite(forces)) and np.all(np.isfinite(tau))
                        if not (math.isfinite(phi) and math.isfinite(dphi)):
                            assert tau == (0.0, 0.0)
    assert np.all(np.isfinite(hill.activation_step(np.array([math.nan, 2.0]), math.nan, 1e-3)))


def test_scalar_kernel_matches_vectorised_equations() -> None:
    rng = np.random.default_rng(0)
    for params in (AAN_IDENTIFIED, AAN_LITERATURE):
        kernel = hill.ScalarHill(params, SEATED)
        for _ in range(200):
            phi = rng.uniform(-0.5, 2.6)
            dphi = rng.choice([0.0, rng.uniform(-30.0, 30.0)])
            a = rng.uniform(0.0, 1.0, 8)
            ref = hill.knee_torques(a, phi, dphi, params, SEATED)
            got = kernel.torques(a.tolist(), phi, dphi)
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
            c = rng.uniform(0.0, 1.0, 8)
            np.testing.assert_allclose(
                kernel.activation_step(a.tolist(), c.tolist(), 1e-3),
                hill.activation_step(a, c, 1e-3),
                rtol=1e-14,
            )
        assert kernel.terms(math.nan, 0.0) == ([0.0] * 8, 0.0)
