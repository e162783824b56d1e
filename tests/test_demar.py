"""DEMAR quadriceps (docs/physics.md §2): geometry, recruitment, chemical control, eqs. (4), (8)."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from kneecosim.models import knee
from kneecosim.models.demar import (
    DemarMuscle,
    chemical_control,
    force_length,
    full_model_rhs,
    muscle_rest_length,
    pulse_average_rate,
    pulse_width_for,
    quadriceps_length,
    recruitment,
    rest_length,
    simplified_muscle_rhs,
)
from kneecosim.models.iofl import SimplifiedCoefficients, simplified_rhs
from kneecosim.models.parameters import (
    DEFAULT_DEMAR,
    DEFAULT_GEOMETRY,
    DEFAULT_STIMULATION,
    DEMAR_STRONG_RIPPLE,
    FES_HEALTHY,
)

G = DEFAULT_GEOMETRY
D = DEFAULT_DEMAR
S = DEFAULT_STIMULATION
PERIOD = 1.0 / S.frequency


# --- geometry, eqs. (1) and (10) -------------------------------------------------------
def test_quadriceps_length_eq1():
    expected = math.sqrt(0.3726**2 - 0.0397**2) + 0.0397 * 0.3 + math.sqrt(0.0401**2 - 0.0397**2)
    assert quadriceps_length(0.3, G) == pytest.approx(expected, rel=1e-12)
    assert rest_length(G) == pytest.approx(quadriceps_length(math.pi / 2, G))
    # DemarParams.L_m0 = None means L_q(pi/2)
    assert muscle_rest_length(D, G) == rest_length(G)


def test_force_length_values_from_models_md():
    assert force_length(math.pi / 2, G) == pytest.approx(1.0)
    assert force_length(0.0, G) == pytest.approx(0.41, abs=0.01)
    assert force_length(math.pi / 4, G) == pytest.approx(0.80, abs=0.01)


# --- recruitment curve -------------------------------------------------------------------
def test_recruitment_threshold_saturation_monotone():
    assert recruitment(0.0) == 0.0
    assert recruitment(S.pw_threshold) == 0.0
    assert recruitment(S.pw_max) == 1.0
    assert recruitment(2 * S.pw_max) == 1.0
    assert recruitment(float("nan")) == 0.0
    pws = np.linspace(S.pw_threshold, S.pw_max, 200)
    alphas = [recruitment(p) for p in pws]
    assert all(b > a for a, b in zip(alphas[:-1], alphas[1:]))


def test_pulse_width_for_is_exact_inverse():
    for alpha in np.linspace(0.0, 1.0, 101):
        pw = pulse_width_for(alpha)
        assert 0.0 <= pw <= S.pw_max
        assert recruitment(pw) == pytest.approx(alpha, abs=1e-12)
    for pw in np.linspace(S.pw_threshold * 1.001, S.pw_max, 50):
        assert pulse_width_for(recruitment(pw)) == pytest.approx(pw, rel=1e-9)
    assert pulse_width_for(-0.5) == 0.0
    assert pulse_width_for(float("nan")) == 0.0
    assert pulse_width_for(7.0) == S.pw_max


# --- chemical control generator ----------------------------------------------------------
def test_chemical_control_shape_and_average():
    for k in range(5):
        t_pulse = k * PERIOD
        assert chemical_control(t_pulse) == D.U_c
        assert chemical_control(t_pulse + 0.5 * D.T_c) == D.U_c
        assert chemical_control(t_pulse + D.T_c + 1e-6) == -D.U_r
        assert chemical_control(t_pulse + PERIOD - 1e-6) == -D.U_r
    # docs/physics.md §2: the duty-cycle average of |u_ch| is the simplified model's u_ch, and the
    # full model's Fm, Km scaled by d*U_c/u_ch give the simplified model's ones.
    d = D.T_c * S.frequency
    assert pulse_average_rate() == pytest.approx(D.u_ch, rel=1e-3)
    assert D.Fm_full * d * D.U_c / D.u_ch == pytest.approx(D.Fm, rel=2e-3)
    assert D.Km_full * d * D.U_c / D.u_ch == pytest.approx(D.Km, rel=2e-3)


# --- eq. (4) against Bestel-Sorine in its original implicit form -----------------------------
def _bestel_sorine(Kc, Fc, alpha_F, u, E_dot):
    """Kc' = -(|u|+|Ec'|)Kc + aKm|u|+, Fc' = -(|u|+|Ec'|)Fc + Kc Lc0 Ec' + aFm|u|+ with the
    serial element Ec' = a E' - q Fc' (docs/physics.md §2), solved for the sign of Ec' that is
    consistent."""
    L_m0 = muscle_rest_length(D, G)
    a, q = L_m0 / D.Lc0, 1.0 / (D.Lc0 * D.Ks)
    u_pos = max(u, 0.0)
    found = []
    for s in (-1.0, 1.0):
        # Fc' = -|u|Fc - s Ec' Fc + Kc Lc0 Ec' + aFm u+ with Ec' = aE' - qFc' (linear in Fc')
        c0 = -abs(u) * Fc + alpha_F * D.Fm_full * u_pos
        gain = Kc * D.Lc0 - s * Fc
        dFc = (c0 + gain * a * E_dot) / (1.0 + q * gain)
        dEc = a * E_dot - q * dFc
        if dEc * s >= 0.0:
            dKc = -(abs(u) + abs(dEc)) * Kc + alpha_F * D.Km_full * u_pos
            found.append((dKc, dFc, s))
    assert found, "no consistent s_v"
    return found[0]


def test_full_model_rhs_matches_bestel_sorine():
    rng = random.Random(1)
    L_m0 = muscle_rest_length(D, G)
    for _ in range(500):
        Kc = rng.uniform(0.0, 1.2e4)
        Fc = rng.uniform(-50.0, 900.0)
        alpha_F = rng.uniform(0.0, 1.0)
        u = rng.choice([D.U_c, -D.U_r])
        E_dot = G.r_p * rng.uniform(-8.0, 8.0) / L_m0
        dKc, dFc, s_v = full_model_rhs(Kc, Fc, alpha_F, u, E_dot, D, L_m0)
        rKc, rFc, _ = _bestel_sorine(Kc, Fc, alpha_F, u, E_dot)
        assert dFc == pytest.approx(rFc, rel=1e-9, abs=1e-9)
        assert dKc == pytest.approx(rKc, rel=1e-9, abs=1e-6)
        # s_v is the sign of the resulting Ec' (up to a vanishing Ec')
        dEc = L_m0 / D.Lc0 * E_dot - dFc / (D.Lc0 * D.Ks)
        assert dEc * s_v >= -1e-12


def test_simplified_muscle_rhs_is_eq8():
    c = SimplifiedCoefficients.from_params(FES_HEALTHY, D, G)
    rng = random.Random(2)
    for _ in range(100):
        x = (rng.uniform(0, 1e4), rng.uniform(0, 800), rng.uniform(0, 2), rng.uniform(-5, 5))
        u = rng.uniform(0, 1)
        dKc, dFc = simplified_muscle_rhs(x[0], x[1], u * force_length(x[2], G), x[3], D, G)
        ref = simplified_rhs(x, u, c)
        assert dKc == pytest.approx(ref[0], rel=1e-12, abs=1e-9)
        assert dFc == pytest.approx(ref[1], rel=1e-12, abs=1e-9)


# --- stateful block ------------------------------------------------------------------------
def _isometric(model, alpha, phi, seconds, demar=D):
    m = DemarMuscle(model, demar=demar)
    pw = pulse_width_for(alpha)
    out = []
    for k in range(int(round(seconds * 1000))):
        m.step(k * 1e-3, 1e-3, pw, phi, 0.0)
        out.append((m.Kc, m.Fc))
    return m, np.array(out)


def test_simplified_isometric_steady_state_analytic():
    phi, alpha = math.pi / 4, 0.3
    m, _ = _isometric("simplified", alpha, phi, 2.0)
    # eq. (8) with x4 = 0: Kc -> alpha F Km, Fc -> alpha F Fm at rate u_ch (2 s = 20 tau)
    assert m.Fc == pytest.approx(alpha * force_length(phi) * D.Fm, rel=1e-6)
    assert m.Kc == pytest.approx(alpha * force_length(phi) * D.Km, rel=1e-6)
    assert m.torque == pytest.approx(G.r_p * m.Fc)


@pytest.mark.parametrize("demar", [D, DEMAR_STRONG_RIPPLE], ids=["default", "strong_ripple"])
def test_full_isometric_average_and_ripple(demar):
    phi, alpha = math.pi / 4, 0.25
    m, hist = _isometric("full", alpha, phi, 2.0, demar)
    last = hist[-400:]  # the last 10 pulse periods: periodic steady state
    Fc = last[:, 1]
    per = Fc.reshape(10, 40)
    # pulse average = the simplified model's alpha F Fm (docs/physics.md §2: within about 5 %)
    assert per.mean() == pytest.approx(alpha * force_length(phi) * demar.Fm, rel=0.05)
    # ripple at the pulse rate: periodic from one period to the next ...
    assert np.allclose(per[-1], per[-2], rtol=1e-3)
    ripple = np.ptp(per[-1])
    # ... and of the size the relaxation predicts: between pulses Fc' = -U_r Fc / D with
    # s_v = +1, D = 1 + Kc/Ks - Fc/(Lc0 Ks), for 1/f - T_c
    Kc_m, Fc_m = last[:, 0].mean(), Fc.mean()
    D_relax = 1.0 + Kc_m / demar.Ks - Fc_m / (demar.Lc0 * demar.Ks)
    predicted = Fc.max() * (1.0 - math.exp(-demar.U_r * (PERIOD - demar.T_c) / D_relax))
    assert ripple == pytest.approx(predicted, rel=0.2)
    # the spectrum's strongest non-DC line is the pulse rate
    spec = np.abs(np.fft.rfft(Fc - Fc.mean()))
    freqs = np.fft.rfftfreq(len(Fc), 1e-3)
    assert freqs[np.argmax(spec)] == pytest.approx(S.frequency)
    if demar is DEMAR_STRONG_RIPPLE:
        assert 20.0 <= ripple <= 60.0  # tens of N, as docs/physics.md §2 expects of the full model


def _open_loop(model, alpha=0.25, seconds=2.0):
    m = DemarMuscle(model)
    pw = pulse_width_for(alpha)
    phi, dphi = math.pi / 2, 0.0
    F, P = [], []
    for k in range(int(round(seconds * 1000))):
        m.step(k * 1e-3, 1e-3, pw, phi, dphi)
        phi, dphi = knee.integrate(FES_HEALTHY, phi, dphi, m.torque, 1e-3)
        F.append(m.Fc)
        P.append(math.degrees(phi))
    return np.array(F), np.array(P)


def test_full_vs_simplified_open_loop_fig4():
    """[FES] Fig. 4: same stimulation (alpha = 0.25 from rest), close force and angle."""
    Ff, Pf = _open_loop("full")
    Fs, Ps = _open_loop("simplified")
    pf, ps = Ff.reshape(-1, 40).mean(1), Fs.reshape(-1, 40).mean(1)
    assert pf.mean() == pytest.approx(ps.mean(), rel=0.05)
    rel = (pf[1:] - ps[1:]) / ps[1:]  # the first period is the rise from zero
    assert np.sqrt(np.mean(rel**2)) < 0.07
    assert np.max(np.abs(rel)) < 0.12
    # the full model ripples at the pulse rate on top of the simplified one
    ripple = [np.ptp(Ff[i * 40 : (i + 1) * 40] - Fs[i * 40 : (i + 1) * 40]) for i in range(1, 50)]
    assert min(ripple) > 2.0
    # knee angles: a few degrees (the lightly damped swing drifts in phase, so the gap grows)
    assert np.max(np.abs(Pf[:1000] - Ps[:1000])) < 4.0
    assert np.sqrt(np.mean((Pf - Ps) ** 2)) < 4.0
    assert np.max(np.abs(Pf - Ps)) < 10.0


def test_alpha_sampled_at_pulses_and_held():
    m = DemarMuscle("full")
    pw1, pw2 = pulse_width_for(0.2), pulse_width_for(0.6)
    for k in range(20):  # 0..20 ms: pulse at 0 sees pw1
        m.step(k * 1e-3, 1e-3, pw1, 1.0, 0.0)
    assert m.alpha == pytest.approx(0.2)
    for k in range(20, 40):  # pw changes at 20 ms: no pulse until 40 ms
        m.step(k * 1e-3, 1e-3, pw2, 1.0, 0.0)
        assert m.alpha == pytest.approx(0.2)
    m.step(0.040, 1e-3, pw2, 1.0, 0.0)
    assert m.alpha == pytest.approx(0.6)
    s = DemarMuscle("simplified")
    s.step(0.0, 1e-3, pw2, 1.0, 0.0)
    assert s.alpha == pytest.approx(0.6)


def test_step_size_independence_with_event_splitting():
    """Exact splitting at u_ch switches: 1 ms, 0.25 ms and 7 ms steps agree."""
    pw = pulse_width_for(0.4)
    finals = []
    for h in (1e-3, 0.25e-3, 7e-3):
        m = DemarMuscle("full")
        n = int(round(0.994 / h))
        for k in range(n):
            m.step(k * h, h, pw, 1.2, 0.3)
        finals.append((n * h, m.Fc, m.Kc))
    assert all(f[0] == pytest.approx(0.994) for f in finals)
    for _, Fc, Kc in finals[1:]:
        assert Fc == pytest.approx(finals[0][1], rel=1e-6)
        assert Kc == pytest.approx(finals[0][2], rel=1e-6)


@pytest.mark.parametrize("model", ["full", "simplified"])
def test_state_roundtrip_bit_identical(model):
    m = DemarMuscle(model)
    rng = random.Random(3)
    inputs = [(rng.uniform(0, 6e-4), rng.uniform(0.2, 1.6), rng.uniform(-3, 3)) for _ in range(300)]
    for k, (pw, phi, dphi) in enumerate(inputs[:137]):
        m.step(k * 1e-3, 1e-3, pw, phi, dphi)
    snap = m.get_state()
    trace = []
    for k, (pw, phi, dphi) in enumerate(inputs[137:], start=137):
        m.step(k * 1e-3, 1e-3, pw, phi, dphi)
        trace.append((m.Kc, m.Fc, m.alpha, m.u_ch))
    other = DemarMuscle(model)
    other.set_state(snap)
    for k, (pw, phi, dphi) in enumerate(inputs[137:], start=137):
        other.step(k * 1e-3, 1e-3, pw, phi, dphi)
        assert (other.Kc, other.Fc, other.alpha, other.u_ch) == trace[k - 137]


@pytest.mark.parametrize("model", ["full", "simplified"])
def test_finite_for_any_input(model):
    m = DemarMuscle(model)
    nan, inf = float("nan"), float("inf")
    bad = [
        (nan, 1.0, 0.0),
        (inf, 1.0, 0.0),
        (-inf, nan, nan),
        (1.0, inf, -inf),
        (3e-4, 1e6, 1e6),
        (3e-4, -1e6, -1e6),
        (5e-4, 0.5, 80.0),
    ]
    for k in range(2000):
        pw, phi, dphi = bad[k % len(bad)]
        m.step(k * 1e-3, 1e-3, pw, phi, dphi)
        assert math.isfinite(m.Kc) and math.isfinite(m.Fc) and math.isfinite(m.torque)
        assert 0.0 <= m.alpha <= 1.0
    m.reset()
    m.step(0.0, 1e-3, nan, 1.0, 0.0)  # NaN pulse width = no stimulation
    assert m.alpha == 0.0 and m.Fc == 0.0


def test_unknown_model_rejected():
    with pytest.raises(ValueError, match="full, simplified"):
        DemarMuscle("hill")
