"""Knee muscle geometry against docs/physics.md §4a (and OpenSim itself on the shipped gait2392)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from opensim_model import OSIM, require_opensim

from kneecosim.models.geometry import (
    HIP_STRAIGHT,
    MUSCLE_NAMES,
    SEATED,
    lengths_and_moment_arms,
    moment_arms,
    muscle_tendon_lengths,
)

ANGLES_DEG = (0.0, 30.0, 60.0, 90.0)
# docs/physics.md §4a, column "r (mm) at 0/30/60/90 deg" (OpenSim 4.6 computeMomentArm, gait2392).
TABLE_R_MM = {
    "RF": (48.9, 49.4, 39.4, 26.9),
    "VL": (42.8, 45.5, 35.3, 28.5),
    "VM": (46.3, 44.1, 35.5, 29.4),
    "VI": (48.7, 44.7, 37.3, 27.7),
    "SM": (-30.3, -38.3, -40.0, -31.4),
    "ST": (-37.9, -45.4, -47.6, -36.2),
    "BL": (-26.1, -34.5, -31.3, -18.8),
    "BS": (-20.4, -32.1, -33.1, -23.6),
}


def _table() -> np.ndarray:
    return np.array([TABLE_R_MM[n] for n in MUSCLE_NAMES]).T * 1e-3  # (angles, 8), m


def test_quartic_moment_arms_against_models_md_table() -> None:
    """The quartic's derivative follows docs/physics.md's r column: within 1.2 mm mid-range (30, 60
    deg) and 4.5 mm at the range ends (0, 90 deg).

    The column is OpenSim's own moment arm; the lengths-only quartic (RMS < 0.25 mm) cannot
    follow gait2392's kinked paths closer (worst: VI at 0 deg, 4.2 mm; see geometry_fit).
    """
    r = moment_arms(np.radians(ANGLES_DEG), SEATED)
    diff = np.abs(r - _table())
    assert np.all(np.sign(r) == np.sign(_table()))
    assert diff[1:3].max() < 1.2e-3
    assert diff.max() < 4.5e-3


def test_moment_arm_is_derivative_of_length() -> None:
    phi = np.radians(np.linspace(0.0, 120.0, 25))
    h = 1e-6
    numeric = (muscle_tendon_lengths(phi + h) - muscle_tendon_lengths(phi - h)) / (2 * h)
    np.testing.assert_allclose(moment_arms(phi), numeric, atol=1e-8)
    l_mt, r = lengths_and_moment_arms(0.7)
    np.testing.assert_allclose(l_mt, muscle_tendon_lengths(0.7))
    np.testing.assert_allclose(r, moment_arms(0.7))


def test_quadriceps_lengthen_and_hamstrings_shorten_with_flexion() -> None:
    lengths = muscle_tendon_lengths(np.radians([0.0, 120.0]))
    assert np.all(lengths[1, :4] > lengths[0, :4])
    assert np.all(lengths[1, 4:] < lengths[0, 4:])


def test_hip_straight_only_moves_biarticular_muscles() -> None:
    phi = np.radians(np.linspace(0.0, 120.0, 13))
    delta = muscle_tendon_lengths(phi, HIP_STRAIGHT) - muscle_tendon_lengths(phi, SEATED)
    np.testing.assert_allclose(moment_arms(phi, HIP_STRAIGHT), moment_arms(phi, SEATED))
    idx = {n: i for i, n in enumerate(MUSCLE_NAMES)}
    # docs/physics.md §4a c0 values: RF crosses the hip in front (longer with the hip straight),
    # the hamstrings behind (shorter); the monoarticular vasti and BS do not change.
    np.testing.assert_allclose(delta[:, idx["RF"]], 0.41043 - 0.334656, atol=1e-12)
    for name, c0 in (("SM", 0.41462), ("ST", 0.46308), ("BL", 0.42022)):
        np.testing.assert_allclose(delta[:, idx[name]], c0 - SEATED.coeffs[idx[name], 0])
        assert delta[0, idx[name]] < 0.0
    for name in ("VL", "VM", "VI", "BS"):
        np.testing.assert_allclose(delta[:, idx[name]], 0.0)


def test_shapes() -> None:
    assert muscle_tendon_lengths(0.5).shape == (8,)
    assert moment_arms(np.zeros((3, 4))).shape == (3, 4, 8)


# ---------------------------------------------------------------- OpenSim refit (optional)
@pytest.fixture(scope="module")
def opensim_samples():
    require_opensim()
    from kneecosim.models.geometry_fit import sample_osim

    return sample_osim(OSIM, ANGLES_DEG)


def test_opensim_moment_arms_reproduce_models_md(opensim_samples) -> None:
    """OpenSim's moment arms with this project's sign convention (knee_angle_r = -phi) give
    docs/physics.md §4a's r column within 1 mm, and equal the numerical dl_mt/dphi."""
    _, arms, constants = opensim_samples
    np.testing.assert_allclose(arms, _table(), atol=1e-3)
    np.testing.assert_allclose(constants["F_max"], SEATED.F_max)
    np.testing.assert_allclose(constants["l_ts"], SEATED.l_ts)
    from kneecosim.models.geometry_fit import sample_osim

    lo, _, _ = sample_osim(OSIM, [29.5])
    hi, _, _ = sample_osim(OSIM, [30.5])
    numeric = (hi - lo)[0] / math.radians(1.0)
    np.testing.assert_allclose(numeric, arms[1], atol=2e-4)


def test_refit_reproduces_models_md_table(opensim_samples) -> None:
    from kneecosim.models.geometry_fit import fit_from_osim, format_table

    seated = fit_from_osim(OSIM)
    phi = np.radians(np.linspace(0.0, 120.0, 61))
    np.testing.assert_allclose(
        muscle_tendon_lengths(phi, seated), muscle_tendon_lengths(phi, SEATED), atol=5e-5
    )
    np.testing.assert_allclose(moment_arms(phi, seated), moment_arms(phi, SEATED), atol=1e-4)
    # docs/physics.md §4a: with the hip straight only c0 changes "within 1 mm"; measured worst case
    # is BL at 120 deg (1.15 mm), so 1.5 mm here.
    straight = fit_from_osim(OSIM, hip_flexion_deg=0.0)
    np.testing.assert_allclose(
        muscle_tendon_lengths(phi, straight), muscle_tendon_lengths(phi, HIP_STRAIGHT), atol=1.5e-3
    )
    table = format_table(seated, arms=opensim_samples[1])
    assert "`vas_int_r` | 0.182168" in table
    assert "48.7/44.7/37.3/27.7" in table
    # Joint length + moment-arm fit: moment arms closer to OpenSim, lengths still < 0.25 mm.
    joint = fit_from_osim(OSIM, moment_arm_weight=1.0)
    err_joint = np.abs(moment_arms(np.radians(ANGLES_DEG), joint) - opensim_samples[1]).max()
    err_plain = np.abs(moment_arms(np.radians(ANGLES_DEG), seated) - opensim_samples[1]).max()
    assert err_joint < err_plain
    assert (
        np.abs(muscle_tendon_lengths(phi, joint) - muscle_tendon_lengths(phi, seated)).max() < 1e-3
    )
