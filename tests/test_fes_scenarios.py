"""The [FES] experiments through the co-simulation (real FMUs, real master): issue 2's acceptance.

Each scenario declares its acceptance criteria; these tests run it and check them, plus the
comparisons that span runs (MPC settles faster than pole placement; the observer variant).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scenario_runs import SCENARIOS, failed_criteria, run_named

from kneecosim.orchestration.runner import run_scenario
from kneecosim.orchestration.scenario import load_scenario

DEG = 180.0 / math.pi


@pytest.fixture(scope="module")
def step_mpc(resolve):
    return run_named("fes_step", resolve)


@pytest.fixture(scope="module")
def step_pp(resolve):
    return run_named("fes_step", resolve, **{"controller.mode": "pole_placement"})


def test_fes_step_mpc_meets_its_acceptance(step_mpc):
    summary, data = step_mpc
    assert not failed_criteria(summary), failed_criteria(summary)
    after = data["time"] >= 3.0
    assert np.all(np.abs(data["knee.phi"][after] * DEG - 45.0) <= 2.0)
    assert np.all((data["controller.alpha"] >= 0.0) & (data["controller.alpha"] <= 1.0))
    assert np.all((data["knee.phi"] * DEG >= 0.0) & (data["knee.phi"] * DEG <= 90.5))


def test_pole_placement_converges_but_mpc_settles_faster(step_mpc, step_pp):
    mpc, pp = step_mpc[0]["metrics"], step_pp[0]["metrics"]
    assert pp["final_error_deg"] < 2.0
    assert math.isfinite(pp["settling_time"])
    assert mpc["settling_time"] < pp["settling_time"]
    assert pp["alpha_saturated_fraction"] > 0.0  # PP saturates its input in the transient


def test_mpc_with_observer_settles_within_two_seconds(resolve):
    summary, _ = run_named("fes_step", resolve, **{"controller.use_observer": True})
    assert summary["metrics"]["settling_time"] <= 2.0
    assert summary["metrics"]["alpha_out_of_range"] == 0


def test_disturbance_is_rejected_and_pp_input_reacts_more(resolve):
    mpc, mpc_data = run_named("fes_disturbance", resolve)
    assert not failed_criteria(mpc), failed_criteria(mpc)
    assert 7.0 < mpc["metrics"]["peak_deviation_deg"] < 13.0  # a 10 deg disturbance
    pp, pp_data = run_named("fes_disturbance", resolve, **{"controller.mode": "pole_placement"})
    # PP holds about 1 deg low (alpha is sampled at the force ripple's minimum): 2 deg band
    assert pp["metrics"]["recovery_time_2deg"] <= 2.0
    # [FES] Fig. 15: PP's input reacts much more to the disturbance than MPC's
    assert pp["metrics"]["alpha_total_variation"] > 1.3 * mpc["metrics"]["alpha_total_variation"]


def test_mismatch_every_case_ends_within_two_degrees(resolve, tmp_path):
    summary = run_scenario(
        load_scenario(SCENARIOS / "fes_mismatch.toml"), tmp_path, resolve, figure=False
    )
    assert summary["status"] == "ok", summary["message"]
    bad = {c["case"]: failed_criteria(c) for c in summary["cases"] if failed_criteria(c)}
    assert not bad, bad
    assert len(summary["cases"]) == 9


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
    summary, _ = run_named("fes_tracking", resolve)
    assert not failed_criteria(summary), failed_criteria(summary)
    offset = run_scenario(
        load_scenario(SCENARIOS / "fes_initial_offset.toml"), tmp_path, resolve, figure=False
    )
    bad = {c["case"]: failed_criteria(c) for c in offset["cases"] if failed_criteria(c)}
    assert not bad, bad
