"""IOFL of the simplified model (docs/physics.md §3, [FES] Appendix C) and pole placement gains."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kneecosim.models.iofl import (
    SimplifiedCoefficients,
    internal_state,
    lie_derivatives,
    linearising_input,
    simplified_rhs,
    v_bounds,
)
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    FES_HEALTHY,
    FES_PARAPLEGIC_2,
)
from kneecosim.models.pole_placement import pole_placement_gains, pole_placement_v

C = SimplifiedCoefficients.from_params(FES_HEALTHY, DEFAULT_DEMAR, DEFAULT_GEOMETRY)


def test_coefficients_and_signs():
    k, d, g = FES_HEALTHY, DEFAULT_DEMAR, DEFAULT_GEOMETRY
    assert (C.a1, C.a2, C.a3, C.a4, C.a5) == pytest.approx(
        (-d.u_ch, g.r_p / d.Lc0, d.u_ch * d.Km, g.r_p, d.u_ch * d.Fm)
    )
    assert (C.a6, C.a7, C.a8, C.a9) == pytest.approx(
        (-g.r_p / k.J, k.tau_g / k.J, -k.B / k.J, -k.K / k.J)
    )
    assert C.a1 < 0 and C.a6 < 0 and C.a7 > 0 and C.a8 < 0 and C.a9 < 0


def _equilibrium_alpha_from_first_principles(phi_deg: float) -> float:
    """Hold phi still: r_p Fc = tau_g cos(phi) - K (phi - phi_r) (knee, docs/physics.md §1) and
    Fc = Fm F(phi) alpha (eq. 8 at rest: x2' = -u_ch x2 + u_ch Fm F alpha = 0)."""
    k, d, g = FES_HEALTHY, DEFAULT_DEMAR, DEFAULT_GEOMETRY
    phi = math.radians(phi_deg)
    Fc = (k.tau_g * math.cos(phi) - k.K * (phi - k.phi_r)) / g.r_p
    L = lambda p: math.sqrt(g.L0**2 - g.r_p**2) + g.r_p * p + math.sqrt(g.L_iq**2 - g.r_p**2)  # noqa: E731
    F = math.exp(-(((L(phi) / L(math.pi / 2) - 1.0) / g.b_l) ** 2))
    return Fc / (d.Fm * F)


@pytest.mark.parametrize("phi_deg, paper_alpha, tol", [(45.0, 0.27, 0.02), (10.0, 0.6, 0.03)])
def test_equilibrium_alpha(phi_deg, paper_alpha, tol):
    """docs/physics.md §2: holding 45 deg needs alpha ~ 0.27 ([FES] Fig. 14), 10 deg ~ 0.6."""
    alpha = _equilibrium_alpha_from_first_principles(phi_deg)
    assert alpha == pytest.approx(paper_alpha, abs=tol)
    # and the model's own Lie derivatives vanish there: L_f^2 h = 0 and y''' = 0 under alpha
    x_eq = (
        alpha * DEFAULT_DEMAR.Km * C.force_length(math.radians(phi_deg)),
        alpha * DEFAULT_DEMAR.Fm * C.force_length(math.radians(phi_deg)),
        math.radians(phi_deg),
        0.0,
    )
    _, lf2, lf3, lglf2 = lie_derivatives(x_eq, C)
    assert lf2 == pytest.approx(0.0, abs=1e-9)
    assert lf3 + lglf2 * alpha == pytest.approx(0.0, abs=1e-6)
    # the simplified model with that constant alpha, released 10 deg away (muscle in its
    # isometric state there), settles there. (Only at 45 deg: with the force-length slope and
    # the muscle lag the open-loop equilibrium is unstable near full extension, e.g. 10 deg.)
    if phi_deg < 30.0:
        return
    phi0 = math.radians(phi_deg + 10.0)
    F0 = C.force_length(phi0)
    x0 = [alpha * DEFAULT_DEMAR.Km * F0, alpha * DEFAULT_DEMAR.Fm * F0, phi0, 0.0]
    sol = solve_ivp(
        lambda t, x: simplified_rhs(x, alpha, C),
        (0.0, 60.0),
        x0,
        method="LSODA",
        rtol=1e-9,
        atol=1e-9,
    )
    x_end = sol.y[:, -1]
    assert math.degrees(x_end[2]) == pytest.approx(phi_deg, abs=0.05)
    assert abs(x_end[3]) < 1e-3


def _random_states(n, seed):
    rng = random.Random(seed)
    return [
        (
            rng.uniform(0, 1.2e4),
            rng.uniform(0, 900),
            rng.uniform(0.0, math.pi / 2 + 0.3),
            rng.uniform(-6, 6),
        )
        for _ in range(n)
    ]


def test_lie_derivatives_by_finite_differences():
    """L_f^k h and L_g L_f^k h against directional derivatives of the model's RHS."""
    eps = 1e-6
    for x in _random_states(200, 4):
        lf1, lf2, lf3, lglf2 = lie_derivatives(x, C)
        f = np.array(simplified_rhs(x, 0.0, C))
        g = np.array(simplified_rhs(x, 1.0, C)) - f
        assert lf1 == x[3]
        assert lf2 == pytest.approx(f[3], rel=1e-12, abs=1e-12)

        def lf2_at(xx):
            return lie_derivatives(tuple(xx), C)[1]

        xa = np.array(x)
        d_f = (lf2_at(xa + eps * f) - lf2_at(xa - eps * f)) / (2 * eps)
        d_g = (lf2_at(xa + eps * g) - lf2_at(xa - eps * g)) / (2 * eps)
        assert lf3 == pytest.approx(d_f, rel=1e-5, abs=1e-4)
        assert lglf2 == pytest.approx(d_g, rel=1e-5, abs=1e-4)
        assert g[3] == 0.0  # L_g L_f h = 0: relative degree 3
        assert lglf2 < 0.0


def test_linearising_law_gives_y3_equals_v():
    rng = random.Random(5)
    eps = 1e-6
    for x in _random_states(200, 6):
        v = rng.uniform(-2000, 2000)
        u = linearising_input(x, v, C)
        xdot = np.array(simplified_rhs(x, u, C))
        xa = np.array(x)
        y3 = (
            lie_derivatives(tuple(xa + eps * xdot), C)[1]
            - lie_derivatives(tuple(xa - eps * xdot), C)[1]
        ) / (2 * eps)
        assert y3 == pytest.approx(v, rel=1e-5, abs=1e-3)


def test_linearising_law_along_a_trajectory():
    """Integrate eq. (8) under the law with v = const: y follows the cubic y0 + ... + v t^3/6."""
    x0 = [2000.0, 150.0, math.radians(60.0), 0.3]
    _, lf2, _, _ = lie_derivatives(x0, C)
    v = -40.0
    sol = solve_ivp(
        lambda t, x: simplified_rhs(x, linearising_input(x, v, C), C),
        (0.0, 0.3),
        x0,
        rtol=1e-11,
        atol=1e-11,
        dense_output=True,
    )
    for t in np.linspace(0.0, 0.3, 7):
        y = sol.sol(t)[2]
        assert y == pytest.approx(x0[2] + x0[3] * t + lf2 * t**2 / 2 + v * t**3 / 6, abs=1e-7)


def test_v_bounds_map_to_alpha_bounds():
    for x in _random_states(100, 7):
        v_lo, v_hi = v_bounds(x, C)
        assert v_lo < v_hi
        assert linearising_input(x, v_lo, C) == pytest.approx(1.0, abs=1e-12)
        assert linearising_input(x, v_hi, C) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("knee", [FES_HEALTHY, FES_PARAPLEGIC_2], ids=["healthy", "para2"])
def test_zero_dynamics_decay_at_a1(knee):
    """[FES] Appendix C.2: with y held by the law (v = 0 from y' = y'' = 0), eta' = a1 eta."""
    c = SimplifiedCoefficients.from_params(knee)
    phi = math.radians(45.0)
    x2 = -(c.a7 * math.cos(phi) + c.a9 * (phi - c.phi_r)) / c.a6  # L_f^2 h = 0
    x0 = [3.0 * x2 * c.a3 / c.a5, x2, phi, 0.0]  # eta != 0: Kc far from its equilibrium
    ts = np.linspace(0.0, 0.8, 41)
    sol = solve_ivp(
        lambda t, x: simplified_rhs(x, linearising_input(x, 0.0, c), c),
        (0.0, 0.8),
        x0,
        t_eval=ts,
        rtol=1e-11,
        atol=1e-9,
    )
    assert np.max(np.abs(sol.y[2] - phi)) < 1e-6  # output held
    eta = np.array([internal_state(sol.y[:, i], c) for i in range(len(ts))])
    rate = np.polyfit(ts, np.log(np.abs(eta)), 1)[0]
    assert rate == pytest.approx(c.a1, rel=1e-3)  # a1 = -u_ch


def test_pole_placement_gains_place_the_poles():
    for poles in [
        (-3.0, -20.0, -25.0),
        (-4.0, -5.0, -6.0),
        (-5.0, -5.0, -5.0),
        (-2 + 1j, -2 - 1j, -7.0),
    ]:
        g = pole_placement_gains(poles)
        # s^3 + k2 s^2 + k1 s + km has exactly these roots
        expected = np.real(np.poly(np.array(poles, dtype=complex)))
        assert [1.0, g.k2, g.k1, g.km] == pytest.approx(list(expected), rel=1e-9)
    with pytest.raises(ValueError):
        pole_placement_gains((1.0, -2.0, -3.0))


def test_pole_placement_v_eq16():
    g = pole_placement_gains((-4.0, -5.0, -6.0))  # s^3 + 15 s^2 + 74 s + 120
    assert (g.k2, g.k1, g.km) == pytest.approx((15.0, 74.0, 120.0))
    assert pole_placement_v(0.1, -0.2, 0.3, 2.0, g) == pytest.approx(
        2.0 - 15 * 0.3 + 74 * 0.2 - 120 * 0.1
    )
