"""MPC on y''' = v ([FES] eqs. 19-20, docs/physics.md §3) and the FES control law's safety."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

from kneecosim.models.fes_controller import CONTROL_MODES, FesControlLaw
from kneecosim.models.iofl import SimplifiedCoefficients, linearising_input, v_bounds
from kneecosim.models.mpc import ChainMpc
from kneecosim.models.parameters import DEFAULT_MPC, DEFAULT_STIMULATION, FES_HEALTHY

DEG = 180.0 / math.pi
P = DEFAULT_MPC
C = SimplifiedCoefficients.from_params(FES_HEALTHY)


def _chain_outputs(z, v_seq, Ts):
    """Simulate y''' = v exactly (piecewise-constant v) and return y after each sample."""
    y, dy, ddy = z
    out = []
    for v in v_seq:
        y, dy, ddy = (
            y + dy * Ts + ddy * Ts**2 / 2 + v * Ts**3 / 6,
            dy + ddy * Ts + v * Ts**2 / 2,
            ddy + v * Ts,
        )
        out.append(y)
    return np.array(out)


@pytest.mark.parametrize("tau_ref", [0.0, 0.15])
def test_condensed_qp_matches_direct_cost_minimisation(tau_ref):
    """Unconstrained case: the first move equals the minimiser of eq. (19) written directly, on
    y_d itself (the paper's law, the default) and on the reference-trajectory extension."""
    assert DEFAULT_MPC.reference_time_constant == 0.0
    P = replace(DEFAULT_MPC, reference_time_constant=tau_ref)
    vs = 100.0
    mpc = ChainMpc(vs, P)
    z = (math.radians(70.0), -0.4, 3.0)
    ref = (math.radians(50.0), 0.1, -0.2, 0.5)
    v_prev = 30.0
    mpc.reset(v_prev)
    sol = mpc.solve(z, -1e7, 1e7, ref)
    assert sol.exitflag >= 1 and sol.slack == pytest.approx(0.0, abs=1e-9)
    taus = P.Ts * np.arange(1, P.Np + 1)
    r = (ref[0] + ref[1] * taus + ref[2] * taus**2 / 2 + ref[3] * taus**3 / 6) * DEG
    if tau_ref > 0.0:  # the extension: from the measured output towards the set point
        r = r + np.exp(-taus / tau_ref) * (z[0] - ref[0]) * DEG

    def cost(w):
        v_seq = [w[min(j, P.Nu - 1)] * vs for j in range(P.Np)]
        y = _chain_outputs(z, v_seq, P.Ts) * DEG
        dw = np.diff(np.concatenate([[v_prev / vs], w]))
        return P.Q * np.sum((y - r) ** 2) + P.R * np.sum(dw**2)

    best = minimize(cost, np.zeros(P.Nu), method="BFGS", options={"gtol": 1e-10})
    assert sol.v == pytest.approx(best.x[0] * vs, rel=1e-4, abs=1e-3)
    assert np.array(sol.moves) == pytest.approx(best.x * vs, rel=1e-3, abs=1e-2)


def test_taylor_reference_and_clipping():
    mpc = ChainMpc(100.0, P)
    taus = P.Ts * np.arange(1, P.Np + 1)
    ref = (0.8, 0.5, -1.0, 2.0)
    expect = (0.8 + 0.5 * taus - 0.5 * taus**2 + 2.0 * taus**3 / 6) * DEG
    assert mpc.reference_horizon(*ref) == pytest.approx(np.clip(expect, 0.0, 90.0))
    assert np.all(mpc.reference_horizon(-1.0, -5.0, 0.0, 0.0) == 0.0)
    assert np.all(mpc.reference_horizon(3.0, 0.0, 0.0, 0.0) == 90.0)


def _extreme_chain_states(n, seed):
    rng = random.Random(seed)
    for _ in range(n):
        z = (
            math.radians(rng.uniform(-20.0, 130.0)),
            rng.uniform(-15.0, 15.0),
            rng.uniform(-300.0, 300.0),
        )
        lo = rng.uniform(-5000.0, 500.0)
        hi = lo + rng.uniform(1e-3, 3000.0)
        ref = (
            math.radians(rng.uniform(-30.0, 140.0)),
            rng.uniform(-3, 3),
            rng.uniform(-30, 30),
            rng.uniform(-300, 300),
        )
        yield z, lo, hi, ref


def test_input_and_output_constraints_over_random_extreme_states():
    mpc = ChainMpc(100.0, P)
    n_feasible = 0
    for z, lo, hi, ref in _extreme_chain_states(400, 8):
        sol = mpc.solve(z, lo, hi, ref)
        assert math.isfinite(sol.v) and lo <= sol.v <= hi
        assert all(lo - 1e-9 <= m <= hi + 1e-9 for m in sol.moves)
        assert sol.slack >= 0.0
        y = mpc.predict(z, sol.moves) * DEG
        # the soft output constraint holds up to the accepted slack
        assert np.all(y >= P.phi_min * DEG - sol.slack - 1e-4)
        assert np.all(y <= P.phi_max * DEG + sol.slack + 1e-4)
        n_feasible += sol.slack < 1e-9
    assert 0 < n_feasible < 400  # both the feasible and the softened case are exercised


def test_moderate_states_need_no_slack():
    """Inside the range, at moderate speed and with the bounds alpha in [0, 1] gives, the
    output constraint is met exactly over the whole horizon."""
    mpc = ChainMpc(100.0, P)
    rng = random.Random(13)
    for _ in range(200):
        x = (
            rng.uniform(0, 5000),
            rng.uniform(0, 400),
            math.radians(rng.uniform(15, 85)),
            rng.uniform(-0.5, 0.5),
        )
        lf2 = C.a6 * x[1] + C.a7 * math.cos(x[2]) + C.a9 * (x[2] - C.phi_r) + C.a8 * x[3]
        v_lo, v_hi = v_bounds(x, C)
        ref = (math.radians(rng.uniform(0, 90)), 0.0, 0.0, 0.0)
        sol = mpc.solve((x[2], x[3], lf2), v_lo, v_hi, ref)
        y = mpc.predict((x[2], x[3], lf2), sol.moves)
        assert sol.slack == pytest.approx(0.0, abs=1e-9)
        assert np.all(y >= P.phi_min - 1e-6) and np.all(y <= P.phi_max + 1e-6)


def test_output_constraint_is_active_when_it_matters():
    """Fast extension toward 0 deg: unconstrained, the plan dips below 0; constrained, not."""
    z = (math.radians(5.0), -2.0, -20.0)
    ref = (0.0, 0.0, 0.0, 0.0)
    free = ChainMpc(100.0, replace(P, phi_min=-10.0, phi_max=10.0))
    y_free = free.predict(z, free.solve(z, -1e4, 1e4, ref).moves)
    assert y_free.min() < -math.radians(0.5)
    held = ChainMpc(100.0, P)
    sol = held.solve(z, -1e4, 1e4, ref)
    assert sol.slack == pytest.approx(0.0, abs=1e-9)
    assert held.predict(z, sol.moves).min() >= -math.radians(1e-4)


def test_warm_start_state_roundtrip_bit_identical():
    mpc = ChainMpc(100.0, P)
    cases = list(_extreme_chain_states(60, 9))
    for z, lo, hi, ref in cases[:25]:
        mpc.solve(z, lo, hi, ref)
    snap = mpc.get_state()
    first = [mpc.solve(*c).moves for c in cases[25:]]
    other = ChainMpc(100.0, P)
    other.set_state(snap)
    assert [other.solve(*c).moves for c in cases[25:]] == first


def _random_knee_states(n, seed):
    rng = random.Random(seed)
    for _ in range(n):
        yield (
            rng.uniform(-500.0, 2e4),
            rng.uniform(-200.0, 1500.0),
            math.radians(rng.uniform(-25.0, 145.0)),
            rng.uniform(-40.0, 40.0),
        )


@pytest.mark.parametrize("mode", CONTROL_MODES)
def test_alpha_in_bounds_for_extreme_states(mode):
    law = FesControlLaw(mode=mode)
    rng = random.Random(10)
    for k, x in enumerate(_random_knee_states(300, 11)):
        ref = (
            math.radians(rng.uniform(-10.0, 100.0)),
            rng.uniform(-2, 2),
            rng.uniform(-20, 20),
            rng.uniform(-200, 200),
        )
        cmd = law.update(0.01 * k, x[2], x[3], x[0], x[1], *ref)
        assert not cmd.fault
        assert 0.0 <= cmd.alpha <= 1.0
        assert 0.0 <= cmd.pulse_width <= DEFAULT_STIMULATION.pw_max
        if mode == "mpc":  # the MPC's v is inside the bounds that alpha in [0, 1] allows
            v_lo, v_hi = v_bounds(x, C)
            bias = law.bias_estimator.d if law.bias_estimator is not None else 0.0
            shift = C.a8 * bias  # the offset-free bias (an extension) moves both bounds
            assert v_lo + shift - 1e-6 <= cmd.v <= v_hi + shift + 1e-6
            alpha_v = linearising_input(x, cmd.v - shift, C)
            assert -1e-9 <= alpha_v <= 1.0 + 1e-9
            assert cmd.alpha == pytest.approx(min(1.0, max(0.0, alpha_v)), abs=1e-9)
            # the MPC plans inside the input bounds: its command needs no clipping
            assert -1e-6 <= cmd.alpha_command <= 1.0 + 1e-6


BAD_INPUTS = [
    dict(phi=float("nan")),
    dict(phi=float("inf")),
    dict(phi=7.0),
    dict(dphi=float("nan")),
    dict(dphi=-1e4),
    dict(Kc=float("nan")),
    dict(Fc=float("-inf")),
    dict(Fc=1e7),
    dict(yd=float("nan")),
    dict(dddyd=float("inf")),
    dict(t=float("nan")),
    dict(phi=None),
]


@pytest.mark.parametrize("use_observer", [False, True])
@pytest.mark.parametrize("mode", CONTROL_MODES)
def test_fail_safe_on_invalid_inputs(mode, use_observer):
    law = FesControlLaw(mode=mode, use_observer=use_observer)
    law.reset(math.pi / 2)
    good = dict(
        t=0.0,
        phi=math.radians(60.0),
        dphi=0.0,
        Kc=2000.0,
        Fc=150.0,
        yd=math.radians(45.0),
        dyd=0.0,
        ddyd=0.0,
        dddyd=0.0,
    )
    k = 0
    for bad in BAD_INPUTS:
        if use_observer and set(bad) & {"dphi", "Kc", "Fc"}:
            continue  # not read in observer mode
        k += 1
        cmd = law.update(**{**good, "t": 0.01 * k, **bad})
        assert cmd.fault and cmd.alpha == 0.0 and cmd.pulse_width == 0.0
        k += 1
        cmd = law.update(**{**good, "t": 0.01 * k})  # valid input again: recovers
        assert not cmd.fault and 0.0 <= cmd.alpha <= 1.0
        st = law.get_state()
        assert st["alpha"] == cmd.alpha
    if use_observer:
        assert all(math.isfinite(v) for v in law.estimate)


def test_observer_is_fed_the_applied_alpha():
    law = FesControlLaw(mode="mpc", use_observer=True)
    law.reset(math.pi / 2)
    law.update(0.0, math.pi / 2, 0.0, 0.0, 0.0, math.radians(45.0), 0.0, 0.0, 0.0)
    law.update(0.01, float("nan"), 0.0, 0.0, 0.0, math.radians(45.0), 0.0, 0.0, 0.0)  # fault
    assert law.get_state()["alpha"] == 0.0  # the next prediction uses the alpha applied: 0


def test_unknown_mode_names_valid_ones():
    with pytest.raises(ValueError, match="mpc, pole_placement"):
        FesControlLaw(mode="lqr")


@pytest.mark.parametrize("use_observer", [False, True])
@pytest.mark.parametrize("mode", CONTROL_MODES)
def test_control_law_state_roundtrip_bit_identical(mode, use_observer):
    rng = random.Random(12)
    seq = [
        (
            0.01 * k,
            math.radians(rng.uniform(30, 90)),
            rng.uniform(-1, 1),
            rng.uniform(0, 3000),
            rng.uniform(0, 300),
        )
        for k in range(80)
    ]
    ref = (math.radians(45.0), 0.0, 0.0, 0.0)
    law = FesControlLaw(mode=mode, use_observer=use_observer)
    law.reset(math.pi / 2)
    for s in seq[:40]:
        law.update(*s, *ref)
    snap = law.get_state()

    def replay(ctrl):  # everything but the measured solve time
        return [
            (c.alpha, c.pulse_width, c.v, c.fault)
            for c in (ctrl.update(*s, *ref) for s in seq[40:])
        ]

    out = replay(law)
    other = FesControlLaw(mode=mode, use_observer=use_observer)
    other.set_state(snap)
    assert replay(other) == out
