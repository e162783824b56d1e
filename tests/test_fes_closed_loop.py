"""[FES] section 4 scenarios on the plain closed loop: FULL muscle model as the plant, the
controller on the simplified model (docs/physics.md §3); plus references and the observer."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kneecosim.models.demar import DemarMuscle, pulse_width_for
from kneecosim.models.fes_closed_loop import simulate_fes
from kneecosim.models.iofl import SimplifiedCoefficients
from kneecosim.models.observer import KneeMuscleEkf
from kneecosim.models.parameters import DEFAULT_MPC, DEFAULT_OBSERVER, FES_HEALTHY
from kneecosim.models.reference import (
    Reference,
    sinusoid_reference,
    smooth_reference,
    step_reference,
)

TARGET = 45.0  # deg, [FES] Fig. 14 step 90 -> 45 deg at t = 2 s
T_STEP = 2.0
DISTURBANCE = (5.0, 0.2, -6.0)  # start (s), length (s), torque (N m, flexion): ~10 deg off


def _deg(r):
    return np.degrees(r["phi"])


def settling_time(r, tol_deg, t_from=T_STEP, target=TARGET):
    """Time after t_from from which |phi - target| <= tol_deg for good."""
    t, err = r["t"], np.abs(_deg(r) - target)
    outside = np.nonzero((t >= t_from) & (err > tol_deg))[0]
    return 0.0 if len(outside) == 0 else t[outside[-1]] + (t[1] - t[0]) - t_from


def _disturbance(t):
    t0, length, torque = DISTURBANCE
    return torque if t0 <= t < t0 + length else 0.0


#: the labelled extension of the Fig. 14 contrast: a reference trajectory over the horizon
REFERENCE_TRAJECTORY = replace(DEFAULT_MPC, reference_time_constant=0.15)


@pytest.fixture(scope="module")
def runs():
    out = {
        "mpc": simulate_fes(mode="mpc"),
        "mpc_ref": simulate_fes(mode="mpc", mpc=REFERENCE_TRAJECTORY),
        "pp": simulate_fes(mode="pole_placement"),
        "mpc_obs": simulate_fes(mode="mpc", use_observer=True, mpc=REFERENCE_TRAJECTORY),
        "mpc_dist": simulate_fes(mode="mpc", tau_disturbance=_disturbance),
        "mpc_obs_dist": simulate_fes(mode="mpc", use_observer=True, tau_disturbance=_disturbance),
        "pp_dist": simulate_fes(mode="pole_placement", tau_disturbance=_disturbance),
    }
    return out


def _check_bounds(r):
    assert np.all((r["alpha"] >= 0.0) & (r["alpha"] <= 1.0))
    assert np.all(_deg(r) >= 0.0) and np.all(_deg(r) <= 90.5)
    assert not np.any(r["fault"])


def test_step_paper_law_mpc_converges(runs):
    """The paper's MPC (y_d itself over the horizon) keeps its bounds and ends at 45 deg; how
    fast and with what overshoot is a claim the report grades."""
    r = runs["mpc"]
    _check_bounds(r)
    assert settling_time(r, 2.0) < 8.0
    assert abs(_deg(r)[-1] - TARGET) < 0.5
    assert np.all(r["alpha"][r["t"] < T_STEP] < 1e-9)


def test_step_mpc_fig14(runs):
    """The reference-trajectory extension: no overshoot, settled within 1 s."""
    r = runs["mpc_ref"]
    _check_bounds(r)
    assert settling_time(r, 2.0) <= 1.0  # within 2 deg of 45 from t = 3 s to the end
    assert TARGET - _deg(r)[r["t"] >= T_STEP].min() < 3.0  # overshoot
    assert abs(_deg(r)[-1] - TARGET) < 0.5
    # before the step the knee hangs at rest without stimulation
    assert np.all(r["alpha"][r["t"] < T_STEP] < 1e-9)


def test_step_pole_placement_slower_and_saturating(runs):
    r, m = runs["pp"], runs["mpc_ref"]
    _check_bounds(r)
    assert settling_time(r, 2.0) < 8.0  # converges ...
    assert abs(_deg(r)[-1] - TARGET) < 2.0
    assert settling_time(r, 2.0) > settling_time(m, 2.0) + 0.1  # ... slower than MPC
    transient = (r["t"] >= T_STEP) & (r["t"] < T_STEP + 1.5)
    a = r["alpha"][transient]
    assert np.any(a <= 0.0) or np.any(a >= 1.0)  # its input saturates


def test_step_mpc_with_observer(runs):
    r = runs["mpc_obs"]
    _check_bounds(r)
    assert settling_time(r, 2.0) <= 2.0
    assert TARGET - _deg(r)[r["t"] >= T_STEP].min() < 3.0


@pytest.mark.parametrize("name", ["mpc_dist", "mpc_obs_dist"])
def test_flexion_disturbance_fig15(runs, name):
    r = runs[name]
    _check_bounds(r)
    t0, length, _ = DISTURBANCE
    during = (r["t"] >= t0) & (r["t"] < t0 + 1.0)
    deviation = np.abs(_deg(r)[during] - TARGET).max()
    assert deviation > 7.0  # a real ~10 deg knee-flexion disturbance
    assert settling_time(r, 1.0, t_from=t0 + length) <= 2.0


def test_disturbance_pole_placement_recovers(runs):
    r = runs["pp_dist"]
    _check_bounds(r)
    t0, length, _ = DISTURBANCE
    # PP holds 45 deg with a ~1 deg offset (no integral action against the pulse-sampled
    # muscle), so it is asked to come back within 2 deg
    assert settling_time(r, 2.0, t_from=t0 + length) <= 2.0
    # and its stimulation reacts to the disturbance at least as much as MPC's
    win = (r["t"] >= t0) & (r["t"] < t0 + 2.0)
    assert np.ptp(r["alpha"][win]) >= 0.9 * np.ptp(runs["mpc_dist"]["alpha"][win])


MISMATCH = {
    "mass+20%": dict(tau_g=FES_HEALTHY.tau_g * 1.2),
    "mass-20%": dict(tau_g=FES_HEALTHY.tau_g * 0.8),
    "lc+20%": "lc+",
    "lc-20%": "lc-",
    "J+20%": dict(J=FES_HEALTHY.J * 1.2),
    "J-20%": dict(J=FES_HEALTHY.J * 0.8),
    "B+20%": dict(B=FES_HEALTHY.B * 1.2),
    "B-20%": dict(B=FES_HEALTHY.B * 0.8),
}


def _plant(case):
    spec = MISMATCH[case]
    if spec == "lc+":
        return FES_HEALTHY.with_mass_scaling(lc=1.2)
    if spec == "lc-":
        return FES_HEALTHY.with_mass_scaling(lc=0.8)
    return replace(FES_HEALTHY, **spec)


@pytest.mark.parametrize("use_observer", [False, True], ids=["true_state", "observer"])
@pytest.mark.parametrize("case", list(MISMATCH))
def test_parameter_mismatch_fig16(case, use_observer):
    """Plant 20 % off the controller's model (shank mass, centre of gravity, J, B).

    J and B do not change the steady state: the paper's law settles at 45 deg. A gravity
    mismatch leaves the paper's law (no integral action) a steady offset, which the labelled
    offset-free extension removes."""
    gravity = case.startswith(("mass", "lc"))
    kw = dict(mode="mpc", use_observer=use_observer, plant_knee=_plant(case))
    r = simulate_fes(controller_knee=FES_HEALTHY, offset_free=gravity, **kw)
    _check_bounds(r)
    assert np.all(np.abs(_deg(r)[r["t"] >= 8.0] - TARGET) < 2.0)
    if gravity and not use_observer:
        paper = simulate_fes(controller_knee=FES_HEALTHY, offset_free=False, **kw)
        assert abs(_deg(paper)[-1] - TARGET) > 2.0  # stable, but off: eq. (16)-(20) as written
        assert np.ptp(_deg(paper)[paper["t"] >= 8.0]) < 0.5


# --- references ------------------------------------------------------------------------------
def _finite_difference_check(fn, t, h=1e-5):
    y = [fn(t + k * h) for k in (-1, 0, 1)]
    for order in range(3):
        deriv = (y[2][order] - y[0][order]) / (2 * h)
        assert deriv == pytest.approx(y[1][order + 1], rel=1e-5, abs=1e-5)


def test_smooth_reference_jerk_continuous():
    fn = lambda t: smooth_reference(t, 1.5, 0.5, 1.0, 2.0)  # noqa: E731
    for t in np.linspace(1.05, 2.95, 17):
        _finite_difference_check(fn, t)
    assert fn(0.5) == (1.5, 0.0, 0.0, 0.0) and fn(3.5) == (0.5, 0.0, 0.0, 0.0)
    for t in (1.0, 3.0):  # velocity, acceleration and jerk vanish at both ends
        assert fn(t + 1e-9)[1:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
        assert fn(t - 1e-9)[1:] == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    assert fn(2.0)[0] == pytest.approx(1.0)  # symmetric: half way at mid time


def test_sinusoid_and_step_references():
    fn = lambda t: sinusoid_reference(t, 1.0, 0.3, 0.4, 0.2)  # noqa: E731
    for t in np.linspace(0.1, 5.0, 9):
        _finite_difference_check(fn, t)
    assert step_reference(1.999, 1.5, 0.7, 2.0) == (1.5, 0.0, 0.0, 0.0)
    assert step_reference(2.0, 1.5, 0.7, 2.0) == (0.7, 0.0, 0.0, 0.0)
    seg = Reference(kind="segments", initial=1.5, moves=((1.0, 0.0, 1.0), (3.0, 2.0, 0.5)))
    assert seg.evaluate(0.5)[0] == 1.5 and seg.evaluate(2.0)[0] == 1.0
    assert seg.evaluate(4.0) == smooth_reference(4.0, 1.0, 0.5, 3.0, 2.0)
    assert seg.evaluate(6.0) == (0.5, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="step, smooth, sinusoid, segments"):
        Reference(kind="ramp")


def test_sinusoid_tracking_within_bounds_fig17():
    ref = Reference(
        kind="sinusoid", offset=math.radians(50.0), amplitude=math.radians(40.0), frequency=0.25
    )
    r = simulate_fes(mode="mpc", reference=ref, duration=8.0)
    _check_bounds(r)
    err = (_deg(r) - np.degrees(r["phi_ref"]))[r["t"] >= 2.0]
    assert np.sqrt(np.mean(err**2)) < 1.0


# --- observer ---------------------------------------------------------------------------------
def test_observer_tracks_simplified_plant_from_angle_only():
    """Open loop on the simplified muscle: the EKF recovers Kc, Fc and phi' from phi."""
    c = SimplifiedCoefficients.from_params(FES_HEALTHY)
    ekf = KneeMuscleEkf(c, replace(DEFAULT_OBSERVER, estimate_disturbance=True))
    ekf.reset(math.pi / 2)
    muscle = DemarMuscle("simplified")
    from kneecosim.models import knee

    phi, dphi = math.pi / 2, 0.0
    alpha_of = lambda t: 0.25 + 0.1 * math.sin(2.0 * t)  # noqa: E731
    alpha = 0.0
    errs = []
    for k in range(6000):
        t = k * 1e-3
        if k % 10 == 0:
            ekf.predict(0.01 if k else 0.0, alpha)
            ekf.correct(phi)
            if t > 3.0:
                est = ekf.state
                errs.append((est[0] - muscle.Kc, est[1] - muscle.Fc, est[3] - dphi))
            alpha = alpha_of(t)
        muscle.step(t, 1e-3, pulse_width_for(alpha), phi, dphi)
        phi, dphi = knee.integrate(FES_HEALTHY, phi, dphi, muscle.torque, 1e-3)
    e = np.abs(np.array(errs))
    assert e[:, 1].max() < 5.0  # N (Fc ~ 120-250 N)
    assert e[:, 2].max() < 0.05  # rad/s
    assert e[:, 0].max() < 300.0  # N/m (Kc ~ 2000 N/m, weakly observable)
    assert abs(ekf.disturbance) < 0.1  # no mismatch: no bias
