"""The [AAN] experiments through the co-simulation (real FMUs, real master), [AAN] section IV."""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import failed_criteria, run_case

from kneecosim.models.aan import aan_lambda
from kneecosim.models.parameters import AAN_TAU_MAX, DEFAULT_AAN_GAINS
from kneecosim.orchestration.runner import run_single


@pytest.fixture(scope="module")
def resist(resolve):
    return run_case("aan_resist", "realistic", resolve)


def test_passive_wearer_tracks_and_realism_is_reported(resolve):
    """[AAN] IV: 0.7 deg RMS. The realistic hardware (friction, delay, encoder) barely moves the
    stiff loop's error; the 0.35-1.4 deg band of the realistic case is reported, not met."""
    summary, _ = run_case("aan_passive", "realistic", resolve)
    ideal, _ = run_case("aan_passive", "ideal", resolve)
    assert not failed_criteria(ideal), failed_criteria(ideal)
    failed = [c["metric"] for c in summary["criteria"] if not c["passed"]]
    assert set(failed) <= {"rms_error_deg"}, failed
    assert summary["metrics"]["rms_error_deg"] < 1.4
    assert summary["metrics"]["max_abs_tau_e"] > ideal["metrics"]["max_abs_tau_e"]


def test_assistance_falls_when_the_wearer_works_and_the_estimate_follows(resolve):
    summary, data = run_case("aan_assist", "realistic", resolve)
    assert not failed_criteria(summary), failed_criteria(summary)
    m = summary["metrics"]
    assert m["peak_tau_e_strong"] < 0.4 * min(m["peak_tau_e_passive_1"], m["peak_tau_e_passive_2"])
    assert m["peak_tau_e_weak"] > m["peak_tau_e_strong"]
    assert m["tau_h_correlation"] > 0.9
    assert np.max(np.abs(data["orthosis.tau_e"])) <= AAN_TAU_MAX


def test_lambda_follows_eq_11_at_every_sample(resist):
    _, data = resist
    # eq. (11) on the recorded error and estimated torques; |e| is the same in theta and phi
    expected = [
        aan_lambda(e, th, thd, DEFAULT_AAN_GAINS)
        for e, th, thd in zip(
            data["orthosis.error"], data["estimator.tau_h"], data["estimator.tau_hd"]
        )
    ]
    # the controller's output at row k was computed from the inputs recorded at row k
    np.testing.assert_allclose(
        data["orthosis.lam"][1:], np.array(expected)[1:], rtol=1e-9, atol=1e-9
    )


def test_resistance_lowers_lambda_and_the_trajectory_is_regained(resist):
    summary, data = resist
    assert not failed_criteria(summary), failed_criteria(summary)
    m = summary["metrics"]
    assert m["min_lambda_1"] < 0.5 * DEFAULT_AAN_GAINS.lambda0
    for i in (1, 2, 3):
        assert m[f"recovery_time_{i}"] <= 2.0
        assert abs(m[f"lambda_after_{i}"] - DEFAULT_AAN_GAINS.lambda0) < 4.0
    assert np.max(np.abs(data["orthosis.tau_e"])) <= AAN_TAU_MAX


def test_estimator_fmu_takes_identified_muscle_parameters(resolve):
    """Per-muscle overrides (as `kneecosim identify muscles` writes them) reach the model:
    the torque is linear in F_max (eq. 4), so doubling every F_max doubles tau_h."""
    from kneecosim.models.geometry import MUSCLE_NAMES
    from kneecosim.models.parameters import AAN_IDENTIFIED
    from kneecosim.orchestration.scenario.schema import scenario_from_dict

    inputs = {f"emg_{k}": 0.3 for k in range(1, 5)} | {"phi": 1.0, "dphi": 0.2}
    doubled = {f"F_max_{m}": 2 * f for m, f in zip(MUSCLE_NAMES, AAN_IDENTIFIED.F_max)}

    def tau_h(parameters):
        scenario = scenario_from_dict(
            {
                "simulation": {"stop_time": 0.5, "step": 0.001},
                "components": {
                    "estimator": {"fmu": "EmgTorqueEstimator", "parameters": parameters}
                },
                "record": ["estimator.tau_h"],
            }
        )
        summary, data = run_single(scenario, None, resolve)
        assert summary["status"] == "ok", summary["message"]
        return data["estimator.tau_h"]

    base, scaled = tau_h(inputs), tau_h(inputs | doubled)
    assert abs(base[-1]) > 0.1  # passive damping and the EMG transient make a torque
    np.testing.assert_allclose(scaled, 2 * base, rtol=1e-12, atol=1e-12)
