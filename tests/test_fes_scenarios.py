"""The [FES] experiments through the co-simulation (real FMUs, real master), [FES] section 4.

Each scenario declares its acceptance criteria; these tests run it and check them, plus the
comparisons that span runs (MPC settles faster than pole placement; the observer variant).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenario_runs import SCENARIOS, failed_criteria, run_case, run_named

from kneecosim.orchestration.runner import run_scenario
from kneecosim.orchestration.scenario.schema import load_scenario

DEG = 180.0 / math.pi


@pytest.fixture(scope="module")
def step_mpc(resolve):
    return run_case("fes_step", "mpc", resolve)


@pytest.fixture(scope="module")
def step_pp(resolve):
    return run_case("fes_step", "pole_placement", resolve)


@pytest.fixture(scope="module")
def step_reference(resolve):
    return run_case("fes_step", "mpc_reference", resolve)


def test_paper_law_mpc_converges_within_the_angle_bounds(step_mpc):
    """[FES] section 4: the paper's MPC (tracking y_d itself) converges to 45 deg with the knee
    inside 0..90 deg; whether it also settles fast and unsaturated is graded by the report's
    claims (verdicts, not assertions)."""
    summary, data = step_mpc
    after = data["time"] >= 5.0
    assert np.all(np.abs(data["knee.phi"][after] * DEG - 45.0) <= 2.0)
    assert np.all((data["knee.phi"] * DEG >= 0.0) & (data["knee.phi"] * DEG <= 90.5))
    assert summary["metrics"]["alpha_command_out_of_range"] == 0


def test_fig14_contrast_pp_saturates_reference_trajectory_mpc_does_not(step_reference, step_pp):
    """[FES] section 4: PP saturates its input in the transient; the MPC extension with a
    reference trajectory does not, and converges faster. alpha is clipped, so the evidence is
    the time at the limit and PP's command."""
    ref, pp = step_reference[0]["metrics"], step_pp[0]["metrics"]
    assert not failed_criteria(step_reference[0]), failed_criteria(step_reference[0])
    assert math.isfinite(pp["settling_time"])
    assert ref["settling_time"] < pp["settling_time"]
    assert ref["alpha_saturated_time"] == 0.0 < pp["alpha_saturated_time"]
    assert pp["alpha_command_min"] < 0.0  # PP asks for what no stimulation can give


def test_reference_trajectory_removes_the_paper_law_overshoot(step_mpc, step_reference):
    """The one difference between the two cases is the reference over the horizon: the
    trajectory that starts at the measured angle brakes earlier than the set point itself."""
    assert step_reference[0]["metrics"]["overshoot_deg"] < step_mpc[0]["metrics"]["overshoot_deg"]


def test_pole_placement_is_eq16_without_integral_action(step_pp):
    """The paper's PP has no integral term: the full-vs-simplified muscle mismatch leaves a
    steady offset (an offset-free term would remove it)."""
    assert step_pp[0]["metrics"]["final_error_deg"] > 0.1


def test_mpc_with_observer_settles_within_two_seconds(resolve):
    summary, _ = run_case("fes_step", "mpc", resolve, **{"controller.use_observer": True})
    assert summary["metrics"]["settling_time"] <= 2.0
    assert summary["metrics"]["alpha_command_out_of_range"] == 0


def test_disturbance_is_rejected_and_pp_input_reacts_more(resolve):
    mpc, mpc_data = run_case("fes_disturbance", "mpc", resolve)
    assert not failed_criteria(mpc), failed_criteria(mpc)
    assert 7.0 < mpc["metrics"]["peak_deviation_deg"] < 13.0  # [FES] Fig. 15: 10 deg
    pp, pp_data = run_case("fes_disturbance", "pole_placement", resolve)
    assert not failed_criteria(pp), failed_criteria(pp)
    # [FES] Fig. 15: PP's input reacts much more to the disturbance than MPC's
    assert pp["metrics"]["alpha_total_variation"] > 1.3 * mpc["metrics"]["alpha_total_variation"]


def test_mismatch_paper_law_rows_and_offset_free_extension(resolve, tmp_path):
    summary = run_scenario(
        load_scenario(SCENARIOS / "fes_mismatch.toml"), tmp_path, resolve, figure=False
    )
    assert summary["status"] == "ok", summary["message"]
    bad = {c["case"]: failed_criteria(c) for c in summary["cases"] if failed_criteria(c)}
    # the paper's law has no integral action: the gravity mismatches (and only they) end off
    # 45 deg, so their final-error criterion fails (the report's fig16_mass / fig16_cog)
    assert set(bad) == {"mass_plus20", "mass_minus20", "cog_plus20", "cog_minus20"}, bad
    assert all(m and all(x.startswith("ends within 2 deg") for x in m) for m in bad.values()), bad
    by = {c["case"]: c for c in summary["cases"]}
    for name in ("mass_plus20", "mass_minus20", "cog_plus20", "cog_minus20"):
        assert by[name]["law"] == "paper"
        # invariant: without integral action a 20 % gravity mismatch leaves a real offset, and
        # the extension (labelled, with its note) removes most of it
        assert by[name]["metrics"]["final_error_deg"] > 2.0
        extension = by[f"{name}_offset_free"]
        assert extension["law"] == "extension" and "MPC Toolbox" in extension["note"]
        assert (
            extension["metrics"]["final_error_deg"] < 0.25 * by[name]["metrics"]["final_error_deg"]
        )


def test_full_and_simplified_muscle_models_agree(resolve):
    summary, data = run_named("fes_models", resolve)
    assert not failed_criteria(summary), failed_criteria(summary)
    # the original model ripples at the 25 Hz pulse rate: remove the swing (a one-period
    # moving average) and the residual's spectrum peaks at 25 Hz, several newtons peak to peak;
    # the simplified model (constant chemical control) has no such ripple
    full = _ripple(data["muscle_full.force"][data["time"] >= 1.0])
    simplified = _ripple(data["muscle_simplified.force"][data["time"] >= 1.0])
    spectrum = np.abs(np.fft.rfft(full))
    freqs = np.fft.rfftfreq(full.size, d=1e-3)
    assert abs(freqs[np.argmax(spectrum)] - 25.0) < 1.0
    assert 3.0 < np.ptp(full) < 150.0
    assert np.ptp(simplified) < 0.2 * np.ptp(full)


def _ripple(force: np.ndarray, period: int = 40) -> np.ndarray:
    """Force minus its moving average over one pulse period (40 samples of 1 ms at 25 Hz)."""
    smooth = np.convolve(force, np.ones(period) / period, mode="same")
    return (force - smooth)[period:-period]


def test_tracking_and_initial_offset(resolve, tmp_path):
    summary, _ = run_case("fes_tracking", "mpc", resolve)
    assert not failed_criteria(summary), failed_criteria(summary)
    offset = run_scenario(
        load_scenario(SCENARIOS / "fes_initial_offset.toml"), tmp_path, resolve, figure=False
    )
    bad = {c["case"]: failed_criteria(c) for c in offset["cases"] if failed_criteria(c)}
    assert not bad, bad
    for c in offset["cases"]:  # a 10 deg offset, removed to within 2 deg in at most 1.5 s
        assert c["metrics"]["initial_offset_deg"] >= 9.0
        assert c["metrics"]["offset_removal_time"] <= 1.5
