"""Identification procedures of docs/physics.md §6, gathered in one namespace.

The procedures live in one module per role; this module re-exports them so that
``from kneecosim.models import identification as ident`` keeps working:

- ``filtering``: zero-lag Butterworth, derivatives, resampling (parallel filtering);
- ``fit_statistics``: least squares with Newey-West standard errors, R^2, correlation;
- ``pendulum_test``: [FES] 2.6.1 pendulum test (B, K);
- ``orthosis_identification``: [AAN] step I (K, tau_g, J, B), its protocol, inverse dynamics;
- ``muscle_identification``: [AAN] step II, the full per-muscle set of eq. (22);
- ``reduced_muscle_fit``: the reduced set (group gains, shared lengths) for real recordings.
"""

from __future__ import annotations

from kneecosim.models.filtering import (
    derivative,
    derivatives,
    filtered_kinematics,
    resample_uniform,
    sample_rate,
    zero_lag_lowpass,
)
from kneecosim.models.fit_statistics import (
    LinearFit,
    correlation,
    hac_covariance,
    hac_lags,
    linear_least_squares,
    r_squared,
    rms_error,
)
from kneecosim.models.muscle_identification import (
    MUSCLE_GROUPS,
    STEP_II_PARAMETERS,
    MuscleFitResult,
    MuscleGroupModel,
    activation_series,
    identify_muscles,
    muscle_torque,
    muscle_torque_series,
    parameter_matrix,
    with_muscle_values,
)
from kneecosim.models.orthosis_identification import (
    OrthosisResult,
    StaticHold,
    StepIProtocol,
    find_static_holds,
    identify_orthosis,
    identify_static,
    inverse_dynamics_torque,
)
from kneecosim.models.pendulum_test import PendulumResult, identify_pendulum, release_index

__all__ = [
    "MUSCLE_GROUPS",
    "STEP_II_PARAMETERS",
    "LinearFit",
    "MuscleFitResult",
    "MuscleGroupModel",
    "OrthosisResult",
    "PendulumResult",
    "StaticHold",
    "StepIProtocol",
    "activation_series",
    "correlation",
    "derivative",
    "derivatives",
    "filtered_kinematics",
    "find_static_holds",
    "hac_covariance",
    "hac_lags",
    "identify_muscles",
    "identify_orthosis",
    "identify_pendulum",
    "identify_static",
    "inverse_dynamics_torque",
    "linear_least_squares",
    "muscle_torque",
    "muscle_torque_series",
    "parameter_matrix",
    "r_squared",
    "release_index",
    "resample_uniform",
    "rms_error",
    "sample_rate",
    "with_muscle_values",
    "zero_lag_lowpass",
]
